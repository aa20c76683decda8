"""What the benchmark times and counts: its sizes, the step's inputs, the FLOPs and ufunc elements of
one step, and the timer `timed`. Used by `benchmark.py` and by its PyTorch child
(`benchmark_torch.py`); see `benchmark.py`'s docstring for what is measured and how.

Imports NumPy: `benchmark.py` sets the BLAS thread count before it imports this module.
"""

from __future__ import annotations

import gc
import itertools
import time
from collections.abc import Callable

import numpy as np

from dove_ref.adam import adam_init
from dove_ref.blocks import BLOCK_ELEMENTS
from dove_ref.config import Config
from dove_ref.iteration import policy_value_step
from dove_ref.mlp import Params, trainable_keys
from dove_ref.networks import init_model, init_policy, init_value

STEP_SIZES = {
    "pendulum": {"n": 3, "m": 1, "H": 64, "M": 5, "B": 256, "T": 10},
    "hopper": {"n": 11, "m": 3, "H": 200, "M": 5, "B": 512, "T": 15},
    "humanoid": {"n": 45, "m": 17, "H": 400, "M": 5, "B": 1024, "T": 15},
}
SMOKE_STEP_SIZES = {"tiny": {"n": 3, "m": 1, "H": 8, "M": 3, "B": 16, "T": 3}}


# --- timing ------------------------------------------------------------------------------------------


def timed(fn: Callable, repeats: int, warmup: int, setup: Callable[[], object] | None = None) -> dict:
    """Median, min, max and relative spread of fn()'s wall time over `repeats` runs after `warmup`.
    With `setup`, each run is fn(setup()), setup() untimed: for work that must start afresh each time."""
    def once() -> float:
        arg = () if setup is None else (setup(),)
        start = time.perf_counter()
        fn(*arg)
        return time.perf_counter() - start

    for _ in range(warmup):
        once()
    gc.collect()
    return summary([once() for _ in range(repeats)])


def summary(times: list[float]) -> dict:
    """The timing keys of `timed` for a list of wall times (s)."""
    med = float(np.median(times))
    return {"median_s": med, "min_s": min(times), "max_s": max(times),
            "spread": (max(times) - min(times)) / med, "times_s": list(times)}


def pooled(rounds: list[dict]) -> dict:
    """One timed object from the rounds' (`timed` results): the timing keys over all their times, and
    "round_medians_s", each round's median."""
    return {**summary([t for r in rounds for t in r["times_s"]]),
            "round_medians_s": [r["median_s"] for r in rounds]}


# --- what is counted ---------------------------------------------------------------------------------


def matmul_flops(sizes: tuple[int, ...], rows: int, *, weights: bool = True, first_dx: bool = True) -> dict:
    """Matmul FLOPs of one MLP on `rows` rows: forward, and backward with/without weight gradients."""
    layers = [2 * rows * a * b for a, b in itertools.pairwise(sizes)]
    fwd = sum(layers)
    dx = fwd if first_dx else fwd - layers[0]
    return {"forward": fwd, "backward": dx + (fwd if weights else 0)}


def step_flops(n: int, m: int, H: int, M: int, B: int, T: int) -> int:
    """Matmul FLOPs of one policy_value_step (what is counted: benchmark.py's docstring)."""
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


def model_flops(n: int, m: int, cfg: Config, steps: int, batch: int) -> int:
    f = matmul_flops((n + m, *cfg.model_hidden, n + 1), cfg.M * batch, first_dx=False)
    return steps * (f["forward"] + f["backward"])


# --- ufuncs ------------------------------------------------------------------------------------------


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
