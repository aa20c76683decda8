"""The files of a run directory: reading and writing them, and the checks that keep them one run's.

    config.json     the Config, strict JSON: an infinite value is written as the string "inf" (or "-inf")
    metrics.jsonl   one record per episode
    summary.json    rewritten after every episode and at the end (`finished`: all K episodes done, or stopped)
    checkpoint.npz  the agent after the last finished episode, tied to its task (checkpoint.py)
    maps/epNNN.npz  the Figure 1 maps; *.png the figures of plots.plot_run

A fresh run never mixes with an earlier one's files: it refuses a directory that holds a run unless
told to overwrite it, and then removes that run's files first (`check_run_dir`, `clear_run`).
"""

from __future__ import annotations

import dataclasses
import json
import os
from pathlib import Path
from typing import TYPE_CHECKING

from dove_ref.checkpoint import checkpoint_header
from dove_ref.config import Config

if TYPE_CHECKING:  # for annotations only: importing tasks imports the envs
    from dove_ref.tasks import Task

RUN_FILES = ("config.json", "metrics.jsonl", "summary.json", "checkpoint.npz", "checkpoint.npz.tmp")
FIGURES = ("learning_curve.png", "fig1_*.png")
"""The figures plots.plot_run writes into a run directory (glob patterns)."""
SWEEP_FIGURES = ("learning_curves_*.png",)
"""The figures plots.plot_sweep writes into a sweep's directory (glob patterns)."""


def remove_figures(directory: Path, patterns: tuple[str, ...] = FIGURES) -> None:
    """Remove the figures of `patterns` from directory, for a command that changes what they show: without
    --plot to redraw them, they would describe an earlier state beside the new records."""
    for pattern in patterns:
        for path in Path(directory).glob(pattern):
            path.unlink()


def write_records(path: Path, records: list[dict]) -> None:
    """A metrics.jsonl of these episode records, one JSON object per line (`read_records` reads it)."""
    Path(path).write_text("".join(json.dumps(r) + "\n" for r in records))


def append_record(path: Path, record: dict) -> None:
    """One more line of a metrics.jsonl that `write_records` began."""
    with Path(path).open("a") as f:
        f.write(json.dumps(record) + "\n")


def write_json(path: Path, data: object) -> None:
    """Strict JSON (no NaN or Infinity), written atomically: a run stopped mid-write keeps the old file."""
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(data, indent=2, allow_nan=False) + "\n")
    os.replace(tmp, path)


def make_dir(path: Path) -> None:
    """Make the directory path (and its parents), or ValueError saying why it cannot be made: a run or a
    sweep checks this before it trains, instead of failing in its first write."""
    try:
        Path(path).mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise ValueError(f"{path}: cannot make this directory ({err.strerror}); give an --out that can be "
                         "written") from err


