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
from collections.abc import Callable
from pathlib import Path

import numpy as np

from dove_ref.adam import AdamState
from dove_ref.agent import DOVE
from dove_ref.config import Config
from dove_ref.memory import Memory
from dove_ref.oracle_files import load_npz

CHECKPOINT_VERSION = 1


class CheckpointError(ValueError):
    """A checkpoint file that cannot be read, or does not hold an agent for the run's spaces: the run's input is
    wrong, not the code, so a run script reports it as a usage error (runs.main)."""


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


def _with_slow_copy(state: dict[str, np.ndarray], fresh: dict[str, np.ndarray], config: Config, episode: int) -> dict:
    """`fresh` and, where the saved agent has V's slow copy, its arrays as V's (value_target/W0, ...): `improve`
    makes it for value_target_tau < 1, so every such checkpoint past episode 0 holds it, and none with tau = 1."""
    if config.value_target_tau == 1.0 or not (episode > 0 or any(k.startswith("value_target/") for k in state)):
        return fresh
    return {**fresh, **{f"value_target/{k[len('value/'):]}": v for k, v in fresh.items() if k.startswith("value/")}}


def _check_state(state: dict[str, np.ndarray], fresh: dict[str, np.ndarray]) -> None:
    """ValueError naming the first array that `state` lacks, or holds with another dtype (strings: kind), shape
    or NaN/inf, than `fresh`, the state of a new agent of the same Config and spaces (memory: any number of
    rows), and the arrays it holds that `fresh` has not (but `task`): restored, they would be loaded as parameters."""
    extra = sorted(set(state) - set(fresh) - {"task"})
    if extra:
        raise ValueError(f"checkpoint: unexpected arrays {extra}; expected only those that agent_state writes for "
                         "this Config")
    for key, want in fresh.items():
        if key not in state:
            raise ValueError(f"checkpoint: no array {key!r}; expected every array that agent_state writes")
        got = state[key]
        any_rows = key.startswith("memory/")
        shape_ok = got.shape[1:] == want.shape[1:] if any_rows else got.shape == want.shape
        dtype_ok = got.dtype.kind == want.dtype.kind and (want.dtype.kind == "U" or got.dtype == want.dtype)
        if not dtype_ok or got.ndim != want.ndim or not shape_ok:
            expected = f"(rows, {', '.join(map(str, want.shape[1:]))})" if any_rows else str(want.shape)
            raise ValueError(f"checkpoint: {key!r} is {got.dtype} {got.shape}; expected {want.dtype} {expected}")
        if got.dtype.kind == "f" and not np.isfinite(got).all():
            raise ValueError(f"checkpoint: {key!r} holds NaN or inf; expected finite numbers")
    rows = {key: state[key].shape[0] for key in fresh if key.startswith("memory/")}
    if len(set(rows.values())) > 1:
        raise ValueError(f"checkpoint: memory's arrays differ in rows ({rows}); expected one transition per row")


def _counter(state: dict[str, np.ndarray], key: str) -> int:
    """A checkpoint's count (`episode`, `checkpoint_version`), refused unless a 0-d integer >= 0."""
    if key not in state:
        raise ValueError(f"checkpoint: no array {key!r}; expected every array that agent_state writes")
    value = state[key]
    if value.shape != () or value.dtype.kind not in "iu" or value < 0:
        raise ValueError(f"checkpoint: {key!r} is {value.dtype} {value.shape} {value.tolist()!r:.60}; "
                         "expected a 0-d integer >= 0")
    return int(value)


def _restore_rng(rng: np.random.Generator, saved: np.ndarray, key: str) -> None:
    try:
        state = json.loads(str(saved))
        rng.bit_generator.state = state
    except (TypeError, ValueError, KeyError) as err:  # not JSON, not a dict, or not this bit generator's state
        raise ValueError(f"checkpoint: {key!r} is not a {type(rng.bit_generator).__name__} state "
                         f"({type(err).__name__}: {err}); expected the JSON that agent_state writes") from err


def restore_agent(
    state: dict[str, np.ndarray], observation_space: object, action_space: object,
    project_states: Callable[[np.ndarray], np.ndarray] | None = None,
) -> DOVE:
    """A DOVE agent whose every array and RNG stream equals the one `agent_state` saved.

    ValueError if `state` is not such a state for these spaces: another version, a missing or extra array, or
    one of another shape or dtype or with NaN/inf. `project_states` is not saved (a function): pass the one the
    agent was built with."""
    version = _counter(state, "checkpoint_version") if "checkpoint_version" in state else None
    if version != CHECKPOINT_VERSION:
        raise ValueError(f"checkpoint: expected version {CHECKPOINT_VERSION}, got {version}")
    config = Config.from_dict(json.loads(str(state["config"])))
    agent = DOVE(observation_space, action_space, config, project_states=project_states)
    episode = _counter(state, "episode")
    _check_state(state, _with_slow_copy(state, agent_state(agent), config, episode))
    agent.policy, agent.value, agent.model = (_sub(state, f"{net}/") for net in ("policy", "value", "model"))
    agent.value_target = _sub(state, "value_target/") or None
    for net in ("policy", "value", "model"):
        opt = AdamState(_sub(state, f"opt/{net}/m/"), _sub(state, f"opt/{net}/v/"), int(state[f"opt/{net}/step"]))
        setattr(agent, f"{net}_opt", opt)
    agent.memory = Memory(**_sub(state, "memory/"))
    for name, rng in _rngs(agent).items():
        _restore_rng(rng, state[f"rng/{name}"], f"rng/{name}")
    agent.episode = episode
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
    """Restore an agent saved by `save_checkpoint` (see `restore_agent` for `project_states`). ValueError
    naming the file (CheckpointError) if it cannot be read or does not hold an agent for these spaces."""
    state = _read(path)
    try:
        return restore_agent(state, observation_space, action_space, project_states)
    except ValueError as err:
        raise CheckpointError(f"{path}: {err}") from err


def _read(path: str | Path) -> dict[str, np.ndarray]:
    try:
        return load_npz(path)  # every member, so that a corrupt one is found here, not in the middle of a run
    except (OSError, ValueError) as err:
        detail = str(err).removeprefix(f"{path}: ")  # load_npz's messages name the file too
        raise CheckpointError(f"{path}: cannot be read as a checkpoint ({detail}); "
                              "expected a checkpoint.npz that save_checkpoint wrote") from err


def checkpoint_header(path: str | Path) -> tuple[str | None, Config, int]:
    """(task name or None if not saved, Config, episodes done) of a checkpoint, without restoring the agent.
    CheckpointError if any of its arrays cannot be read, or it holds no Config or episode counter."""
    state = _read(path)
    try:
        task = str(state["task"]) if "task" in state else None
        return task, Config.from_dict(json.loads(str(state["config"]))), _counter(state, "episode")
    except (KeyError, ValueError) as err:  # no such member; not JSON, or not a Config
        raise CheckpointError(f"{path}: cannot be read as a checkpoint ({type(err).__name__}: {err}); "
                              "expected a checkpoint.npz that save_checkpoint wrote") from err
