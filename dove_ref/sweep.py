"""Sweeps: several seeds and variants of one task in one command, on this machine's cores or on Ray.

    python -m dove_ref.sweep sparse_pendulum --variants dove dve single --seeds 0 1 2 3 4
    python -m dove_ref.sweep hopper --seeds 0 1 2 --ray auto        # the same on a Ray cluster

Each (variant, seed) is an ordinary run (`runs.run`) in its own process, writing
`OUT/<variant>-seed<seed>/`; its numbers are those of the same run started alone with the same BLAS
thread count (every random stream comes from the seed; nothing is shared between runs). Before any
worker starts, each run directory is compared with the run asked for (`plan`): a finished run of the
same Config is skipped; one with fewer episodes than asked for (unfinished, or --episodes grew) is
resumed; one of another Config (any field but K) is refused, naming the fields, and so is asking for
fewer episodes than a run has. So a stopped sweep started again continues where it was. At the end,
OUT/summary.json gathers the runs of this command, a table per --metric gives each run and each
variant's mean over its seeds (`plots.table`, `plots.variant_table`), and, with --plot,
learning_curves_*.png shows the same runs (without it, an earlier command's are removed).
"""

from __future__ import annotations

import argparse
import dataclasses
import os
from collections.abc import Mapping
from pathlib import Path

from dove_ref.agent import record_keys
from dove_ref.checkpoint import checkpoint_header, load_checkpoint
from dove_ref.checks import EnvDataError
from dove_ref.config import Config
from dove_ref.flags import Once, check_unique, directory, parse_field, positive_int, seed_int
from dove_ref.plots import table, variant_table
from dove_ref.run_files import (
    SWEEP_FIGURES,
    config_differences,
    make_dir,
    read_config,
    read_summary,
    remove_figures,
    run_files,
    summary_kind,
    sweep_run_dir,
    write_json,
)
from dove_ref.runs import VARIANTS, check_variants, exit_interrupted, failed, outcome
from dove_ref.tasks import TASKS, Task, get_task
from dove_ref.workers import require_ray, run_config, run_local, run_on_ray

NOT_SET = {"seed": "--seeds", "K": "--episodes"}
"""Config fields that --set may not change, and the flag that sets each."""


run_dir = sweep_run_dir  # OUT/<variant>-seed<seed>


def _status(task_name: str, cfg: Config, directory: Path) -> str:
    """'run', 'resume' or 'skip' for the run of `cfg` in `directory`; ValueError if the run there is of
    another task or Config (but K), or has more episodes than cfg.K."""
    saved = read_config(directory)
    if saved is None:
        return "run"
    summary = read_summary(directory) or {}
    checkpoint = directory / "checkpoint.npz"
    # a resume continues the checkpoint's Config (run_files.check_resume), a fresh start config.json's
    task, run_cfg, done = checkpoint_header(checkpoint) if checkpoint.exists() else (None, saved, 0)
    task = task or summary.get("task")  # older checkpoints do not hold their task
    problems = config_differences(run_cfg, cfg)
    if task is not None and task != task_name:
        problems.insert(0, f"a run of {task}, not {task_name}")
    if cfg.K < done:
        problems.append(f"K: {done} episodes in the run, {cfg.K} given (--episodes may grow, not shrink)")
    if problems:
        raise ValueError(f"{directory}: " + "; ".join(problems))
    if summary.get("stopped") or (summary.get("finished") and saved.K == cfg.K):
        return "skip"  # a stopped run would stop again, bit for bit
    return "resume" if checkpoint.exists() else "run"


def check_checkpoints(task: Task, jobs: list[tuple[str, int, Path, str]]) -> None:
    """CheckpointError (a ValueError) naming the first run to resume whose checkpoint the agent cannot restore:
    `plan` read the checkpoints' headers, this their arrays, so that a bad one stops the sweep before any worker."""
    resumes = [directory / "checkpoint.npz" for _, _, directory, status in jobs if status == "resume"]
    if not resumes:
        return
    env = task.make_env()
    try:
        for path in resumes:
            load_checkpoint(path, env.observation_space, env.action_space, task.project_states)
    finally:
        env.close()


