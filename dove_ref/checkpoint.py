"""Checkpoints: the agent's whole state as one flat `.npz`, written atomically, restored bit for bit.

A checkpoint holds everything that the rest of a run depends on: the three networks (keys as in the
oracle, `policy/W0`, `model/in_std`, ...), V's slow copy if it has one (`value_target/...`), the three
Adam states (`opt/{net}/m/{key}`, `.../v/...`, `opt/{net}/step`), memory (`memory/s`, ...), the state of
every RNG stream (`rng/{name}`, JSON), the episode counter and the Config (JSON), and the name of the
task it is a run of (`task`, written by `runs`; absent in older checkpoints). A run resumed from it
gives the same numbers, bit for bit, as the run that was not interrupted.
"""

from __future__ import annotations

import json
import os
import zipfile
from collections.abc import Callable
from pathlib import Path

import numpy as np

from dove_ref.adam import AdamState
from dove_ref.agent import DOVE
from dove_ref.config import Config
from dove_ref.memory import Memory

CHECKPOINT_VERSION = 1


def _rngs(agent: DOVE) -> dict[str, np.random.Generator]:
    members = {f"member{i}": rng for i, rng in enumerate(agent.member_rngs)}
    return {"start": agent.start_rng, "reset": agent.reset_rng, **members}


def agent_state(agent: DOVE) -> dict[str, np.ndarray]:
    """The agent's state as a flat dict of arrays (see module docstring)."""
    state: dict[str, np.ndarray] = {
        "checkpoint_version": np.array(CHECKPOINT_VERSION),
        "episode": np.array(agent.episode),
        "config": np.array(json.dumps(agent.config.to_dict())),
    }
    for net, params in agent.networks().items():
        state.update({f"{net}/{k}": v for k, v in params.items()})
    if agent.value_target is not None:  # Config.value_target_tau < 1 only, so older checkpoints still load
        state.update({f"value_target/{k}": v for k, v in agent.value_target.items()})
    for net, opt in agent.optimisers().items():
        state.update({f"opt/{net}/m/{k}": v for k, v in opt.m.items()})
        state.update({f"opt/{net}/v/{k}": v for k, v in opt.v.items()})
        state[f"opt/{net}/step"] = np.array(opt.step)
    state.update({f"memory/{k}": v for k, v in agent.memory._asdict().items()})
    state.update({f"rng/{k}": np.array(json.dumps(g.bit_generator.state)) for k, g in _rngs(agent).items()})
    return state


def _sub(state: dict[str, np.ndarray], prefix: str) -> dict[str, np.ndarray]:
    return {k[len(prefix):]: v for k, v in state.items() if k.startswith(prefix)}


def restore_agent(
    state: dict[str, np.ndarray], observation_space: object, action_space: object,
    project_states: Callable[[np.ndarray], np.ndarray] | None = None,
) -> DOVE:
    """A DOVE agent whose every array and RNG stream equals the one `agent_state` saved.

    `project_states` is not saved (a function): pass the one the agent was built with."""
    version = int(state["checkpoint_version"])
    if version != CHECKPOINT_VERSION:
        raise ValueError(f"checkpoint: expected version {CHECKPOINT_VERSION}, got {version}")
    config = Config.from_dict(json.loads(str(state["config"])))
    agent = DOVE(observation_space, action_space, config, project_states=project_states)
    agent.policy, agent.value, agent.model = (_sub(state, f"{net}/") for net in ("policy", "value", "model"))
    agent.value_target = _sub(state, "value_target/") or None
    for net in ("policy", "value", "model"):
        opt = AdamState(_sub(state, f"opt/{net}/m/"), _sub(state, f"opt/{net}/v/"), int(state[f"opt/{net}/step"]))
        setattr(agent, f"{net}_opt", opt)
    agent.memory = Memory(**_sub(state, "memory/"))
    for name, rng in _rngs(agent).items():
        rng.bit_generator.state = json.loads(str(state[f"rng/{name}"]))
    agent.episode = int(state["episode"])
    return agent


def save_checkpoint(agent: DOVE, path: str | Path, task: str | None = None) -> None:
    """Write the agent's state to `path` atomically (a crash leaves the old checkpoint intact); `task`,
    the name of the run's task, ties the checkpoint to it (see `checkpoint_header`)."""
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    extra = {} if task is None else {"task": np.array(task)}
    with open(tmp, "wb") as f:
        np.savez(f, **agent_state(agent), **extra)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def load_checkpoint(
    path: str | Path, observation_space: object, action_space: object,
    project_states: Callable[[np.ndarray], np.ndarray] | None = None,
) -> DOVE:
    """Restore an agent saved by `save_checkpoint` (see `restore_agent` for `project_states`)."""
    with np.load(path, allow_pickle=False) as data:
        return restore_agent({k: data[k] for k in data.files}, observation_space, action_space, project_states)


def checkpoint_header(path: str | Path) -> tuple[str | None, Config, int]:
    """(task name or None if not saved, Config, episodes done) of a checkpoint, without restoring the agent
    (np.load reads only the members asked for). ValueError if it cannot be read as a checkpoint."""
    try:
        with np.load(path, allow_pickle=False) as data:
            task = str(data["task"]) if "task" in data.files else None
            return task, Config.from_dict(json.loads(str(data["config"]))), int(data["episode"])
    except (OSError, EOFError, KeyError, zipfile.BadZipFile, json.JSONDecodeError) as err:
        raise ValueError(f"{path}: cannot be read as a checkpoint ({type(err).__name__}: {err}); "
                         "expected a checkpoint.npz that save_checkpoint wrote") from err
