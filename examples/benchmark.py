"""Where the time goes: dove-ref's NumPy code timed against the machine's float64 peak and PyTorch.

    python examples/benchmark.py                      # everything, about 3-5 minutes on 2 cores
    python examples/benchmark.py --sizes pendulum --repeats 9 --json bench.json

What it times, in one run (medians over --repeats repetitions after --warmup warm-up runs):

  peak        a 4096 x 4096 float64 matrix product A @ B (two different matrices: A.T @ A would
              dispatch to SYRK and do half the flops), the machine's reachable float64 GFLOP/s.
  step        `agent.policy_value_step` (one policy step: ensemble rollout, BPTT, Adam; plus one value
              step: a second rollout under the updated policy, the value loss, Adam) at three sizes,
              each with two hidden layers of width H in all three networks and the project's default
              activations (model swish, policy tanh with a tanh-squashed output, value tanh):
                  pendulum  n=3  m=1  H=64  M=5 B=256  T=10
                  hopper    n=11 m=3  H=200 M=5 B=512  T=15
                  humanoid  n=45 m=17 H=400 M=5 B=1024 T=15
              (B: initial states per batch, Config.batch_size). With torch importable, the same step
              written in PyTorch (float64, autograd, CPU, torch.optim.Adam, the same thread count) is
              timed in the same run, after checking that both give the same J and value loss to 1e-10
              relative from the same parameters; ratio_numpy_torch = NumPy median / PyTorch median.
              PyTorch runs in a child process, so that neither library's idle threads (OpenBLAS and
              OpenMP spin a while after each call) compete with the other's work.
  ufuncs      nanoseconds per element of np.tanh and np.exp (the models' swish: s(z) = 1 / (1 + e^-z)),
              in place on one block of 2^15 standard-normal numbers (`dove_ref.blocks.BLOCK_ELEMENTS`,
              as the step calls them), one thread; with torch importable, torch.tanh and torch.exp
              likewise. With the step part, the table then gives the elements that one step passes
              through each (counted analytically, `step_transcendentals`) and their time at each
              library's speed: how much of the step is in the two ufuncs whose formulas our results
              fix (any other formula would round some elements differently).
  model       one epoch of model training, `ensemble.fit_model` with steps = D / 256, on D = 10,000
              and 100,000 stored transitions (pendulum dimensions n=3 m=1, the default Config model:
              M=5 particles, 128x128 swish, minibatch 256).
  env         environment steps per second of every env in `dove_envs` (random actions, resetting at
              the end of an episode).
  concurrent  not in the default parts: as many independent copies of the step as there are cores,
              each in its own Python thread, timed together; wall time / copies is what one step would
              take if it were split perfectly across the cores, an upper bound on what threading the
              NumPy step could give. Run it with --threads 1, so that BLAS does not thread as well:
                  python examples/benchmark.py --parts concurrent --threads 1

FLOPs are matmul FLOPs only (2 m k n per product), counted analytically for the products the step
needs: forward products, and in the backward pass the weight and input gradients of the policy but
only the input gradients of the models and of the terminal value (their weights are not trained by
the step; this is also what autograd computes). Elementwise work is excluded from the count.
GFLOP/s = FLOPs / median time; frac_peak = GFLOP/s / peak GFLOP/s.

Flags:
  --sizes S [S ...]   step sizes to run (pendulum hopper humanoid; default all three)
  --repeats N         timed repetitions per measurement (default 5)
  --warmup N          untimed warm-up runs before them (default 1)
  --json FILE         also write the results as JSON to FILE
  --no-torch          skip the PyTorch comparison even if torch is importable
  --threads N         BLAS threads for NumPy (OPENBLAS/OMP/MKL_NUM_THREADS, set before NumPy is
                      imported) and torch.set_num_threads(N); default: the BLAS default (all cores)
  --elementwise-threads N
                      share mlp's elementwise blocks among N threads (`dove_ref.blocks.set_threads`;
                      default 1). With N > 1 it also sets OPENBLAS_THREAD_TIMEOUT=14 before NumPy is
                      imported (unless it is set already), so that OpenBLAS's idle threads sleep
                      instead of spinning on the cores these threads need
  --parts P [P ...]   what to run (peak ufuncs step model env concurrent; default all but concurrent)
  --no-keep-memory    leave glibc's defaults alone. By default both processes (NumPy's and torch's)
                      keep freed memory, as every example does (`dove_ref.runs.keep_freed_memory`,
                      glibc's mallopt), so that large temporaries are not faulted in afresh each time
  --smoke             tiny sizes everywhere (a run of a few seconds, for the tests; numbers mean nothing)

JSON: {"machine": {...}, "peak": {...}, "ufuncs": {"numpy": {"tanh_ns": ..., "exp_ns": ...}, "torch": the
same or null}, "step": [one object per size], "model": [...], "env": [...], "concurrent": [one object per
size, with "copies" and "per_step_s" = median_s / copies]}.
Every timed object has "size" (its name), "median_s", "min_s", "max_s", "spread" ((max - min) /
median) and "times_s"; step objects also have "flops", "gflops", "frac_peak", "torch" (the same
timing keys, or null), "ratio_numpy_torch" (or null), "check" (J and value loss of both), and
"tanh_elements" and "exp_elements".
"""

