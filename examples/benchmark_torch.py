"""The benchmark's PyTorch side: the same policy-plus-value step in PyTorch, timed in a child process.

The step is `iteration.policy_value_step` written with torch's autograd and `torch.optim.Adam` (float64, CPU),
from the same parameters, on the networks and rollout of `torch_dove`. `TorchProcess` runs the timings
in one spawned child, so that neither library's idle threads compete with the other's work. torch is
imported in the child only: the parent needs no torch to import this module. `alternate` times a NumPy
function and a child task in turn, round after round (benchmark.py's --rounds).
"""

from __future__ import annotations

import multiprocessing
import time
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor

import numpy as np
from benchmark_work import pooled, step_inputs, timed, ufunc_block, ufunc_ns

from dove_ref.config import Config
from dove_ref.mlp import Params
from dove_ref.runs import keep_freed_memory


def torch_step(policy: Params, value: Params, model: Params, s0: np.ndarray, cfg: Config) -> tuple[Callable, Callable]:
    """The policy and value step in PyTorch, from the same params as the NumPy step.

    Returns (run, fresh): fresh() makes new leaf tensors and optimisers (untimed); run(state) does the
    step and returns (J, mean sigma, value loss)."""
    import torch
    from torch_dove import Net, squash_penalty, ucb_rollout

    s0t = torch.tensor(s0, dtype=torch.float64)
    mod = Net(model, trainable=False)
    ucb_args = {"T": cfg.T, "gamma": cfg.gamma, "beta": cfg.beta, "eps_sigma": cfg.eps_sigma}

    def adam(net: Net, lr: float) -> torch.optim.Adam:
        return torch.optim.Adam(net.parameters(), lr=lr, betas=(cfg.adam_beta1, cfg.adam_beta2), eps=cfg.adam_eps)

    def fresh() -> tuple:
        pol, val = Net(policy), Net(value)
        return pol, val, Net(value, trainable=False), adam(pol, cfg.policy_lr), adam(val, cfg.value_lr)

    def run(state: tuple) -> tuple[float, float, float]:
        pol, val, val_fixed, p_opt, v_opt = state
        rollout = ucb_rollout(pol, mod, val_fixed, s0t, **ucb_args)  # V(s_T) enters J, but V is not trained here
        J = rollout["ucb"].mean()
        penalty = squash_penalty(pol, s0t, cfg.squash_penalty)
        p_opt.zero_grad()
        (penalty - J).backward()  # ascend J - penalty
        p_opt.step()
        with torch.no_grad():
            target = ucb_rollout(pol, mod, val_fixed, s0t, **ucb_args)["ucb"]
        loss = ((val(s0t)[:, 0] - target) ** 2).mean()
        v_opt.zero_grad()
        loss.backward()
        v_opt.step()
        return J.item(), rollout["sigma"].mean().item(), loss.item()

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
    # new leaf tensors and optimisers for every repetition, so that each does the same work
    return {**timed(run, repeats, warmup, setup=fresh), "J": J, "value_loss": loss}


class TorchProcess:
    """One spawned child process that imports torch and times there (see torch_worker)."""

    def __init__(self, threads: int, keep_memory: bool = False):
        self.threads, self.keep_memory = threads, keep_memory
        self.pool = ProcessPoolExecutor(1, mp_context=multiprocessing.get_context("spawn"))

    def run(self, task: str, arg, repeats: int, warmup: int) -> dict:
        time.sleep(0.3)  # let this process's BLAS threads stop spinning
        return self.pool.submit(torch_worker, task, arg, repeats, warmup, self.threads, self.keep_memory).result()

    def close(self) -> None:
        self.pool.shutdown()


def alternate(fn: Callable[[], object], torch_proc: TorchProcess | None, task: str, arg, rounds: int, repeats: int,
              warmup: int) -> tuple[dict, dict | None, dict | None]:
    """NumPy's fn timed, then PyTorch's (task, arg) in the child, `rounds` times over (benchmark.py's
    --rounds): (fn's pooled times, PyTorch's or None, PyTorch's first round, which also holds what its
    worker returns besides times, or None)."""
    mine, theirs = [], []
    for _ in range(rounds):
        mine.append(timed(fn, repeats, warmup))
        if torch_proc is not None:
            theirs.append(torch_proc.run(task, arg, repeats, warmup))
    return pooled(mine), pooled(theirs) if theirs else None, theirs[0] if theirs else None
