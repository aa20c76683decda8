"""Runs: the command line, output files, per-episode log and checkpoints shared by every example.

An example is a `Task` (an env id and the Config defaults we chose for it) handed to `main`. A run writes

    DIR/config.json      the full Config (strict JSON, inf as "inf")
    DIR/metrics.jsonl    one JSON object per episode (episode is 1-based)
    DIR/summary.json     first_reward_episode, returns, goal_steps, ...; after every episode and at the end
    DIR/checkpoint.npz   the agent after the last finished episode (atomic; `--resume` continues it)
    DIR/maps/epNNN.npz   with a 2-d state plane (task.plane): the Figure 1 maps at ep000 (untrained), after each episode
    DIR/*.png            with --plot (a later episode removes them: --plot draws them again)

and prints one `key=value` line per episode. A fresh run refuses a directory that holds a run unless
told to overwrite it (run_files.check_run_dir).
"""

from __future__ import annotations

import argparse
import dataclasses
import signal
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import NoReturn

import numpy as np

from dove_ref.agent import DOVE
from dove_ref.blocks import set_threads
from dove_ref.checkpoint import CheckpointError, load_checkpoint, save_checkpoint
from dove_ref.checks import DivergenceError, EnvDataError
from dove_ref.config import Config
from dove_ref.flags import Once, add_config_flags, directory, positive_int
from dove_ref.maps import plane_maps
from dove_ref.run_files import (
    append_record,
    check_run_dir,
    clear_run,
    make_dir,
    read_records,
    read_summary,
    remove_figures,
    run_metric,
    summarize,
    write_json,
    write_records,
)
from dove_ref.tasks import Task

__all__ = ["VARIANTS", "build_parser", "check_variants", "config_from_args", "keep_freed_memory", "main", "run",
           "run_metric"]

VARIANTS: dict[str, dict[str, object]] = {"dove": {}, "dve": {"beta": 0.0}, "single": {"M": 1, "beta": 0.0}}
"""The paper's comparisons: DOVE; DVE, the same ensemble with a greedy value (beta = 0, Figure 2); and
a single particle with a greedy value (Appendix C)."""


def build_parser(task: Task, parents: Sequence[argparse.ArgumentParser] = (),
                 prog: str | None = None) -> argparse.ArgumentParser:
    """--episodes, --seed, --beta, --M, --variant, --out, --plot, --resume, --overwrite, --quiet,
    --elementwise-threads, every Config field (flags.add_config_flags), and the flags of `parents` (a script's
    own, such as hopper.py's --reward: listed in --help, parsed and not used here). `prog`: the usage line's
    command (default the script's name), with the arguments before the flags (`any_env.py Pendulum-v1`)."""
    # a short usage line: argparse's own lists every Config field (about 40 lines) above each usage error
    usage = "%(prog)s [--variant V] [--seed S] [--episodes K] [--out DIR] [--resume] [--plot] [--FIELD VALUE ...] "
    parser = argparse.ArgumentParser(prog=prog, description=f"DOVE on {task.env_id}.", parents=list(parents),
                                     usage=usage + "(--help lists every flag)", allow_abbrev=False)
    parser.add_argument("--variant", choices=sorted(VARIANTS), default="dove", action=Once,
                        help="dove (M particles, beta > 0), dve (beta = 0) or single (M = 1, beta = 0)")
    parser.add_argument("--episodes", type=positive_int, dest="K", metavar="K", default=argparse.SUPPRESS, action=Once,
                        help=f"episodes to run (Config.K; default {task.config.K}); with --resume, the episodes the "
                             f"run goes on to, also without this flag ({task.config.K})")
    parser.add_argument("--out", type=directory, action=Once,
                        help="run directory (default runs/<task>-<variant>[-beta<b>][-M<M>]-seed<seed>: the name "
                             "holds beta and M only where they differ from the variant's and no other flag, so a "
                             "run there with other flags is refused; see --resume and --overwrite)")
    parser.add_argument("--plot", action="store_true", help="write PNG figures (needs the 'plot' extra)")
    parser.add_argument("--resume", action="store_true",
                        help="continue the run in --out from its checkpoint to --episodes (default the task's K); "
                             "the other flags must be the run's; an error if --out holds no checkpoint")
    parser.add_argument("--overwrite", action="store_true",
                        help="replace a run already in --out (its files are removed first); without it, a run "
                             "that is not --resume refuses a directory that holds one")
    parser.add_argument("--quiet", action="store_true", help="no per-episode lines, no last line")
    parser.add_argument("--elementwise-threads", type=positive_int, default=1, metavar="N", action=Once,
                        help="share the networks' elementwise work among N threads (same numbers; see "
                             "dove_ref.blocks: faster only with OPENBLAS_THREAD_TIMEOUT=14 in the environment)")
    add_config_flags(parser, task.config, skip=("K",))
    return parser