from __future__ import annotations

import argparse
import os
import sys


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--sizes", nargs="+", default=None, help="step sizes (default all)")
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--warmup", type=int, default=1)
    p.add_argument("--json", metavar="FILE", default=None)
    p.add_argument("--no-torch", action="store_true")
    p.add_argument("--threads", type=int, default=None)
    p.add_argument("--elementwise-threads", type=int, default=1)
    p.add_argument("--parts", nargs="+", default=["peak", "ufuncs", "step", "model", "env"],
                   choices=["peak", "ufuncs", "step", "model", "env", "concurrent"])
    p.add_argument("--keep-memory", action=argparse.BooleanOptionalAction, default=True)
    p.add_argument("--smoke", action="store_true")
    args = p.parse_args(argv)
    if args.repeats < 1 or args.warmup < 0 or args.elementwise_threads < 1:
        p.error("--repeats and --elementwise-threads must be >= 1, and --warmup >= 0")
    return args


ARGS = parse_args() if __name__ == "__main__" else None
if ARGS is not None and ARGS.threads is not None:  # before NumPy is imported, or BLAS ignores it
    for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ[var] = str(ARGS.threads)
THREAD_TIMEOUT = "14"
"""OPENBLAS_THREAD_TIMEOUT with --elementwise-threads > 1: 2^14 cycles (a few microseconds) of spinning
after a product, against OpenBLAS's default of 2^28; 12 and 16 measured as well (README, Benchmark)."""
if ARGS is not None and ARGS.elementwise_threads > 1:
    os.environ.setdefault("OPENBLAS_THREAD_TIMEOUT", THREAD_TIMEOUT)

import gc  # noqa: E402
import itertools  # noqa: E402
import json  # noqa: E402
import platform  # noqa: E402
import time  # noqa: E402
from collections.abc import Callable  # noqa: E402
from concurrent.futures import ThreadPoolExecutor  # noqa: E402

import numpy as np  # noqa: E402

from dove_ref.adam import adam_init  # noqa: E402
from dove_ref.agent import policy_value_step  # noqa: E402
from dove_ref.blocks import BLOCK_ELEMENTS, set_threads  # noqa: E402
from dove_ref.config import Config  # noqa: E402
from dove_ref.ensemble import fit_model  # noqa: E402
from dove_ref.memory import Memory  # noqa: E402
from dove_ref.mlp import Params, trainable_keys  # noqa: E402
from dove_ref.networks import init_model, init_policy, init_value  # noqa: E402
from dove_ref.runs import keep_freed_memory  # noqa: E402

STEP_SIZES = {
    "pendulum": {"n": 3, "m": 1, "H": 64, "M": 5, "B": 256, "T": 10},
    "hopper": {"n": 11, "m": 3, "H": 200, "M": 5, "B": 512, "T": 15},
    "humanoid": {"n": 45, "m": 17, "H": 400, "M": 5, "B": 1024, "T": 15},
}
SMOKE_STEP_SIZES = {"tiny": {"n": 3, "m": 1, "H": 8, "M": 3, "B": 16, "T": 3}}
MODEL_DATA = [10_000, 100_000]
MODEL_BATCH = 256
PEAK_N = 4096
ENV_STEPS = 2000
AGREE_RTOL = 1e-10


# --- timing ------------------------------------------------------------------------------------------


