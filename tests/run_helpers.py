"""Tiny runs shared by the run, sweep and example tests: the TINY sizes, a tiny task, TINY as the run scripts'
flags and the sweep's --set items, and a run's records."""

import json
from pathlib import Path

from dove_ref import Config
from dove_ref.tasks import TASKS, Task

TINY = {"B": 2, "model_steps": 3, "batch_size": 8, "model_batch_size": 32, "model_hidden": (8,),
        "policy_hidden": (8,), "value_hidden": (8,)}
"""Sizes small enough for a run of a few episodes in seconds."""


def flag_value(value: object) -> str:
    """A TINY value as the command line writes it: widths as "8,8"."""
    return ",".join(map(str, value)) if isinstance(value, tuple) else str(value)


SET = ["--set", *(f"{k}={flag_value(v)}" for k, v in TINY.items())]
"""TINY as the sweep's --set items."""


def tiny_task(name: str = "sparse_pendulum") -> Task:
    task = TASKS[name]
    return Task(task.name, task.env_id, Config(K=3, **TINY), task.env_kwargs, task.plane, task.info_keys)


def records(path: Path) -> list[dict]:
    """path/metrics.jsonl, every line a whole JSON record: stricter than `run_files.read_records`, which leaves
    out a cut-off last line, so a test reading with it would not see one."""
    return [json.loads(line) for line in (path / "metrics.jsonl").read_text().splitlines()]


def without_time(rows: list[dict]) -> list[dict]:
    return [{k: v for k, v in r.items() if k != "seconds"} for r in rows]


def tiny_flags() -> list[str]:
    """TINY as the run scripts' flags."""
    widths = [f"--{k}={flag_value(v)}" for k, v in TINY.items() if isinstance(v, tuple)]
    numbers = [f"--{k}={flag_value(v)}" for k, v in TINY.items() if not isinstance(v, tuple)]
    return [*widths, *numbers]


def tiny_argv(out: Path, episodes: int = 1) -> list[str]:
    """The run scripts' flags for a tiny run of `episodes` into `out`."""
    return ["--episodes", str(episodes), *tiny_flags(), "--out", str(out), "--quiet"]
