"""Where the time goes: dove-ref's NumPy code timed against the machine's float64 peak and PyTorch.

    python examples/benchmark.py                      # everything, about 3-5 minutes on 2 cores
    python examples/benchmark.py --sizes pendulum --repeats 9 --json bench.json

What it times, in one run (medians over --repeats repetitions after --warmup warm-up runs; with
--rounds R, peak and step time NumPy and then PyTorch R times over, each round with its own warm-up,
and pool each library's R x repeats times: on a shared machine a busy spell then slows both alike):

  peak        a 4096 x 4096 float64 matrix product A @ B (two different matrices: A.T @ A would
              dispatch to SYRK and do half the flops), the machine's reachable float64 GFLOP/s.
  step        `iteration.policy_value_step` (one policy step: ensemble rollout, BPTT, Adam; plus one value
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

The code: this script (the command line, the parts, the JSON), `benchmark_work.py` (the sizes, the
step's inputs, what is counted, `timed`), `benchmark_torch.py` (the PyTorch step, its child process and the
rounds, on `torch_dove.py`'s networks, which `torch_oracle.py` uses too) and `benchmark_report.py` (the tables).

FLOPs are matmul FLOPs only (2 m k n per product), counted analytically for the products the step
needs: forward products, and in the backward pass the weight and input gradients of the policy but
only the input gradients of the models and of the terminal value (their weights are not trained by
the step; this is also what autograd computes). Left out: the squash penalty's policy pass on the B
initial states (0.5-0.8% of the step's FLOPs), and all elementwise work.
GFLOP/s = FLOPs / median time; frac_peak = GFLOP/s / peak GFLOP/s.

Flags: `python examples/benchmark.py --help`.

JSON: {"machine": {...}, "peak": {...}, "ufuncs": {"numpy": {"tanh_ns": ..., "exp_ns": ...}, "torch": the
same or null}, "step": [one object per size], "model": [...], "env": [...], "concurrent": [one object per
size, with "copies" and "per_step_s" = median_s / copies]}.
Every timed object has "size" (its name), "median_s", "min_s", "max_s", "spread" ((max - min) /
median) and "times_s"; peak and step objects, and a step's "torch", also have "round_medians_s", the
median of each round. The peak also has "flops", "gflops", and "torch_gflops", "torch_threads" and
"torch_version" (with torch only). Step objects also have "flops", "gflops", "frac_peak", "torch" (the same
timing keys, or null), "ratio_numpy_torch" (or null), "round_ratios" (NumPy's median / PyTorch's in
each round, or null), "check" (J and value loss of both), and "tanh_elements" and "exp_elements".
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Callable

THREAD_TIMEOUT = "14"
"""OPENBLAS_THREAD_TIMEOUT with --elementwise-threads > 1: 2^14 cycles (a few microseconds) of spinning
after a product, against OpenBLAS's default of 2^28; 12 and 16 measured as well (README, Benchmark)."""
THREAD_VARS = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")
"""What --threads sets: `dove_ref.workers.THREAD_VARS` (the tests check that they agree), not imported from there
because importing dove_ref imports NumPy, and BLAS reads these only when NumPy is imported."""


def at_least(minimum: int) -> Callable[[str], int]:
    """A reader of integers >= `minimum`, with `dove_ref.flags.positive_int`'s message; not that reader itself,
    for the reason of THREAD_VARS: the command line is read before NumPy is imported."""

    def read(text: str) -> int:
        digits = text.strip()
        # ASCII digits only, as flags.positive_int: int() would take '1_0' and '٣' too
        value = int(digits) if digits.isascii() and digits.isdigit() else minimum - 1
        if value < minimum:
            raise argparse.ArgumentTypeError(f"expected an integer >= {minimum}, got {text!r}")
        return value

    return read


def json_file(text: str) -> str:
    """--json's FILE, checked before the benchmark runs for minutes, not when it writes at the end."""
    if not text.strip() or os.path.isdir(text) or not os.path.isdir(os.path.dirname(text) or "."):
        raise argparse.ArgumentTypeError(f"expected a file's path in an existing directory, got {text!r}")
    return text


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], allow_abbrev=False,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--sizes", nargs="+", default=None, help="step sizes to run (pendulum hopper humanoid; default all)")
    p.add_argument("--repeats", type=at_least(1), default=5, help="timed repetitions per measurement, >= 1 (default 5)")
    p.add_argument("--warmup", type=at_least(0), default=1, help="untimed warm-up runs before them, >= 0 (default 1)")
    p.add_argument("--rounds", type=at_least(1), default=1,
                   help="peak and step: alternate NumPy's repetitions and PyTorch's this many times, and pool "
                        "each library's times (>= 1, default 1), so that on a shared machine both sample the same "
                        "stretch of time")
    p.add_argument("--json", metavar="FILE", type=json_file, default=None,
                   help="also write the results as JSON to FILE (its directory must exist)")
    p.add_argument("--no-torch", action="store_true", help="skip the PyTorch comparison even if torch is importable")
    p.add_argument("--threads", type=at_least(1), default=None, metavar="N",
                   help="BLAS threads for NumPy (OPENBLAS/OMP/MKL_NUM_THREADS, set before NumPy is imported) and "
                        "torch.set_num_threads(N), N >= 1; default: the BLAS default (all cores)")
    p.add_argument("--elementwise-threads", type=at_least(1), default=1, metavar="N",
                   help="share mlp's elementwise blocks among N >= 1 threads (dove_ref.blocks.set_threads; "
                        "default 1). "
                        f"With N > 1 it also sets OPENBLAS_THREAD_TIMEOUT={THREAD_TIMEOUT} before NumPy is imported "
                        "(unless it is set already), so that OpenBLAS's idle threads sleep instead of spinning on the "
                        "cores these threads need")
    p.add_argument("--parts", nargs="+", default=["peak", "ufuncs", "step", "model", "env"],
                   choices=["peak", "ufuncs", "step", "model", "env", "concurrent"],
                   help="what to run (default all but concurrent)")
    p.add_argument("--keep-memory", action=argparse.BooleanOptionalAction, default=True,
                   help="both processes (NumPy's and torch's) keep freed memory, as every example does "
                        "(dove_ref.runs.keep_freed_memory, glibc's mallopt), so that large temporaries are not "
                        "faulted in afresh each time; --no-keep-memory leaves glibc's defaults alone")
    p.add_argument("--smoke", action="store_true",
                   help="tiny sizes everywhere (a run of a few seconds, for the tests; numbers mean nothing)")
    return p.parse_args(argv)