def timed(fn: Callable[[], object], repeats: int, warmup: int) -> dict:
    """Median, min, max and relative spread of fn()'s wall time over `repeats` runs after `warmup`."""
    for _ in range(warmup):
        fn()
    gc.collect()
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    med = float(np.median(times))
    return {"median_s": med, "min_s": min(times), "max_s": max(times),
            "spread": (max(times) - min(times)) / med, "times_s": times}


def matmul_flops(sizes: tuple[int, ...], rows: int, *, weights: bool = True, first_dx: bool = True) -> dict:
    """Matmul FLOPs of one MLP on `rows` rows: forward, and backward with/without weight gradients."""
    layers = [2 * rows * a * b for a, b in itertools.pairwise(sizes)]
    fwd = sum(layers)
    dx = fwd if first_dx else fwd - layers[0]
    return {"forward": fwd, "backward": dx + (fwd if weights else 0)}


def step_flops(n: int, m: int, H: int, M: int, B: int, T: int) -> int:
    """Matmul FLOPs of one policy_value_step (see the module docstring for what is counted)."""
    R = M * B
    pol = matmul_flops((n, H, H, m), R)
    mod = matmul_flops((n + m, H, H, n + 1), R, weights=False)
    val = matmul_flops((n, H, H, 1), R, weights=False)
    rollout = T * (pol["forward"] + mod["forward"]) + val["forward"]
    policy_step = rollout + T * (pol["backward"] + mod["backward"]) + val["backward"]
    v = matmul_flops((n, H, H, 1), B, first_dx=False)
    return policy_step + rollout + v["forward"] + v["backward"]


def step_transcendentals(n: int, m: int, H: int, M: int, B: int, T: int) -> dict:
    """Elements that one policy_value_step passes through tanh and exp: two rollouts of T steps on M B
    rows (the policy step's and the value step's), each step a policy (two tanh layers of H and a tanh
    output of m) and a model (two swish layers of H: one exp each), then V(s_T) (two tanh layers); and
    on the B rows of s0 the squash penalty's policy (its hidden layers) and the value loss's V."""
    R = M * B
    rollout_tanh = T * R * (2 * H + m) + R * 2 * H
    return {"tanh": 2 * rollout_tanh + 2 * B * 2 * H, "exp": 2 * T * R * 2 * H}


UFUNC_CALLS = 64
"""Calls per timed repetition of a ufunc on one block (about 1 ms for NumPy's tanh)."""


def ufunc_block() -> np.ndarray:
    return np.random.default_rng(0).standard_normal(BLOCK_ELEMENTS)


def ufunc_ns(tanh: Callable, exp: Callable, x, y, repeats: int, warmup: int) -> dict:
    """{'tanh_ns', 'exp_ns'}: the median ns per element of tanh(x, out=y) and exp(x, out=y), x and y
    one block (NumPy arrays or tensors), timed UFUNC_CALLS calls at a time."""
    def ns(f: Callable) -> float:
        t = timed(lambda: [f(x, out=y) for _ in range(UFUNC_CALLS)], repeats, warmup)
        return t["median_s"] / (UFUNC_CALLS * BLOCK_ELEMENTS) * 1e9

    return {"tanh_ns": ns(tanh), "exp_ns": ns(exp)}


# --- the step's inputs -------------------------------------------------------------------------------


def step_config(size: dict) -> Config:
    H = size["H"]
    return Config(M=size["M"], T=size["T"], batch_size=size["B"], model_hidden=(H, H), policy_hidden=(H, H),
                  value_hidden=(H, H), policy_init_scale=1.0, value_init_scale=1.0)


def step_inputs(size: dict, seed: int = 0) -> tuple[Params, Params, Params, np.ndarray, Config]:
    """Networks as in a run, with visible actions and model outputs (last layers not shrunk)."""
    n, m, B = size["n"], size["m"], size["B"]
    cfg = step_config(size)
    rng = np.random.default_rng(seed)
    obs_scale = rng.uniform(0.5, 2.0, n)
    policy = init_policy(rng, obs_scale, np.zeros(m), np.ones(m), cfg)
    value = init_value(rng, obs_scale, cfg)
    model = init_model(rng, n, m, cfg)
    model["out_std"] = rng.uniform(0.05, 0.2, n + 1)  # steps of a few percent of the state scale
    model["in_std"] = rng.uniform(0.5, 2.0, n + m)
    s0 = rng.standard_normal((B, n))
    return policy, value, model, s0, cfg


