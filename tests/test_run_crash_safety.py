"""What a run leaves when it is killed or a write dies midway, and what a resume makes of it: the seconds of
every session, an episode's record written before its checkpoint, config.json, summary.json and checkpoint.npz
replaced whole or not at all (the checkpoint synced first), and older summaries and untrained agents read back."""

from __future__ import annotations

import dataclasses
import json
import os
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

from dove_ref import DOVE, Config
from dove_ref import checkpoint as checkpoint_module
from dove_ref import runs as runs_module
from dove_ref.checkpoint import agent_state, load_checkpoint, save_checkpoint
from dove_ref.run_files import read_summary, write_json
from dove_ref.runs import run
from tests.run_helpers import TINY, records, tiny_task, without_time


def test_a_resume_counts_the_episodes_own_seconds_when_the_summary_is_behind_the_checkpoint(tmp_path):
    """Stopped after episode 2's checkpoint but before its summary: summary.json still says 1 episode, and its
    seconds are not the run's; the episodes' own are. (The summary's 1e6 stands out from either.)"""
    task = tiny_task()
    run(task, dataclasses.replace(task.config, K=2), tmp_path, quiet=True)
    summary = json.loads((tmp_path / "summary.json").read_text())
    write_json(tmp_path / "summary.json", {**summary, "episodes": 1, "seconds": 1e6})
    again = run(task, dataclasses.replace(task.config, K=2), tmp_path, resume=True, quiet=True)
    episodes = sum(r["seconds"] for r in records(tmp_path))
    assert episodes <= again["seconds"] < episodes + 5.0


def test_every_summary_a_resumed_run_writes_counts_its_earlier_sessions(tmp_path, monkeypatch):
    """summary.json after each episode, not only at the end: a run stopped mid-session keeps the earlier seconds."""
    task = tiny_task()
    run(task, dataclasses.replace(task.config, K=1), tmp_path, quiet=True)
    summary = json.loads((tmp_path / "summary.json").read_text())
    write_json(tmp_path / "summary.json", {**summary, "seconds": 1e6})  # an earlier session's, made to stand out
    written = []

    def spy(path, data):
        if Path(path).name == "summary.json":
            written.append(data)
        write_json(path, data)

    monkeypatch.setattr(runs_module, "write_json", spy)
    run(task, dataclasses.replace(task.config, K=2), tmp_path, resume=True, quiet=True)
    assert [s["episodes"] for s in written] == [2, 2]  # after episode 2, and at the end
    assert all(1e6 <= s["seconds"] < 1e6 + 60 for s in written)


def test_an_episodes_record_is_appended_before_its_checkpoint(tmp_path, monkeypatch):
    """A run killed right after episode 2's checkpoint resumes (and equals the uninterrupted run); with the record
    appended after the checkpoint, the kill leaves a checkpoint ahead of metrics.jsonl, which a resume refuses."""
    task = tiny_task()
    run(task, dataclasses.replace(task.config, K=3), tmp_path / "straight", quiet=True)

    def save_then_die(agent, path, task=None):
        save_checkpoint(agent, path, task=task)
        if agent.episode == 2:
            raise KeyboardInterrupt

    monkeypatch.setattr(runs_module, "save_checkpoint", save_then_die)
    with pytest.raises(KeyboardInterrupt):
        run(task, dataclasses.replace(task.config, K=3), tmp_path / "killed", quiet=True)
    monkeypatch.undo()
    run(task, dataclasses.replace(task.config, K=3), tmp_path / "killed", resume=True, quiet=True)
    assert without_time(records(tmp_path / "killed")) == without_time(records(tmp_path / "straight"))


def test_a_summary_of_only_the_keys_every_version_wrote_resumes(tmp_path):
    """An older version's summary.json (no env_id, goal, first_reward_episode or stopped) still reads."""
    task = tiny_task()
    run(task, dataclasses.replace(task.config, K=1), tmp_path, quiet=True)
    summary = json.loads((tmp_path / "summary.json").read_text())
    old = {k: summary[k] for k in ("task", "variant", "seed", "episodes", "returns", "goal_steps", "seconds",
                                   "finished")}
    write_json(tmp_path / "summary.json", old)
    assert read_summary(tmp_path) == old
    assert run(task, dataclasses.replace(task.config, K=2), tmp_path, resume=True, quiet=True)["episodes"] == 2


def test_write_json_keeps_the_old_file_when_a_write_dies_midway(tmp_path, monkeypatch):
    path = tmp_path / "summary.json"
    write_json(path, {"episodes": 1})

    def dies_midway(self, text, *args, **kwargs):
        with open(self, "w") as f:
            f.write(text[: len(text) // 2])
        raise OSError("No space left on device")

    monkeypatch.setattr(Path, "write_text", dies_midway)
    with pytest.raises(OSError, match="No space left"):
        write_json(path, {"episodes": 2, "returns": [1.0, 2.0]})
    monkeypatch.undo()
    assert json.loads(path.read_text()) == {"episodes": 1}


def _agent(**overrides) -> tuple[DOVE, gym.Env]:
    env = gym.make("Pendulum-v1")
    return DOVE(env.observation_space, env.action_space, Config(**{**TINY, **overrides})), env


def test_save_checkpoint_syncs_the_new_file_before_it_replaces_the_old(tmp_path, monkeypatch):
    events = []
    fsync, replace = os.fsync, os.replace
    monkeypatch.setattr(os, "fsync", lambda fd: events.append("fsync") or fsync(fd))
    monkeypatch.setattr(os, "replace", lambda a, b: events.append(("replace", Path(a).name, Path(b).name))
                        or replace(a, b))
    save_checkpoint(_agent()[0], tmp_path / "checkpoint.npz")
    assert events == ["fsync", ("replace", "checkpoint.npz.tmp", "checkpoint.npz")]


def test_a_checkpoint_write_that_dies_midway_keeps_the_old_checkpoint(tmp_path, monkeypatch):
    agent, env = _agent()
    path = tmp_path / "checkpoint.npz"
    save_checkpoint(agent, path)

    def dies_midway(file, **arrays):
        file.write(b"PK\x03\x04 the first bytes of a zip")
        raise OSError("No space left on device")

    monkeypatch.setattr(checkpoint_module.np, "savez", dies_midway)
    with pytest.raises(OSError, match="No space left"):
        save_checkpoint(agent, path)
    monkeypatch.undo()
    restored = load_checkpoint(path, env.observation_space, env.action_space)
    assert restored.episode == 0


def test_an_untrained_agent_with_a_slow_value_copy_round_trips(tmp_path):
    """value_target_tau < 1 before the first improve: no V' yet, and none expected at episode 0."""
    agent, env = _agent(value_target_tau=0.5)
    save_checkpoint(agent, tmp_path / "checkpoint.npz")
    restored = load_checkpoint(tmp_path / "checkpoint.npz", env.observation_space, env.action_space)
    a, b = agent_state(agent), agent_state(restored)
    assert restored.value_target is None and list(a) == list(b)
    assert all(np.array_equal(a[k], b[k]) for k in a)