def check_variants(variants: list[str], overrides: dict) -> None:
    """ValueError if an override makes a run other than its variant's name says: dve and single fix beta = 0
    (single also M = 1), and dove is optimistic (beta > 0) with an ensemble (M > 1). dove's own beta and M
    may change (`--variants dove --set beta=2.0`, `--variant dove --beta 2`), as may dve's M."""
    for v in variants:
        fixed = {k: VARIANTS[v][k] for k in overrides if k in VARIANTS[v] and overrides[k] != VARIANTS[v][k]}
        if fixed:
            raise ValueError(f"{' '.join(f'{k}={overrides[k]}' for k in fixed)}: the variant {v} has "
                             f"{', '.join(f'{k} = {value}' for k, value in fixed.items())}")
        if (v == "dove" and overrides.get("beta") == 0.0) or (v != "single" and overrides.get("M", 2) < 2):
            given = " ".join(f"{k}={overrides[k]}" for k in ("beta", "M") if k in overrides)
            raise ValueError(f"{given}: not a {v} run (dove: beta > 0, M > 1; dve: beta 0, M > 1; single: M 1, "
                             "beta 0)")


def variant_config(task: Task, variant: str, overrides: dict) -> Config:
    """The Config of a run: the task's defaults, then the variant's beta and M, then `overrides`."""
    return Config(**{**dataclasses.asdict(task.config), **VARIANTS[variant], **overrides})


def config_from_args(task: Task, args: argparse.Namespace) -> Config:
    """`variant_config` with the flags given (flags not given are not in `args`)."""
    given = {k: v for k, v in vars(args).items() if k in dataclasses.asdict(task.config)}
    check_variants([args.variant], given)
    return variant_config(task, args.variant, given)


def default_run_dir(task: Task, variant: str, cfg: Config) -> Path:
    """runs/<task>-<variant>[-beta<b>][-M<M>]-seed<seed>: the variant, the seed, and beta and M where they
    differ from the variant's; no other field (a run with other flags there is refused, check_run_dir)."""
    base = variant_config(task, variant, {"seed": cfg.seed})
    extra = "".join(f"-{k}{getattr(cfg, k):g}" for k in ("beta", "M") if getattr(cfg, k) != getattr(base, k))
    return Path("runs") / f"{task.dir_name}-{variant}{extra}-seed{cfg.seed}"


def format_record(record: dict) -> str:
    """One `key=value` log line."""
    return " ".join(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}" for k, v in record.items())


def outcome(task: Task, summary: dict) -> str:
    """What a run found, as `key=value`s: when it first found the reward and its last episode's goal steps
    for a task with a goal, its last return for one without."""
    if task.goal:
        final = summary["goal_steps"][-1] if summary["goal_steps"] else None
        return f"first_reward_episode={summary['first_reward_episode']} final_goal_steps={final}"
    return f"final_return={summary['returns'][-1] if summary['returns'] else None}"


def _progress(phase: str, done: int, total: int) -> None:
    if sys.stderr.isatty():
        sys.stderr.write(f"\r  {phase} {done}/{total}   ")
        sys.stderr.flush()