def numpy_step(policy: Params, value: Params, model: Params, s0: np.ndarray, cfg: Config) -> Callable[[], tuple]:
    popt, vopt = adam_init(policy, trainable_keys(policy)), adam_init(value, trainable_keys(value))

    def run() -> tuple[float, float, float]:
        return policy_value_step(policy, value, model, popt, vopt, s0, cfg)[1]

    return run


# --- the same step in PyTorch ------------------------------------------------------------------------


def torch_step(policy: Params, value: Params, model: Params, s0: np.ndarray, cfg: Config):
    """The policy and value step in PyTorch (float64, autograd, torch.optim.Adam), from the same params.

    Returns (run, fresh): fresh() makes new leaf tensors and optimisers (untimed); run(state) does the
    step and returns (J, mean sigma, value loss)."""
    import torch
    import torch.nn.functional as F

    acts = {"tanh": torch.tanh, "swish": F.silu, "identity": lambda z: z}

    def tensors(params: Params, grad: bool) -> dict:
        out = {}
        for k, v in params.items():
            if v.dtype.kind in "US":
                out[k] = str(v)
            else:
                t = torch.tensor(v, dtype=torch.float64)
                out[k] = t.requires_grad_(grad and k in trainable_keys(params))
        return out

    def net(p: dict, x, pre_output: bool = False):
        k = sum(1 for key in p if key[0] == "W" and key[1:].isdigit()) - 1
        h = (x - p["in_mean"]) / p["in_std"]
        for i in range(k):
            h = acts[p["hidden_activation"]](h @ p[f"W{i}"] + p[f"b{i}"])
        z = h @ p[f"W{k}"] + p[f"b{k}"]
        return z if pre_output else p["out_mean"] + p["out_std"] * acts[p["output_activation"]](z)

    def rollout(pol: dict, val: dict, mod: dict, s0t):
        n, M = s0t.shape[1], mod["W0"].shape[0]
        s = s0t.expand(M, *s0t.shape)
        eta = torch.zeros(s.shape[:2], dtype=torch.float64)
        for t in range(cfg.T):
            a = net(pol, s)
            y = net(mod, torch.cat([s, a], dim=-1))
            s, r = s + y[..., :n], y[..., n]
            eta = eta + cfg.gamma**t * r
        eta = eta + cfg.gamma**cfg.T * net(val, s)[..., 0]
        mu = eta.mean(dim=0)
        sigma = torch.sqrt(((eta - mu) ** 2).mean(dim=0) + cfg.eps_sigma)
        return mu + cfg.beta * sigma, sigma

    s0t = torch.tensor(s0, dtype=torch.float64)
    mod = tensors(model, grad=False)
    betas = (cfg.adam_beta1, cfg.adam_beta2)

    def fresh() -> tuple:
        pol, val = tensors(policy, grad=True), tensors(value, grad=True)
        val_fixed = {k: v.detach() if isinstance(v, torch.Tensor) else v for k, v in val.items()}
        p_opt = torch.optim.Adam([pol[k] for k in trainable_keys(policy)], lr=cfg.policy_lr, betas=betas,
                                 eps=cfg.adam_eps)
        v_opt = torch.optim.Adam([val[k] for k in trainable_keys(value)], lr=cfg.value_lr, betas=betas,
                                 eps=cfg.adam_eps)
        return pol, val, val_fixed, p_opt, v_opt

    def run(state: tuple) -> tuple[float, float, float]:
        pol, val, val_fixed, p_opt, v_opt = state
        ucb, sigma = rollout(pol, val_fixed, mod, s0t)  # V(s_T) enters J, but V is not trained here
        J = ucb.mean()
        penalty = cfg.squash_penalty * (net(pol, s0t, pre_output=True) ** 2).mean()  # Config.squash_penalty
        p_opt.zero_grad()
        (penalty - J).backward()  # ascend J - penalty
        p_opt.step()
        with torch.no_grad():
            target = rollout(pol, val_fixed, mod, s0t)[0]
        loss = ((net(val, s0t)[:, 0] - target) ** 2).mean()
        v_opt.zero_grad()
        loss.backward()
        v_opt.step()
        return J.item(), sigma.mean().item(), loss.item()

    return run, fresh


