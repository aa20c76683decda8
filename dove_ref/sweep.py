"""Sweeps: several seeds and variants of one task in one command, on this machine's cores or on Ray.

    python -m dove_ref.sweep sparse_pendulum --variants dove dve single --seeds 0 1 2 3 4
    python -m dove_ref.sweep hopper --seeds 0 1 2 --ray auto        # the same on a Ray cluster

Each (variant, seed) is an ordinary run (`runs.run`) in its own process, writing
`OUT/<variant>-seed<seed>/`; its numbers are those of the same run started alone with the same BLAS
thread count (every random stream comes from the seed; nothing is shared between runs). A run whose
summary.json says it finished is skipped, so a stopped sweep started again continues where it was.
At the end, OUT/summary.json gathers the runs and, with --plot, learning_curves_*.png shows them.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import multiprocessing
import os
import threading
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

from dove_ref.config import Config
from dove_ref.runs import VARIANTS, Task, flag_type, keep_freed_memory, run, run_metric
from dove_ref.tasks import TASKS

THREAD_VARS = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")


def run_one(task_name: str, variant: str, seed: int, overrides: dict, out: str) -> dict:
    """One run of a sweep (a top-level function, so processes and Ray can call it)."""
    task = TASKS[task_name]
    values = {**dataclasses.asdict(task.config), **VARIANTS[variant], **overrides, "seed": seed}
    cfg = type(task.config)(**values)
    resume = (Path(out) / "checkpoint.npz").exists()
    return run(task, cfg, Path(out), variant=variant, resume=resume, quiet=True)


def _init_worker(parent: int) -> None:
    """Initializer of a local sweep's workers: keep freed memory (runs.keep_freed_memory) and exit with
    the sweep (_stop_with)."""
    keep_freed_memory()
    _stop_with(parent)


def _stop_with(parent: int) -> None:
    """Exit when the sweep process that started this worker is gone. Without it,
    a sweep stopped by a signal (kill, a scheduler's timeout) leaves its workers running, still writing
    their run directories. Exiting mid-episode loses only that episode: checkpoints are written atomically."""

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(1.0)
        os._exit(1)

    threading.Thread(target=watch, daemon=True).start()


def run_dir(out: Path, variant: str, seed: int) -> Path:
    """Where a sweep in `out` keeps the run of (variant, seed): OUT/<variant>-seed<seed>."""
    return out / f"{variant}-seed{seed}"


def is_finished(directory: Path) -> bool:
    path = directory / "summary.json"
    return path.exists() and json.loads(path.read_text()).get("finished", False)


def sweep(task_name: str, variants: list[str], seeds: list[int], out: Path, *, overrides: dict | None = None,
          workers: int | None = None, ray_address: str | None = None) -> list[dict]:
    """Run every (variant, seed) not yet finished; return all their summaries, in (variant, seed) order."""
    if task_name not in TASKS:
        raise ValueError(f"unknown task {task_name!r}; expected one of {sorted(TASKS)}")
    overrides = overrides or {}
    jobs = [(v, s, run_dir(out, v, s)) for v in variants for s in seeds]
    todo = [(v, s, d) for v, s, d in jobs if not is_finished(d)]
    for v, s, d in jobs:
        print(f"# {v} seed {s}: {'to run' if (v, s, d) in todo else 'finished, skipped'} ({d})", flush=True)
    args = [(task_name, v, s, overrides, str(d)) for v, s, d in todo]
    if ray_address is not None:
        _run_on_ray(args, ray_address)
    elif todo:
        workers = workers or os.cpu_count() or 1
        # one BLAS thread per process when processes share the cores (set before the workers import numpy)
        for name in THREAD_VARS:
            os.environ.setdefault(name, "1")
        # spawned, not forked: a forked worker keeps the parent's BLAS threads, whatever the variables say
        context = multiprocessing.get_context("spawn")
        with ProcessPoolExecutor(max_workers=min(workers, len(args)), mp_context=context,
                                 initializer=_init_worker, initargs=(os.getpid(),)) as pool:
            for (v, s, _), summary in zip(todo, pool.map(run_one, *zip(*args))):
                final = f"{summary['returns'][-1]:.4g}" if summary["returns"] else None
                stopped = f" stopped: {summary['stopped']}" if summary["stopped"] else ""
                print(f"# done {v} seed {s}: first_reward_episode={summary['first_reward_episode']} "
                      f"final_return={final}{stopped}", flush=True)
    summaries = [json.loads((d / "summary.json").read_text()) for _, _, d in jobs]
    (out / "summary.json").write_text(json.dumps(summaries, indent=2) + "\n")
    return summaries


def table(out: Path, summaries: list[dict], metric: str, last: int = 3) -> str:
    """A Markdown table of a sweep's runs: per (variant, seed), the first episode with a reward, `metric`
    (a key of the runs' records) in every episode, its mean over the last `last` episodes, and seconds.
    A run stopped by a DivergenceError says so after its last episode."""
    header = f"| variant | seed | first reward episode | {metric} per episode | mean, last {last} | seconds |"
    rows = [header, "|---|---|---|---|---|---|"]
    for summary in summaries:
        values = run_metric(run_dir(out, summary["variant"], summary["seed"]), metric)
        first = summary["first_reward_episode"] or "-"
        per_episode = " ".join(f"{v:.3g}" for v in values) + (" (stopped: diverged)" if summary.get("stopped") else "")
        tail = sum(values[-last:]) / len(values[-last:]) if values else float("nan")
        rows.append(f"| {summary['variant']} | {summary['seed']} | {first} | {per_episode} | {tail:.3g} | "
                    f"{summary['seconds']:.0f} |")
    return "\n".join(rows)


def _run_on_ray(args: list[tuple], address: str) -> None:
    try:
        import ray
    except ImportError as err:
        raise ImportError('--ray needs ray: pip install -e ".[ray]"') from err
    ray.init(address=None if address == "local" else address, ignore_reinit_error=True,
             runtime_env={"env_vars": {name: "1" for name in THREAD_VARS}})
    remote = ray.remote(num_cpus=1)(run_one)
    ray.get([remote.remote(*a) for a in args])


def parse_overrides(task: Task, items: list[str]) -> dict:
    """`--set` items FIELD=VALUE -> {field: value}, each read as the run scripts read `--FIELD`
    (runs.flag_type), and checked against `task`'s Config here rather than in every worker."""
    fields = {f.name for f in dataclasses.fields(Config)}
    overrides = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or key not in fields:
            raise ValueError(f"--set: expected FIELD=VALUE with a Config field, got {item!r}")
        overrides[key] = flag_type(getattr(task.config, key))(value)
    dataclasses.replace(task.config, **overrides)  # raises ValueError on a bad value
    return overrides


def main(argv: list[str] | None = None) -> list[dict]:
    parser = argparse.ArgumentParser(description="Run several seeds and variants of one DOVE task.")
    parser.add_argument("task", choices=sorted(TASKS))
    parser.add_argument("--variants", nargs="+", choices=sorted(VARIANTS), default=["dove", "dve", "single"])
    parser.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2, 3, 4])
    parser.add_argument("--episodes", type=int, help="episodes per run (Config.K)")
    parser.add_argument("--set", nargs="*", default=[], metavar="FIELD=VALUE",
                        help="Config overrides for every run, read as the run scripts' --FIELD flags, "
                             "e.g. --set B=50 value_hidden=128,128")
    parser.add_argument("--workers", type=int, help="parallel processes (default: all cores)")
    parser.add_argument("--ray", metavar="ADDRESS", help="run on a Ray cluster ('auto', 'local' or host:port)")
    parser.add_argument("--out", type=Path, help="sweep directory (default runs/sweep-<task>)")
    parser.add_argument("--metric", nargs="+", default=["return", "goal_steps"],
                        help="record keys to tabulate (and plot) per run, e.g. mean_x_velocity for the hopper")
    parser.add_argument("--plot", action="store_true", help="draw learning curves (needs the 'plot' extra)")
    args = parser.parse_args(argv)
    try:
        overrides = parse_overrides(TASKS[args.task], args.set)
    except (ValueError, argparse.ArgumentTypeError) as err:
        parser.error(str(err))
    if args.episodes is not None:
        overrides["K"] = args.episodes
    out = args.out or Path("runs") / f"sweep-{args.task}"
    out.mkdir(parents=True, exist_ok=True)
    summaries = sweep(args.task, args.variants, args.seeds, out, overrides=overrides, workers=args.workers,
                      ray_address=args.ray)
    try:  # a wrong key loses nothing: the runs are saved, and the same command prints at once
        for metric in args.metric:
            print(table(out, summaries, metric), flush=True)
    except ValueError as err:
        parser.error(str(err))
    if args.plot:
        from dove_ref.plots import plot_sweep

        for metric in args.metric:
            print(f"# wrote {plot_sweep(out, metric)}")
    return summaries


if __name__ == "__main__":
    main()
