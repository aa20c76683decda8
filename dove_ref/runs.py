"""Runs: the command line, output files, per-episode log and checkpoints shared by every example.

An example is a `Task` (an env id and the Config defaults that solve it) handed to `main`. A run writes

    DIR/config.json      the full Config
    DIR/metrics.jsonl    one JSON object per episode (episode is 1-based)
    DIR/summary.json     first_reward_episode, returns, goal_steps, ...
    DIR/checkpoint.npz   the agent after the last finished episode (atomic; `--resume` continues it)
    DIR/maps/epNNN.npz   for tasks with a 2-d state plane: the Figure 1 maps after each episode
    DIR/*.png            with --plot

and prints one `key=value` line per episode.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from dove_ref.agent import DOVE
from dove_ref.blocks import set_threads
from dove_ref.checkpoint import load_checkpoint, save_checkpoint
from dove_ref.checks import DivergenceError
from dove_ref.config import Config, field_docs
from dove_ref.maps import Plane, plane_maps

VARIANTS: dict[str, dict[str, object]] = {
    "dove": {},
    "dve": {"beta": 0.0},
    "single": {"M": 1, "beta": 0.0},
}
"""The paper's comparisons: DOVE; DVE, the same ensemble with a greedy value (beta = 0, Figure 2); and
a single particle with a greedy value (Appendix C)."""


@dataclass(frozen=True)
class Task:
    """An environment and the Config defaults we chose for it."""

    name: str
    env_id: str
    config: Config
    env_kwargs: tuple[tuple[str, object], ...] = ()
    plane: Plane | None = None
    """A 2-d state plane for the Figure 1 maps, or None."""
    info_keys: tuple[str, ...] = ()
    """Numeric `info` entries whose episode mean goes into each record (as mean_<key>)."""
    project_states: Callable[[np.ndarray], np.ndarray] | None = None
    """Maps initial conditions onto valid observations (DOVE's `project_states`), or None."""

    def make_env(self):
        import dove_envs  # noqa: F401  (registers the dove_envs/* ids)
        import gymnasium

        return gymnasium.make(self.env_id, **dict(self.env_kwargs))


def _parse_widths(text: str) -> tuple[int, ...]:
    return tuple(int(w) for w in text.split(",") if w)


def _parse_bool(text: str) -> bool:
    # argparse's type=bool would read "False" as True
    if text.lower() not in ("true", "false"):
        raise argparse.ArgumentTypeError(f"expected true or false, got {text!r}")
    return text.lower() == "true"


def _positive_int(text: str) -> int:
    if not (text.isdigit() and int(text) >= 1):
        raise argparse.ArgumentTypeError(f"expected an integer >= 1, got {text!r}")
    return int(text)


def flag_type(default: object) -> Callable[[str], object]:
    """How a Config field's command-line value is read (`--FIELD` here, `--set FIELD=` in a sweep),
    from the field's default: widths as 200,200, booleans as true/false, numbers by their type."""
    if isinstance(default, tuple):
        return _parse_widths
    if isinstance(default, bool):
        return _parse_bool
    return int if default is None else type(default)


def build_parser(task: Task) -> argparse.ArgumentParser:
    """--episodes, --seed, --beta, --M, --variant, --out, --plot, --resume, --quiet,
    --elementwise-threads, and every Config field."""
    parser = argparse.ArgumentParser(description=f"DOVE on {task.env_id}.")
    parser.add_argument("--variant", choices=sorted(VARIANTS), default="dove",
                        help="dove (M particles, beta > 0), dve (beta = 0) or single (M = 1, beta = 0)")
    parser.add_argument("--episodes", type=int, dest="K", help="episodes to run (Config.K)")
    parser.add_argument("--out", type=Path, help="run directory (default: runs/<task>-<variant>-...-seed<seed>)")
    parser.add_argument("--plot", action="store_true", help="write PNG figures (needs the 'plot' extra)")
    parser.add_argument("--resume", action="store_true", help="continue the run in --out from its checkpoint")
    parser.add_argument("--quiet", action="store_true", help="no per-episode lines")
    parser.add_argument("--elementwise-threads", type=_positive_int, default=1, metavar="N",
                        help="share the networks' elementwise work among N threads (same numbers; see "
                             "dove_ref.blocks: faster only with OPENBLAS_THREAD_TIMEOUT=14 in the environment)")
    docs = field_docs()
    for field in dataclasses.fields(Config):
        if field.name == "K":
            continue
        default = getattr(task.config, field.name)
        doc = docs[field.name].replace("%", "%%")  # argparse formats help strings with %
        parser.add_argument(f"--{field.name}", type=flag_type(default), help=f"{doc} (default {default})")
    return parser


def config_from_args(task: Task, args: argparse.Namespace) -> Config:
    """Task defaults, then the variant's overrides, then explicit flags."""
    values = dataclasses.asdict(task.config)
    values.update(VARIANTS[args.variant])
    values.update({k: v for k, v in vars(args).items() if k in values and v is not None})
    return Config(**values)


def default_run_dir(task: Task, variant: str, cfg: Config) -> Path:
    """runs/<task>-<variant>[-beta<b>-M<M>]-seed<seed>: the name says what ran."""
    base = Config(**{**dataclasses.asdict(task.config), **VARIANTS[variant], "seed": cfg.seed})
    extra = "".join(f"-{k}{getattr(cfg, k):g}" for k in ("beta", "M") if getattr(cfg, k) != getattr(base, k))
    return Path("runs") / f"{task.name}-{variant}{extra}-seed{cfg.seed}"


def format_record(record: dict) -> str:
    """One `key=value` log line."""
    return " ".join(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}" for k, v in record.items())


def _progress(phase: str, done: int, total: int) -> None:
    if sys.stderr.isatty():
        sys.stderr.write(f"\r  {phase} {done}/{total}   ")
        sys.stderr.flush()


def summarize(task: Task, variant: str, cfg: Config, records: list[dict], seconds: float,
              stopped: str | None = None) -> dict:
    """summary.json: first_reward_episode (first with any goal step, or None), returns, goal_steps, and
    `stopped`: None, or the DivergenceError that ended the run (a stopped run counts as finished: run
    again, it would diverge again, bit for bit)."""
    goal = [r["goal_steps"] for r in records]
    return {
        "task": task.name, "env_id": task.env_id, "variant": variant, "seed": cfg.seed, "episodes": len(records),
        "first_reward_episode": next((r["episode"] for r in records if r["goal_steps"] > 0), None),
        "returns": [r["return"] for r in records], "goal_steps": goal, "seconds": seconds,
        "finished": len(records) >= cfg.K or stopped is not None, "stopped": stopped,
    }


def run(task: Task, cfg: Config, out: Path, *, variant: str = "dove", plot: bool = False,
        resume: bool = False, quiet: bool = False) -> dict:
    """Train DOVE on the task for cfg.K episodes, writing the run directory. Returns the summary."""
    env = task.make_env()
    out.mkdir(parents=True, exist_ok=True)
    metrics_path, checkpoint_path = out / "metrics.jsonl", out / "checkpoint.npz"
    records: list[dict] = []
    if resume and checkpoint_path.exists():
        agent = load_checkpoint(checkpoint_path, env.observation_space, env.action_space, task.project_states)
        if dataclasses.replace(agent.config, K=cfg.K) != cfg:
            raise ValueError(f"--resume: the flags differ from the Config of the run in {out}; only --episodes may")
        agent.config = cfg
        lines = metrics_path.read_text().splitlines() if metrics_path.exists() else []
        records = [json.loads(line) for line in lines[: agent.episode]]
    else:
        agent = DOVE(env.observation_space, env.action_space, cfg, project_states=task.project_states)
    (out / "config.json").write_text(json.dumps(cfg.to_dict(), indent=2) + "\n")
    metrics_path.write_text("".join(json.dumps(r) + "\n" for r in records))
    if task.plane is not None and not (out / "maps" / "ep000.npz").exists():
        (out / "maps").mkdir(exist_ok=True)
        np.savez(out / "maps" / "ep000.npz", **plane_maps(agent, task.plane))  # before any training
    if not quiet:
        print(f"# {task.env_id} variant={variant} seed={cfg.seed} M={cfg.M} beta={cfg.beta} out={out}", flush=True)
    start = time.perf_counter() - sum(r["seconds"] for r in records)

    def on_episode(record: dict) -> None:
        records.append(record)
        with metrics_path.open("a") as f:
            f.write(json.dumps(record) + "\n")
        if task.plane is not None:
            np.savez(out / "maps" / f"ep{record['episode']:03d}.npz", **plane_maps(agent, task.plane))
        save_checkpoint(agent, checkpoint_path)
        if not quiet:
            sys.stderr.write("\r" if sys.stderr.isatty() else "")
            print(format_record(record), flush=True)

    remaining, stopped = cfg.K - agent.episode, None
    try:
        if remaining > 0:
            agent.train(env, remaining, on_episode=on_episode, on_progress=None if quiet else _progress,
                        info_keys=task.info_keys)
    except DivergenceError as err:  # the run directory keeps the episodes before it
        stopped = str(err)
        if not quiet:
            print(f"# stopped: {stopped}", flush=True)
    summary = summarize(task, variant, cfg, records, time.perf_counter() - start, stopped)
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    if plot:
        from dove_ref.plots import plot_run

        for path in plot_run(out):
            if not quiet:
                print(f"# wrote {path}")
    env.close()
    return summary


def run_metric(run_dir: Path, metric: str) -> list[float]:
    """`metric` in every episode of the run in `run_dir`: one key of its metrics.jsonl records."""
    lines = (Path(run_dir) / "metrics.jsonl").read_text().splitlines()
    rows = [json.loads(line) for line in lines]
    if rows and metric not in rows[0]:
        raise ValueError(f"metric {metric!r} is not in the records of {run_dir}; expected one of {sorted(rows[0])}")
    return [float(row[metric]) for row in rows]


def keep_freed_memory() -> bool:
    """Ask glibc (mallopt) to keep freed memory in this process instead of returning it to the OS, for
    the process's lifetime; False where that is not possible (not glibc). Process-wide, so only the
    owner of a process calls it: `main` (every example) and the workers of a local sweep do, the
    library on import does not. Same numbers, less time: a policy step allocates its rollout's caches
    afresh (up to 1.5 GB at the benchmark's humanoid size), and memory returned to the OS is zeroed
    by the kernel when faulted in again, which cost 20-40% of a step here (see the README's Benchmark).
    The same as MALLOC_MMAP_THRESHOLD_=33554432 MALLOC_TRIM_THRESHOLD_=2147483647
    MALLOC_TOP_PAD_=1073741824 in the environment."""
    import ctypes
    import ctypes.util

    try:
        mallopt = ctypes.CDLL(ctypes.util.find_library("c")).mallopt
    except (OSError, AttributeError, TypeError):
        return False
    M_TRIM_THRESHOLD, M_TOP_PAD, M_MMAP_THRESHOLD = -1, -2, -3  # malloc.h
    settings = ((M_MMAP_THRESHOLD, 32 * 2**20), (M_TRIM_THRESHOLD, 2**31 - 1), (M_TOP_PAD, 2**30))
    return all(mallopt(option, value) == 1 for option, value in settings)


def main(task: Task, argv: list[str] | None = None) -> dict:
    """Parse the command line and run; the body of every example script (it keeps freed memory in the
    process, see `keep_freed_memory`, and sets `blocks.set_threads` from --elementwise-threads)."""
    args = build_parser(task).parse_args(argv)
    keep_freed_memory()
    set_threads(args.elementwise_threads)
    cfg = config_from_args(task, args)
    out = args.out or default_run_dir(task, args.variant, cfg)
    summary = run(task, cfg, out, variant=args.variant, plot=args.plot, resume=args.resume, quiet=args.quiet)
    if summary["stopped"] is not None:  # exit status 1, with the message unless `run` printed it
        raise SystemExit(f"# stopped: {summary['stopped']}" if args.quiet else 1)
    if not args.quiet:
        print(f"# first_reward_episode={summary['first_reward_episode']} "
              f"final_goal_steps={summary['goal_steps'][-1] if summary['goal_steps'] else None} "
              f"seconds={summary['seconds']:.1f}")
    return summary