def torch_worker(task: str, arg, repeats: int, warmup: int, threads: int, keep_memory: bool = False) -> dict:
    """Runs in the child process: the torch peak ('peak', n), ufuncs ('ufuncs', None) or step ('step', size
    dict) timing."""
    import torch

    if keep_memory:
        keep_freed_memory()
    torch.set_num_threads(threads)
    if task == "peak":
        g = torch.Generator().manual_seed(0)
        A = torch.randn(arg, arg, dtype=torch.float64, generator=g)
        B = torch.randn(arg, arg, dtype=torch.float64, generator=g)
        return {**timed(lambda: A @ B, repeats, warmup), "version": torch.__version__,
                "threads": torch.get_num_threads()}
    if task == "ufuncs":  # one thread, as NumPy's ufuncs
        torch.set_num_threads(1)
        x = torch.from_numpy(ufunc_block())
        return ufunc_ns(torch.tanh, torch.exp, x, torch.empty_like(x), repeats, warmup)
    run, fresh = torch_step(*step_inputs(arg))
    J, _, loss = run(fresh())
    for _ in range(warmup):
        run(fresh())
    gc.collect()
    times = []
    for _ in range(repeats):
        state = fresh()  # new leaf tensors and optimisers, so every repetition does the same work
        start = time.perf_counter()
        run(state)
        times.append(time.perf_counter() - start)
    med = float(np.median(times))
    return {"median_s": med, "min_s": min(times), "max_s": max(times), "spread": (max(times) - min(times)) / med,
            "times_s": times, "J": J, "value_loss": loss}


class TorchProcess:
    """One spawned child process that imports torch and times there (see torch_worker)."""

    def __init__(self, threads: int, keep_memory: bool = False):
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor

        self.threads, self.keep_memory = threads, keep_memory
        self.pool = ProcessPoolExecutor(1, mp_context=multiprocessing.get_context("spawn"))

    def run(self, task: str, arg, repeats: int, warmup: int) -> dict:
        time.sleep(0.3)  # let this process's BLAS threads stop spinning
        return self.pool.submit(torch_worker, task, arg, repeats, warmup, self.threads, self.keep_memory).result()

    def close(self) -> None:
        self.pool.shutdown()


# --- the parts ---------------------------------------------------------------------------------------


def run_peak(args, torch_proc: TorchProcess | None) -> dict:
    n = 256 if args.smoke else PEAK_N
    rng = np.random.default_rng(0)
    A, B = rng.standard_normal((n, n)), rng.standard_normal((n, n))
    flops = 2 * n**3
    res = {"size": f"{n}x{n}", "flops": flops, **timed(lambda: A @ B, args.repeats, args.warmup)}
    res["gflops"] = flops / res["median_s"] / 1e9
    if torch_proc is not None:
        t = torch_proc.run("peak", n, args.repeats, args.warmup)
        res["torch_gflops"] = flops / t["median_s"] / 1e9
        res["torch_version"], res["torch_threads"] = t["version"], t["threads"]
    return res


def run_ufuncs(args, torch_proc: TorchProcess | None) -> dict:
    x = ufunc_block()
    res = {"numpy": ufunc_ns(np.tanh, np.exp, x, np.empty_like(x), args.repeats, args.warmup), "torch": None}
    if torch_proc is not None:
        res["torch"] = torch_proc.run("ufuncs", None, args.repeats, args.warmup)
    return res


def run_step(name: str, size: dict, args, torch_proc: TorchProcess | None, peak: float | None) -> dict:
    policy, value, model, s0, cfg = step_inputs(size)
    run_np = numpy_step(policy, value, model, s0, cfg)
    counts = step_transcendentals(**size)
    res = {"size": name, **size, "flops": step_flops(**size), "tanh_elements": counts["tanh"],
           "exp_elements": counts["exp"]}
    J_np, _, loss_np = run_np()
    res.update(timed(run_np, args.repeats, args.warmup))
    res["gflops"] = res["flops"] / res["median_s"] / 1e9
    res["frac_peak"] = res["gflops"] / peak if peak else None
    res["torch"], res["ratio_numpy_torch"], res["check"] = None, None, {"J_numpy": J_np, "value_loss_numpy": loss_np}
    if torch_proc is not None:
        t = torch_proc.run("step", size, args.repeats, args.warmup)
        J_t, loss_t = t.pop("J"), t.pop("value_loss")
        rel_J = abs(J_t - J_np) / max(abs(J_np), 1e-300)
        rel_loss = abs(loss_t - loss_np) / max(abs(loss_np), 1e-300)
        res["check"].update({"J_torch": J_t, "value_loss_torch": loss_t, "rel_diff_J": rel_J,
                             "rel_diff_value_loss": rel_loss, "agree": rel_J <= AGREE_RTOL and rel_loss <= AGREE_RTOL})
        if not res["check"]["agree"]:
            print(f"WARNING {name}: NumPy and PyTorch disagree (J {rel_J:.1e}, value loss {rel_loss:.1e} relative)",
                  file=sys.stderr)
        res["torch"] = t
        res["ratio_numpy_torch"] = res["median_s"] / t["median_s"]
    return res


