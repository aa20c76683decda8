"""The benchmark's output: the machine it ran on, and its results as Markdown tables (`benchmark.py`)."""

from __future__ import annotations

import os
import platform

import numpy as np

from dove_ref.blocks import BLOCK_ELEMENTS
from dove_ref.workers import THREAD_VARS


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
    """NumPy's BLAS threads, for PyTorch's: threadpoolctl's count, else the thread variables BLAS reads (set by
    --threads, or in the environment), else every core."""
    for lib in info.get("blas") or []:
        if lib["internal_api"] in ("openblas", "mkl", "blis") and lib["num_threads"] is not None:
            return int(lib["num_threads"])
    for var in THREAD_VARS:  # without threadpoolctl; OpenBLAS reads its own first
        if os.environ.get(var, "").strip().isdigit() and int(os.environ[var]) >= 1:
            return int(os.environ[var])
    return os.cpu_count() or 1


def ms(x: float) -> str:
    return f"{x * 1e3:.1f}"


def markdown(title: str, header: list[str], rows: list[list[str]]) -> None:
    """Prints `title` and a Markdown table of `rows` under `header`."""
    print(f"\n{title}")
    for cells in [header, ["---"] * len(header), *rows]:
        print("| " + " | ".join(cells) + " |")


def timing(r: dict) -> str:
    """'median ms (spread)' of a timed object."""
    return f"{ms(r['median_s'])} ({r['spread']:.0%})"


def ratio(step: dict) -> str:
    """NumPy/PyTorch of a step, with the range of the rounds' ratios when there were several."""
    if not step["ratio_numpy_torch"]:
        return "-"
    rounds = step["round_ratios"]
    spread = f" (rounds {min(rounds):.2f}-{max(rounds):.2f})" if len(rounds) > 1 else ""
    return f"{step['ratio_numpy_torch']:.2f}{spread}"


def percent(frac: float | None) -> str:
    return f"{frac:.0%}" if frac else "-"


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
        markdown("policy_value_step (model swish, policy tanh + tanh output, value tanh; 2 hidden layers of H)",
                 ["size", "numpy ms (spread)", "GFLOP", "GFLOP/s", "% peak", "torch ms (spread)", "numpy/torch"],
                 [[f"{r['size']} n={r['n']} m={r['m']} H={r['H']} M={r['M']} B={r['B']} T={r['T']}", timing(r),
                   f"{r['flops'] / 1e9:.2f}", f"{r['gflops']:.1f}", percent(r["frac_peak"]),
                   timing(r["torch"]) if r["torch"] else "-",
                   ratio(r)] for r in results["step"]])
    if results.get("ufuncs"):
        print_ufuncs(results["ufuncs"], results["step"])
    if results.get("model"):
        markdown("model training, one epoch (fit_model, n=3 m=1, M=5, 128x128 swish, batch 256)",
                 ["data", "steps", "ms (spread)", "GFLOP", "GFLOP/s", "% peak"],
                 [[r["size"], str(r["steps"]), timing(r), f"{r['flops'] / 1e9:.2f}", f"{r['gflops']:.1f}",
                   percent(r["frac_peak"])] for r in results["model"]])
    if results.get("env"):
        markdown("environment steps (random actions)", ["env", "steps/s (spread)"],
                 [[r["size"], f"{r['steps_per_s']:.0f} ({r['spread']:.0%})"] for r in results["env"]])
    if results.get("concurrent"):
        markdown(f"independent steps, one per thread, timed together (BLAS threads: {blas_threads(mach)})",
                 ["size", "copies", "wall ms (spread)", "ms per step"],
                 [[r["size"], str(r["copies"]), timing(r), ms(r["per_step_s"])] for r in results["concurrent"]])


def ufunc_ms(step: dict, ns: dict) -> float:
    """The time of a step's tanh and exp elements at the per-element times ns ({'tanh_ns', 'exp_ns'})."""
    return (step["tanh_elements"] * ns["tanh_ns"] + step["exp_elements"] * ns["exp_ns"]) / 1e6


def print_ufuncs(ufuncs: dict, steps: list[dict]) -> None:
    lib = {"numpy": ufuncs["numpy"], **({"torch": ufuncs["torch"]} if ufuncs["torch"] else {})}
    speeds = "; ".join(f"{k} tanh {v['tanh_ns']:.2f}, exp {v['exp_ns']:.2f}" for k, v in lib.items())
    print(f"\nufuncs, ns per element (one thread, in place on {BLOCK_ELEMENTS} numbers): {speeds}")
    if not steps:
        return
    rows = []
    for r in steps:
        np_ms = ufunc_ms(r, lib["numpy"])
        t_ms = ufunc_ms(r, lib["torch"]) if "torch" in lib else None
        rows.append([r["size"], f"{r['tanh_elements']:,}", f"{r['exp_elements']:,}", f"{np_ms:.1f}",
                     f"{t_ms:.1f}" if t_ms is not None else "-", f"{np_ms - t_ms:.1f}" if t_ms is not None else "-",
                     ms(r["median_s"] - r["torch"]["median_s"]) if r["torch"] else "-"])
    markdown("tanh and exp in one step: elements, and their time at each library's one-thread speed",
             ["size", "tanh elements", "exp elements", "numpy ms", "torch ms", "numpy - torch", "step: numpy - torch"],
             rows)