def read_json(path: Path, what: str) -> object:
    """The JSON in `path`, or ValueError naming the file and `what` it was expected to hold."""
    try:
        return json.loads(Path(path).read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise ValueError(f"{path}: expected {what} in JSON ({err})") from err


SUMMARY_KEYS = ("task", "variant", "seed", "episodes", "returns", "goal_steps", "seconds", "finished")
"""The keys of summary.json (`summarize`) that every version of this package wrote and reads back."""


def summarize(task: Task, variant: str, cfg: Config, records: list[dict], seconds: float,
              stopped: str | None = None) -> dict:
    """summary.json: whether the task has a goal region, first_reward_episode (first with any goal step, or
    None), returns, goal_steps, the seconds of every session of the run, and `stopped`: None, or the
    DivergenceError that ended the run (a stopped run counts as finished: run again, it would diverge again,
    bit for bit)."""
    return {"task": task.name, "env_id": task.env_id, "goal": task.goal, "variant": variant, "seed": cfg.seed,
            "episodes": len(records), "first_reward_episode": first_reward_episode(records),
            "returns": [r["return"] for r in records], "goal_steps": [r["goal_steps"] for r in records],
            "seconds": seconds, "finished": len(records) >= cfg.K or stopped is not None, "stopped": stopped}


def read_config(run_dir: Path) -> Config | None:
    """The Config in run_dir/config.json, or None if there is none; ValueError naming the file if it is not one."""
    path = Path(run_dir) / "config.json"
    if not path.exists():
        return None
    data = read_json(path, "a run's Config")
    try:
        if not isinstance(data, dict):
            raise ValueError(f"expected an object of Config fields, got {type(data).__name__}")
        return Config.from_dict(data)
    except (ValueError, TypeError) as err:  # TypeError: a field of the wrong type that Config does not convert
        raise ValueError(f"{path}: cannot be read as a run's Config ({err})") from err


def read_records(run_dir: Path) -> list[dict]:
    """The records of run_dir/metrics.jsonl (none if it does not exist). A last line without its newline
    is read if it is a whole JSON record (a file written by other means) and left out if it is cut off: a
    run stopped while appending it had not checkpointed that episode. ValueError if any other line is not
    a JSON record."""
    path = Path(run_dir) / "metrics.jsonl"
    if not path.exists():
        return []
    text = path.read_text()
    lines = text.split("\n")
    complete, cut = lines[:-1], lines[-1]  # cut: "" after a final newline, else the unfinished line
    records = []
    for number, line in enumerate(complete, 1):
        try:
            record = json.loads(line)
        except json.JSONDecodeError as err:
            raise ValueError(f"{path}, line {number}: expected one JSON record per line ({err})") from err
        if not (isinstance(record, dict) and "episode" in record):
            raise ValueError(f"{path}, line {number}: expected an episode's record, an object with an 'episode', "
                             f"got {line[:60]!r}")
        records.append(record)
    if cut.strip():
        try:
            records.append(json.loads(cut))  # a file written by other means may end without a newline
        except json.JSONDecodeError:
            pass
    return records


def first_reward_episode(records: list[dict]) -> int | None:
    """The first episode of these records with a step in the goal (a reward found), or None."""
    return next((r["episode"] for r in records if r["goal_steps"] > 0), None)


def read_summary(run_dir: Path) -> dict | None:
    """run_dir/summary.json, or None if there is none; ValueError naming the file if it is not a run's summary."""
    path = Path(run_dir) / "summary.json"
    if not path.exists():
        return None
    summary = read_json(path, "a run's summary")
    expected = f"{path}: expected a run's summary, an object with {', '.join(SUMMARY_KEYS)}"
    if not isinstance(summary, dict):
        raise ValueError(f"{expected}; got {type(summary).__name__}")
    missing = [key for key in SUMMARY_KEYS if key not in summary]
    if missing:
        raise ValueError(f"{expected}; it lacks {', '.join(missing)}")
    return summary


def run_metric(run_dir: Path, metric: str) -> list[float]:
    """`metric` in every episode of the run in `run_dir`: one key of its metrics.jsonl records."""
    if not (Path(run_dir) / "metrics.jsonl").exists():
        raise ValueError(f"{run_dir}: no metrics.jsonl; expected a run directory")
    rows = read_records(run_dir)
    if rows and metric not in rows[0]:
        raise ValueError(f"metric {metric!r} is not in the records of {run_dir}; expected one of {sorted(rows[0])}")
    return [float(row[metric]) for row in rows]


def sweep_run_dir(out: Path, variant: str, seed: int) -> Path:
    """Where a sweep in `out` keeps the run of (variant, seed): OUT/<variant>-seed<seed>."""
    return Path(out) / f"{variant}-seed{seed}"


def run_files(run_dir: Path) -> list[Path]:
    """The files of a run in run_dir (RUN_FILES, maps/*.npz, FIGURES) that exist; other files are not a run's."""
    run_dir = Path(run_dir)
    found = [run_dir / name for name in RUN_FILES if (run_dir / name).exists()]
    found += sorted((run_dir / "maps").glob("ep*.npz"))
    return found + [p for pattern in FIGURES for p in sorted(run_dir.glob(pattern))]


def summary_kind(directory: Path) -> str | None:
    """What directory/summary.json holds: "run" (one object), "sweep" (a list of run summaries), or None (no
    such file, or not JSON)."""
    try:
        data = read_json(Path(directory) / "summary.json", "a summary")
    except (OSError, ValueError):
        return None
    return "run" if isinstance(data, dict) else "sweep" if isinstance(data, list) else None


def is_sweep_dir(directory: Path) -> bool:
    """Whether directory is a sweep's: its summary.json is a list (a run writes its config.json first: with
    one, the list is a run's damaged summary)."""
    return summary_kind(directory) == "sweep" and not (Path(directory) / "config.json").exists()


def clear_run(run_dir: Path) -> None:
    """Remove the files of a run from run_dir (`run_files`), and maps/ if that leaves it empty."""
    for path in run_files(run_dir):
        path.unlink()
    maps = Path(run_dir) / "maps"
    if maps.is_dir() and not any(maps.iterdir()):
        maps.rmdir()


def config_differences(run: Config, given: Config, ignore: tuple[str, ...] = ("K",)) -> list[str]:
    """'FIELD: X in the run, Y given' for every field (but `ignore`) in which the two Configs differ."""
    return [f"{f.name}: {getattr(run, f.name)!r} in the run, {getattr(given, f.name)!r} given"
            for f in dataclasses.fields(Config)
            if f.name not in ignore and getattr(run, f.name) != getattr(given, f.name)]


def check_resume(task: str, cfg: Config, run_dir: Path) -> int:
    """Check that `cfg` can continue the run of `task` in run_dir; return its episodes done. ValueError
    if there is no checkpoint, it is another task's, its Config differs in a field other than K, or
    cfg.K is below the episodes done (config.json's K must cover metrics.jsonl)."""
    path = Path(run_dir) / "checkpoint.npz"
    if not path.exists():
        start = ("it holds a run that did not finish its first episode (stopped, or diverged in it): pass "
                 "--overwrite instead of --resume to start it again" if run_files(run_dir)
                 else "run without --resume to start it")
        raise ValueError(f"--resume: no checkpoint in {run_dir} (expected {path}); {start}")
    saved_task, saved, done = checkpoint_header(path)
    recorded = len(read_records(run_dir))
    if recorded < done:  # a run appends an episode's record before its checkpoint
        raise ValueError(f"--resume: {run_dir}/metrics.jsonl holds {recorded} episodes, its checkpoint {done}; "
                         "expected a record of every episode the checkpoint holds")
    summary = read_summary(run_dir) or {}
    saved_task = saved_task or summary.get("task")  # older checkpoints do not hold their task
    if saved_task is not None and saved_task != task:
        raise ValueError(f"--resume: {run_dir} holds a run of {saved_task}, not {task}; resume it as a run of "
                         f"{saved_task}, or give another --out")
    differences = config_differences(saved, cfg)
    if differences:
        raise ValueError(f"--resume: the flags differ from the Config of the run in {run_dir} (only --episodes may): "
                         + "; ".join(differences))
    if cfg.K < done:
        raise ValueError(f"--resume: the run in {run_dir} has {done} episodes; expected --episodes >= {done}, "
                         f"got {cfg.K}")
    return done


def check_run_dir(task: str, cfg: Config, run_dir: Path, *, resume: bool, overwrite: bool) -> None:
    """ValueError unless a run of `task` with `cfg` may write run_dir: a resume must continue the run
    there (`check_resume`); a fresh run needs a directory without a run's files, or `overwrite`."""
    if resume and overwrite:
        raise ValueError("--resume continues the run in --out and --overwrite replaces it: give one of them")
    if is_sweep_dir(run_dir):  # --overwrite would remove the sweep's summary.json; the run would sit beside its runs
        raise ValueError(f"{run_dir} is a sweep's directory (its summary.json lists the sweep's runs); a run of the "
                         f"sweep is in {run_dir}/<variant>-seed<seed>: give that as --out, or another directory")
    maps = Path(run_dir) / "maps"
    if maps.exists() and not maps.is_dir():
        raise ValueError(f"{maps}: a file where a run keeps its maps directory; move it, or give another --out")
    if resume:
        check_resume(task, cfg, run_dir)
        return
    found = run_files(run_dir)
    if found and not overwrite:
        names = ", ".join(sorted({p.relative_to(run_dir).parts[0] for p in found}))
        resume = ("pass --resume to continue it, " if Path(run_dir) / "checkpoint.npz" in found
                  else "it has no checkpoint to resume (it finished no episode): pass ")
        raise ValueError(f"{run_dir} already holds a run ({names}); {resume}--overwrite to replace it (its files "
                         "are removed first), or give another --out")