def plan(task_name: str, variants: list[str], seeds: list[int], out: Path,
         overrides: dict | None = None) -> list[tuple[str, int, Path, str]]:
    """(variant, seed, directory, 'run' | 'resume' | 'skip') per run of the sweep, in (variant, seed)
    order; ValueError, before anything runs, for an unknown task, a repeated variant or seed, an `out` that
    holds a run, or run directories that hold another Config's runs (each named, with the fields that differ)."""
    get_task(task_name)  # a task's name or a gymnasium env id, else ValueError
    if "seed" in (overrides or {}):
        raise ValueError("overrides: seed is set by --seeds, not per sweep")
    check_variants(variants, overrides or {})
    check_unique("variants", variants)  # two workers would write one run directory at once
    check_unique("seeds", seeds)
    found = {p.relative_to(out).parts[0] for p in run_files(Path(out))} - {"summary.json"}
    if summary_kind(out) == "run":  # not a sweep's own list of its runs (nor a damaged file, written over)
        found.add("summary.json")
    found = sorted(found)
    if found:  # the sweep would write its summary.json over the run's
        raise ValueError(f"{out} holds a run ({', '.join(found)}), not a sweep's runs; give the sweep another --out")
    jobs, problems = [], []
    for v in variants:
        for s in seeds:
            cfg, directory = run_config(task_name, v, s, overrides or {}), run_dir(out, v, s)
            if directory.exists() and not directory.is_dir():
                problems.append(f"{directory}: a file where the sweep keeps that run's directory")
                continue
            try:
                jobs.append((v, s, directory, _status(task_name, cfg, directory)))
            except ValueError as err:  # every such run is named at once
                problems.append(str(err))
    if problems:
        raise ValueError("the sweep asks for other runs than those in its directory: " + " | ".join(problems)
                         + ". Give the runs' own --set and no fewer --episodes, or another --out")
    return jobs


def sweep(task_name: str, variants: list[str], seeds: list[int], out: Path, *, overrides: dict | None = None,
          workers: int | None = None, ray_address: str | None = None) -> list[dict]:
    """Run every (variant, seed) as `plan` says; return all their summaries, in (variant, seed) order
    (also written to OUT/summary.json, which `plots.plot_sweep` draws)."""
    overrides = overrides or {}
    return run_jobs(task_name, plan(task_name, variants, seeds, out, overrides), out, overrides, workers, ray_address)


def run_jobs(task_name: str, jobs: list[tuple[str, int, Path, str]], out: Path, overrides: dict, workers: int | None,
             ray_address: str | None) -> list[dict]:
    """`sweep` of the jobs that `plan` gave (the command line plans first, to refuse a bad sweep as a usage error)."""
    make_dir(out)
    labels = {"run": "to run", "resume": "to resume", "skip": "finished, skipped"}
    for v, s, d, status in jobs:
        print(f"# {v} seed {s}: {labels[status]} ({d})", flush=True)
    todo = [(v, s, d) for v, s, d, status in jobs if status != "skip"]
    args = [(task_name, v, s, overrides, str(d)) for v, s, d in todo]
    if todo:
        task = get_task(task_name)
        ended = (run_on_ray(args, ray_address) if ray_address is not None
                 else run_local(args, workers or os.cpu_count() or 1))
        for i, summary in ended:
            v, s, _ = todo[i]
            stopped = f" stopped: {summary['stopped']}" if summary["stopped"] else ""
            print(f"# done {v} seed {s}: {outcome(task, summary)}{stopped}", flush=True)
    summaries = [read_summary(d) for _, _, d, _ in jobs]
    write_json(out / "summary.json", summaries)
    remove_figures(out, SWEEP_FIGURES)  # an earlier command's runs; --plot draws this one's
    return summaries


def default_metrics(task: Task) -> list[str]:
    """The sweep's tables without --metric: return, and goal_steps if the task has a goal region, else the
    episode means of its info entries (mean_<key>)."""
    return ["return", "goal_steps"] if task.goal else ["return", *(f"mean_{key}" for key in task.info_keys)]


def check_metrics(task_name: str, metrics: list[str]) -> None:
    """ValueError unless every metric is a key of the task's run records (agent.record_keys)."""
    keys = record_keys(get_task(task_name).info_keys)
    unknown = [m for m in metrics if m not in keys]
    if unknown:
        raise ValueError(f"--metric {' '.join(unknown)}: not a key of {task_name}'s records; expected one of "
                         f"{', '.join(keys)}")


def parse_overrides(task: Task, items: list[str], not_set: Mapping[str, str] = NOT_SET) -> dict:
    """`--set` items FIELD=VALUE -> {field: value}, each read as the run scripts read `--FIELD`
    (flags.parse_field), and checked against `task`'s Config here rather than in every worker. The fields
    of `not_set` are refused, each naming what sets it (the sweep's seed and K have their own flags); a
    beta or an M that contradicts a variant is refused later, by `check_variants`."""
    fields = {f.name for f in dataclasses.fields(Config)}
    overrides = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or key not in fields:
            raise ValueError(f"--set: expected FIELD=VALUE with a Config field, got {item!r}")
        if key in not_set:
            raise ValueError(f"--set {item}: {key} is set by {not_set[key]}, not --set")
        if key in overrides:
            raise ValueError(f"--set: {key} given twice ({key}={overrides[key]!r} and {item}); expected each "
                             "field once")
        overrides[key] = parse_field(key, value)
    dataclasses.replace(task.config, **overrides)  # raises ValueError on a bad value
    return overrides