def run_concurrent(name: str, size: dict, args) -> dict:
    """One copy of the step per core, each in its own thread (see `concurrent` in the module docstring)."""
    copies = os.cpu_count() or 1
    runs = [numpy_step(*step_inputs(size, seed)) for seed in range(copies)]
    with ThreadPoolExecutor(copies) as pool:
        def run() -> None:
            for result in [pool.submit(step) for step in runs]:
                result.result()  # re-raises a copy's exception

        res = {"size": name, "copies": copies, **timed(run, args.repeats, args.warmup)}
    res["per_step_s"] = res["median_s"] / copies
    return res


def model_flops(n: int, m: int, cfg: Config, steps: int, batch: int) -> int:
    f = matmul_flops((n + m, *cfg.model_hidden, n + 1), cfg.M * batch, first_dx=False)
    return steps * (f["forward"] + f["backward"])


def run_model(D: int, args, peak: float | None) -> dict:
    n, m = 3, 1
    cfg = Config()
    rng = np.random.default_rng(0)
    model = init_model(rng, n, m, cfg)
    opt = adam_init(model, trainable_keys(model))
    s, a = rng.standard_normal((D, n)), rng.uniform(-2, 2, (D, m))
    memory = Memory.empty(n, m).add(s, a, s + 0.05 * rng.standard_normal((D, n)), rng.standard_normal(D))
    steps = max(1, D // MODEL_BATCH)
    adam = cfg.adam_kwargs

    def run() -> None:
        member_rngs = [np.random.default_rng(i) for i in range(cfg.M)]
        fit_model(model, opt, memory, member_rngs, steps=steps, batch_size=MODEL_BATCH, lr=cfg.model_lr,
                  input_floor=np.full(n + m, 0.1), target_floor=np.full(n + 1, 0.05), adam=adam)

    res = {"size": f"D={D}", "transitions": D, "steps": steps, "batch": MODEL_BATCH,
           "flops": model_flops(n, m, cfg, steps, MODEL_BATCH), **timed(run, args.repeats, args.warmup)}
    res["gflops"] = res["flops"] / res["median_s"] / 1e9
    res["frac_peak"] = res["gflops"] / peak if peak else None
    return res


def run_env(env_id: str, args) -> dict:
    import gymnasium

    env = gymnasium.make(env_id)
    steps = 50 if args.smoke else ENV_STEPS
    env.action_space.seed(0)
    env.reset(seed=0)

    def run() -> None:
        for _ in range(steps):
            _, _, terminated, truncated, _ = env.step(env.action_space.sample())
            if terminated or truncated:
                env.reset()

    res = {"size": env_id, "steps": steps, **timed(run, args.repeats, args.warmup)}
    res["steps_per_s"] = steps / res["median_s"]
    env.close()
    return res


# --- output ------------------------------------------------------------------------------------------


def machine_info() -> dict:
    info = {"python": platform.python_version(), "numpy": np.__version__, "cores": os.cpu_count(),
            "cpu": platform.processor() or platform.machine(),
            "OPENBLAS_CORETYPE": os.environ.get("OPENBLAS_CORETYPE"),
            "OPENBLAS_THREAD_TIMEOUT": os.environ.get("OPENBLAS_THREAD_TIMEOUT")}
    try:
        with open("/proc/cpuinfo") as f:
            info["cpu"] = next(line.split(":", 1)[1].strip() for line in f if line.startswith("model name"))
    except (OSError, StopIteration):
        pass
    try:
        from threadpoolctl import threadpool_info

        info["blas"] = [{k: d.get(k) for k in ("internal_api", "num_threads", "architecture", "version")}
                        for d in threadpool_info()]
    except ImportError:  # without threadpoolctl: NumPy's build information (no thread count)
        blas = np.show_config(mode="dicts")["Build Dependencies"]["blas"]
        info["blas"] = [{"internal_api": blas.get("name"), "num_threads": None, "architecture": None,
                         "version": blas.get("version")}]
    return info


def blas_threads(info: dict) -> int:
    for lib in info.get("blas") or []:
        if lib["internal_api"] in ("openblas", "mkl", "blis") and lib["num_threads"] is not None:
            return int(lib["num_threads"])
    return os.cpu_count() or 1


def ms(x: float) -> str:
    return f"{x * 1e3:.1f}"


def print_table(results: dict) -> None:
    mach = results["machine"]
    print(f"\nmachine: {mach['cpu']}, {mach['cores']} cores; numpy {mach['numpy']}, blas {mach.get('blas')}, "
          f"torch {mach.get('torch')} "
          f"({mach.get('torch_threads')} threads); elementwise threads {mach['elementwise_threads']}, "
          f"OPENBLAS_THREAD_TIMEOUT={mach['OPENBLAS_THREAD_TIMEOUT']}")
    peak = results.get("peak")
    if peak:
        t = f", torch {peak['torch_gflops']:.1f}" if "torch_gflops" in peak else ""
        print(f"peak: float64 {peak['size']} matmul {peak['gflops']:.1f} GFLOP/s{t} "
              f"(median {ms(peak['median_s'])} ms, spread {peak['spread']:.0%})")
    if results.get("step"):
        print("\npolicy_value_step (model swish, policy tanh + tanh output, value tanh; 2 hidden layers of H)")
        print("| size | numpy ms (spread) | GFLOP | GFLOP/s | % peak | torch ms (spread) | numpy/torch |")
        print("|---|---|---|---|---|---|---|")
        for r in results["step"]:
            dims = f"n={r['n']} m={r['m']} H={r['H']} M={r['M']} B={r['B']} T={r['T']}"
            frac = f"{r['frac_peak']:.0%}" if r["frac_peak"] else "-"
            tor = f"{ms(r['torch']['median_s'])} ({r['torch']['spread']:.0%})" if r["torch"] else "-"
            ratio = f"{r['ratio_numpy_torch']:.2f}" if r["ratio_numpy_torch"] else "-"
            print(f"| {r['size']} {dims} | {ms(r['median_s'])} ({r['spread']:.0%}) | {r['flops'] / 1e9:.2f} | "
                  f"{r['gflops']:.1f} | {frac} | {tor} | {ratio} |")
    if results.get("ufuncs"):
        print_ufuncs(results["ufuncs"], results["step"])
    if results.get("model"):
        print("\nmodel training, one epoch (fit_model, n=3 m=1, M=5, 128x128 swish, batch 256)")
        print("| data | steps | ms (spread) | GFLOP | GFLOP/s | % peak |")
        print("|---|---|---|---|---|---|")
        for r in results["model"]:
            frac = f"{r['frac_peak']:.0%}" if r["frac_peak"] else "-"
            print(f"| {r['size']} | {r['steps']} | {ms(r['median_s'])} ({r['spread']:.0%}) | {r['flops'] / 1e9:.2f} | "
                  f"{r['gflops']:.1f} | {frac} |")
    if results.get("env"):
        print("\nenvironment steps (random actions)")
        print("| env | steps/s (spread) |")
        print("|---|---|")
        for r in results["env"]:
            print(f"| {r['size']} | {r['steps_per_s']:.0f} ({r['spread']:.0%}) |")
    if results.get("concurrent"):
        print(f"\nindependent steps, one per thread, timed together (BLAS threads: {blas_threads(mach)})")
        print("| size | copies | wall ms (spread) | ms per step |")
        print("|---|---|---|---|")
        for r in results["concurrent"]:
            print(f"| {r['size']} | {r['copies']} | {ms(r['median_s'])} ({r['spread']:.0%}) | {ms(r['per_step_s'])} |")


def ufunc_ms(step: dict, ns: dict) -> float:
    """The time of a step's tanh and exp elements at the per-element times ns ({'tanh_ns', 'exp_ns'})."""
    return (step["tanh_elements"] * ns["tanh_ns"] + step["exp_elements"] * ns["exp_ns"]) / 1e6


def print_ufuncs(ufuncs: dict, steps: list[dict]) -> None:
    lib = {"numpy": ufuncs["numpy"], **({"torch": ufuncs["torch"]} if ufuncs["torch"] else {})}
    speeds = "; ".join(f"{k} tanh {v['tanh_ns']:.2f}, exp {v['exp_ns']:.2f}" for k, v in lib.items())
    print(f"\nufuncs, ns per element (one thread, in place on {BLOCK_ELEMENTS} numbers): {speeds}")
    if not steps:
        return
    print("\ntanh and exp in one step: elements, and their time at each library's one-thread speed")
    print("| size | tanh elements | exp elements | numpy ms | torch ms | numpy - torch | step: numpy - torch |")
    print("|---|---|---|---|---|---|---|")
    for r in steps:
        np_ms = ufunc_ms(r, lib["numpy"])
        t_ms = ufunc_ms(r, lib["torch"]) if "torch" in lib else None
        diff = f"{np_ms - t_ms:.1f}" if t_ms is not None else "-"
        step_diff = ms(r["median_s"] - r["torch"]["median_s"]) if r["torch"] else "-"
        t_str = f"{t_ms:.1f}" if t_ms is not None else "-"
        print(f"| {r['size']} | {r['tanh_elements']:,} | {r['exp_elements']:,} | {np_ms:.1f} | {t_str} | {diff} | "
              f"{step_diff} |")


def main(args: argparse.Namespace) -> dict:
    import importlib.util

    results: dict = {"machine": machine_info(), "peak": None, "ufuncs": None, "step": [], "model": [], "env": [],
                     "concurrent": []}
    results["machine"]["keep_memory"] = keep_freed_memory() if args.keep_memory else False
    results["machine"]["elementwise_threads"] = args.elementwise_threads
    previous_threads = set_threads(args.elementwise_threads)
    torch_proc = None
    if not args.no_torch and {"peak", "ufuncs", "step"} & set(args.parts):
        if importlib.util.find_spec("torch") is None:
            print("torch is not importable: skipping the PyTorch comparison", file=sys.stderr)
        else:
            torch_proc = TorchProcess(args.threads or blas_threads(results["machine"]), args.keep_memory)
    try:
        run_parts(args, results, torch_proc)
    finally:
        set_threads(previous_threads)
        if torch_proc is not None:
            torch_proc.close()
    print_table(results)
    if args.json:
        with open(args.json, "w") as f:
            json.dump(results, f, indent=1)
    return results


def run_parts(args: argparse.Namespace, results: dict, torch_proc: TorchProcess | None) -> None:
    sizes = SMOKE_STEP_SIZES if args.smoke else STEP_SIZES
    names = args.sizes or list(sizes)
    unknown = [s for s in names if s not in sizes]
    if unknown:
        raise SystemExit(f"unknown sizes {unknown}; expected some of {list(sizes)}")
    peak = None
    if "peak" in args.parts:
        results["peak"] = run_peak(args, torch_proc)
        peak = results["peak"]["gflops"]
        if "torch_version" in results["peak"]:
            results["machine"]["torch"] = results["peak"]["torch_version"]
            results["machine"]["torch_threads"] = results["peak"]["torch_threads"]
        print(f"peak {peak:.1f} GFLOP/s", file=sys.stderr)
    if "ufuncs" in args.parts:
        results["ufuncs"] = run_ufuncs(args, torch_proc)
    if "step" in args.parts:
        for name in names:
            results["step"].append(run_step(name, sizes[name], args, torch_proc, peak))
            print(f"step {name}: {ms(results['step'][-1]['median_s'])} ms", file=sys.stderr)
    if "model" in args.parts:
        for D in [512] if args.smoke else MODEL_DATA:
            results["model"].append(run_model(D, args, peak))
    if "env" in args.parts:
        import dove_envs

        for env_id in dove_envs.ENV_IDS:
            results["env"].append(run_env(env_id, args))
    if "concurrent" in args.parts:
        for name in names:
            results["concurrent"].append(run_concurrent(name, sizes[name], args))
            print(f"concurrent {name}: {ms(results['concurrent'][-1]['per_step_s'])} ms per step", file=sys.stderr)


if __name__ == "__main__":
    main(ARGS)