def run(task: Task, cfg: Config, out: Path, *, variant: str = "dove", plot: bool = False,
        resume: bool = False, overwrite: bool = False, quiet: bool = False) -> dict:
    """Train DOVE on the task for cfg.K episodes, writing the run directory. Returns the summary.

    `resume` continues the run in `out` (ValueError if it has no checkpoint, is another task's or another
    Config's but for K, or has more than cfg.K episodes; CheckpointError if its checkpoint cannot be restored);
    otherwise `out` must hold no run, or `overwrite` removes the one there first (run_files.check_run_dir).
    ValueError too if `out` cannot be made."""
    check_run_dir(task.name, cfg, out, resume=resume, overwrite=overwrite)
    make_dir(out)
    env = task.make_env()
    metrics_path, checkpoint_path = out / "metrics.jsonl", out / "checkpoint.npz"
    records: list[dict] = []
    earlier = 0.0  # seconds of the run's earlier sessions
    if resume:
        agent = load_checkpoint(checkpoint_path, env.observation_space, env.action_space, task.project_states)
        agent.config = cfg
        records = read_records(out)[: agent.episode]  # a line past the checkpoint is an unfinished episode's
        saved = read_summary(out)
        # the summary's seconds (maps and checkpoints too), unless out of step with the checkpoint (stopped between
        # the two writes, or an old run's summary, written at the end only): then the episodes' own
        earlier = saved["seconds"] if saved and saved["episodes"] == len(records) else sum(
            r["seconds"] for r in records)
    else:
        clear_run(out)  # empty unless `overwrite` (check_run_dir)
        agent = DOVE(env.observation_space, env.action_space, cfg, project_states=task.project_states)
    write_json(out / "config.json", cfg.to_dict())
    write_records(metrics_path, records)
    if task.plane is not None and not (out / "maps" / "ep000.npz").exists():
        (out / "maps").mkdir(exist_ok=True)
        np.savez(out / "maps" / "ep000.npz", **plane_maps(agent, task.plane))  # before any training
    if not quiet:
        print(f"# {task.env_id} variant={variant} seed={cfg.seed} M={cfg.M} beta={cfg.beta} out={out}", flush=True)
    start = time.perf_counter()

    def on_episode(record: dict) -> None:
        records.append(record)
        append_record(metrics_path, record)
        remove_figures(out)  # they drew fewer episodes; --plot draws them again at the end
        if task.plane is not None:
            np.savez(out / "maps" / f"ep{record['episode']:03d}.npz", **plane_maps(agent, task.plane))
        save_checkpoint(agent, checkpoint_path, task=task.name)
        seconds = earlier + time.perf_counter() - start
        write_json(out / "summary.json", summarize(task, variant, cfg, records, seconds))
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
    summary = summarize(task, variant, cfg, records, earlier + time.perf_counter() - start, stopped)
    write_json(out / "summary.json", summary)
    if plot:
        from dove_ref.plots import plot_run

        for path in plot_run(out) if records else []:  # stopped in its first episode: nothing to draw
            if not quiet:
                print(f"# wrote {path}")
    env.close()
    return summary


def keep_freed_memory() -> bool:
    """Ask glibc (mallopt) to keep freed memory in this process for its lifetime, instead of returning it to
    the OS, which zeroes it when faulted in again: 20-40% of a step here, whose rollout caches are allocated
    afresh (README, Benchmark). False where not glibc. Process-wide, so only a process's owner calls it: `main`
    and a local sweep's workers do, the library on import does not. The same as MALLOC_MMAP_THRESHOLD_=33554432
    MALLOC_TRIM_THRESHOLD_=2147483647 MALLOC_TOP_PAD_=1073741824 in the environment."""
    import ctypes.util  # binds ctypes too

    try:
        mallopt = ctypes.CDLL(ctypes.util.find_library("c")).mallopt
    except (OSError, AttributeError, TypeError):
        return False
    M_TRIM_THRESHOLD, M_TOP_PAD, M_MMAP_THRESHOLD = -1, -2, -3  # malloc.h
    settings = ((M_MMAP_THRESHOLD, 32 * 2**20), (M_TRIM_THRESHOLD, 2**31 - 1), (M_TOP_PAD, 2**30))
    return all(mallopt(option, value) == 1 for option, value in settings)