def build_parser() -> argparse.ArgumentParser:
    """The sweep's command line; every number is checked here, before any run starts."""
    parser = argparse.ArgumentParser(description="Run several seeds and variants of one DOVE task.", allow_abbrev=False)
    parser.add_argument("task", help=f"a task ({', '.join(TASKS)}) or a gymnasium env id with Box spaces, "
                                     "run with the Config defaults (dove_ref.tasks.get_task)")
    parser.add_argument("--variants", nargs="+", action=Once, choices=sorted(VARIANTS),
                        default=["dove", "dve", "single"],
                        help="variants to run, each once (default dove dve single)")
    parser.add_argument("--seeds", nargs="+", action=Once, type=seed_int, default=[0, 1, 2, 3, 4],
                        help="seeds to run, each once (default 0 1 2 3 4)")
    episodes = ", ".join(f"{name} {task.config.K}" for name, task in TASKS.items())
    parser.add_argument("--episodes", type=positive_int, action=Once,
                        help=f"episodes per run (Config.K; default the task's: {episodes}; an env id's "
                             f"{Config().K}); a finished run "
                             "of fewer episodes is continued to them")
    parser.add_argument("--set", nargs="*", action=Once, default=[], metavar="FIELD=VALUE",
                        help="Config overrides for every run, read as the run scripts' --FIELD flags, "
                             "e.g. --set B=50 value_hidden=128,128 clip_rollout_states=true; not seed (--seeds) or K "
                             "(--episodes), nor a beta or M that contradicts a variant (dve and single: beta 0; "
                             "single: M 1; dove: beta > 0, M > 1). A run directory of other "
                             "overrides is refused, naming the fields")
    parser.add_argument("--workers", type=positive_int, action=Once,
                        help="parallel processes, >= 1 (default: all cores)")
    parser.add_argument("--ray", metavar="ADDRESS", action=Once,
                        help="run on a Ray cluster ('auto', 'local' or host:port)")
    parser.add_argument("--out", type=directory, action=Once, help="sweep directory (default runs/sweep-<task>)")
    parser.add_argument("--metric", nargs="+", action=Once,
                        help="record keys to tabulate (and plot) per run, e.g. mean_healthy for the hopper "
                             "(default: return and goal_steps for a task with a goal region; return and the task's "
                             "info means otherwise, the hopper's mean_x_velocity and mean_healthy)")
    parser.add_argument("--plot", action="store_true",
                        help="draw learning curves of this command's runs (needs the 'plot' extra)")
    return parser


def main(argv: list[str] | None = None) -> list[dict]:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        task = get_task(args.task)
        out = args.out or Path("runs") / f"sweep-{task.dir_name}"
        overrides = parse_overrides(task, args.set)
        if args.episodes is not None:
            overrides["K"] = args.episodes
        if args.metric is None:
            args.metric = default_metrics(task)
        jobs = plan(args.task, args.variants, args.seeds, out, overrides)
        check_metrics(args.task, args.metric)
        task.check_env(run_config(args.task, args.variants[0], args.seeds[0], overrides))
        check_checkpoints(task, jobs)
        if args.ray is not None:
            require_ray()
        if args.plot:
            from dove_ref.plots import require_matplotlib

            require_matplotlib()
        make_dir(out)  # last: a refused run makes no directory
    except (ValueError, ImportError) as err:
        parser.error(str(err))
    try:
        summaries = run_jobs(args.task, jobs, out, overrides, args.workers, args.ray)
    except KeyboardInterrupt:  # Ctrl-C; the local workers are terminated, Ray's tasks cancelled (workers.py)
        exit_interrupted(": each run keeps the episodes it finished; the same command again resumes them")
    except (EnvDataError, MemoryError) as err:  # an env's bad output or sizes too large; the rest stop as on Ctrl-C
        raise SystemExit(failed(err, sweep=True)) from None
    try:  # runs of an older version may lack a key that check_metrics knows; their files are kept either way
        for metric in args.metric:
            print(table(out, summaries, metric, goal=task.goal), flush=True)
            print(variant_table(out, summaries, metric), flush=True)
    except ValueError as err:
        parser.error(str(err))
    if args.plot:
        from dove_ref.plots import plot_sweep

        for metric in args.metric:
            print(f"# wrote {plot_sweep(out, metric)}")
    return summaries


if __name__ == "__main__":
    main()
