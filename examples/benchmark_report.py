"""The benchmark's output: the machine it ran on, and its results as Markdown tables (`benchmark.py`)."""

from __future__ import annotations

import os
import platform

import numpy as np

from dove_ref.blocks import BLOCK_ELEMENTS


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