ARGS = parse_args() if __name__ == "__main__" else None
if ARGS is not None and ARGS.threads is not None:  # before NumPy is imported, or BLAS ignores it
    for var in THREAD_VARS:
        os.environ[var] = str(ARGS.threads)
if ARGS is not None and ARGS.elementwise_threads > 1:
    os.environ.setdefault("OPENBLAS_THREAD_TIMEOUT", THREAD_TIMEOUT)

import json  # noqa: E402
from concurrent.futures import ThreadPoolExecutor  # noqa: E402

import numpy as np  # noqa: E402
from benchmark_report import blas_threads, machine_info, ms, print_table  # noqa: E402
from benchmark_torch import TorchProcess, alternate  # noqa: E402
from benchmark_work import (  # noqa: E402
    SMOKE_STEP_SIZES,
    STEP_SIZES,
    model_flops,
    numpy_step,
    step_flops,
    step_inputs,
    step_transcendentals,
    timed,
    ufunc_block,
    ufunc_ns,
)

from dove_ref.adam import adam_init  # noqa: E402
from dove_ref.blocks import set_threads  # noqa: E402
from dove_ref.config import Config  # noqa: E402
from dove_ref.ensemble import fit_model  # noqa: E402
from dove_ref.memory import Memory  # noqa: E402
from dove_ref.mlp import trainable_keys  # noqa: E402
from dove_ref.networks import init_model  # noqa: E402
from dove_ref.runs import keep_freed_memory  # noqa: E402

MODEL_DATA = [10_000, 100_000]
MODEL_BATCH = 256
PEAK_N = 4096
ENV_STEPS = 2000
AGREE_RTOL = 1e-10
"""Largest relative difference of J and of the value loss at which NumPy and PyTorch agree."""


# --- the parts ---------------------------------------------------------------------------------------


def run_peak(args, torch_proc: TorchProcess | None) -> dict:
    n = 256 if args.smoke else PEAK_N
    rng = np.random.default_rng(0)
    A, B = rng.standard_normal((n, n)), rng.standard_normal((n, n))
    flops = 2 * n**3
    mine, theirs, first = alternate(lambda: A @ B, torch_proc, "peak", n, args.rounds, args.repeats, args.warmup)
    res = {"size": f"{n}x{n}", "flops": flops, **mine}
    res["gflops"] = flops / res["median_s"] / 1e9
    if theirs is not None:
        res["torch_gflops"] = flops / theirs["median_s"] / 1e9
        res["torch_version"], res["torch_threads"] = first["version"], first["threads"]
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
    mine, theirs, first = alternate(run_np, torch_proc, "step", size, args.rounds, args.repeats, args.warmup)
    res.update(mine)
    res["gflops"] = res["flops"] / res["median_s"] / 1e9
    res["frac_peak"] = res["gflops"] / peak if peak else None
    res["torch"], res["ratio_numpy_torch"], res["check"] = None, None, {"J_numpy": J_np, "value_loss_numpy": loss_np}
    res["round_ratios"] = None
    if theirs is not None:
        J_t, loss_t = first["J"], first["value_loss"]
        rel_J = abs(J_t - J_np) / max(abs(J_np), 1e-300)
        rel_loss = abs(loss_t - loss_np) / max(abs(loss_np), 1e-300)
        res["check"].update({"J_torch": J_t, "value_loss_torch": loss_t, "rel_diff_J": rel_J,
                             "rel_diff_value_loss": rel_loss, "agree": rel_J <= AGREE_RTOL and rel_loss <= AGREE_RTOL})
        if not res["check"]["agree"]:
            print(f"WARNING {name}: NumPy and PyTorch disagree (J {rel_J:.1e}, value loss {rel_loss:.1e} relative)",
                  file=sys.stderr)
        res["torch"] = theirs
        res["ratio_numpy_torch"] = res["median_s"] / theirs["median_s"]
        res["round_ratios"] = [a / b for a, b in zip(res["round_medians_s"], theirs["round_medians_s"], strict=True)]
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


def main(args: argparse.Namespace) -> dict:
    import importlib.metadata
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
            threads = blas_threads(results["machine"]) if args.threads is None else args.threads
            torch_proc = TorchProcess(threads, args.keep_memory)
            # known before any part runs, for the header of a run without the peak (which reads both from torch)
            results["machine"].update(torch=importlib.metadata.version("torch"), torch_threads=threads)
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
        print(f"benchmark.py: error: --sizes: unknown {' '.join(unknown)}; expected some of {' '.join(sizes)}",
              file=sys.stderr)
        raise SystemExit(2)  # a usage error, as argparse's (the sizes are known only after numpy is imported)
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