def exit_interrupted(how_to_go_on: str) -> NoReturn:
    """Exit after Ctrl-C (the run script's and the sweep's): status 130, `# interrupted` + how_to_go_on on stderr."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # exiting: a second Ctrl-C would only add a traceback
    print(f"\n# interrupted{how_to_go_on}", file=sys.stderr, flush=True)
    raise SystemExit(130) from None


def _how_to_go_on(out: Path) -> str:
    """What the same command does next, for a run stopped mid-episode by Ctrl-C."""
    if (out / "checkpoint.npz").exists():
        return f": {out} keeps the episodes the run finished; the same command with --resume continues it"
    return f" before the run saved a checkpoint: the same command with --overwrite starts it in {out} again"


def failed(err: EnvDataError | MemoryError, *, sweep: bool = False) -> str:
    """The lines of a run (or sweep) stopped by its env's output or the machine's memory. The same command
    fails again: a resumed run keeps its Config and replays the failed episode from the same RNG states."""
    memory = isinstance(err, MemoryError)
    then = (f"the same sizes run out again; smaller ones need {'another --out' if sweep else '--overwrite'}" if memory
            else "once the env is mended, the same command " + ("resumes the runs" if sweep else "with --resume runs "
                                                                "the failed episode again (--overwrite if the first)"))
    # Ray's error holds the run's own as its cause, without the remote traceback
    return f"# failed: {'out of memory: ' if memory else ''}{getattr(err, 'cause', err)}\n# stopped: {then}"


def main(task: Task, argv: list[str] | None = None, parents: Sequence[argparse.ArgumentParser] = (),
         prog: str | None = None) -> dict:
    """Parse the command line and run: every example script's body (it keeps freed memory, `keep_freed_memory`,
    and sets `blocks.set_threads` from --elementwise-threads). Bad flags, a run directory the run may not write,
    a checkpoint that cannot be restored, an env whose package is missing and a missing matplotlib for --plot
    are argparse errors, before any training."""
    parser = build_parser(task, parents, prog)
    args = parser.parse_args(argv)
    try:
        cfg = config_from_args(task, args)
        out = args.out or default_run_dir(task, args.variant, cfg)
        task.check_env(cfg)  # first: a missing package is the first thing to mend
        check_run_dir(task.name, cfg, out, resume=args.resume, overwrite=args.overwrite)
        if args.plot:
            from dove_ref.plots import require_matplotlib

            require_matplotlib()
        make_dir(out)  # last: a refused run makes no directory
    except (ValueError, ImportError) as err:
        parser.error(str(err))
    keep_freed_memory()
    set_threads(args.elementwise_threads)
    try:
        summary = run(task, cfg, out, variant=args.variant, plot=args.plot, resume=args.resume,
                      overwrite=args.overwrite, quiet=args.quiet)
    except KeyboardInterrupt:  # Ctrl-C: the traceback would only say where in the episode it came
        exit_interrupted(_how_to_go_on(out))
    except (EnvDataError, MemoryError) as err:  # the env's or the sizes' fault, not the code's: no traceback
        raise SystemExit(failed(err)) from None
    except CheckpointError as err:  # an array that check_run_dir's header did not read: still before any training
        parser.error(str(err))
    if summary["stopped"] is not None:  # exit status 1, with the message unless `run` printed it
        raise SystemExit(f"# stopped: {summary['stopped']}" if args.quiet else 1)
    if not args.quiet:
        print(f"# {outcome(task, summary)} seconds={summary['seconds']:.1f}")
    return summary
