"""Checkpoints: every RNG stream restored, a checkpoint that cannot be read or restored named, the Config kept in
strict JSON, and the checks a mutation test of the run plumbing found untested."""

import dataclasses
import json
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

from dove_ref import DOVE, Config
from dove_ref.checkpoint import CHECKPOINT_VERSION, agent_state, load_checkpoint, restore_agent, save_checkpoint
from dove_ref.oracle_files import load_npz, save_npz
from dove_ref.run_files import read_config, read_records
from dove_ref.runs import main, run
from dove_ref.sweep import plan, sweep
from tests.run_helpers import TINY, records, tiny_argv, tiny_task


def rng_states(agent) -> dict[str, dict]:
    """The state of every np.random.Generator among the agent's attributes (lists of them included)."""
    states = {}
    for name, value in vars(agent).items():
        for i, rng in enumerate(value if isinstance(value, list) else [value]):
            if isinstance(rng, np.random.Generator):
                states[f"{name}[{i}]"] = rng.bit_generator.state
    return states


def test_a_checkpoint_restores_every_rng_stream_the_agent_holds(tmp_path):
    """Every Generator of the agent comes back in the state it had, checkpointed or not: a stream left out
    would not show in a resumed run on this env, whose start ignores the reset seed."""
    task = tiny_task()
    env = task.make_env()
    agent = DOVE(env.observation_space, env.action_space, task.config)
    agent.train(env, episodes=1)
    save_checkpoint(agent, tmp_path / "checkpoint.npz", task=task.name)
    restored = load_checkpoint(tmp_path / "checkpoint.npz", env.observation_space, env.action_space)
    assert rng_states(restored) == rng_states(agent)
    assert rng_states(restored) != rng_states(DOVE(env.observation_space, env.action_space, task.config))


def test_a_checkpoint_that_cannot_be_read_is_an_error_naming_it(tmp_path, capsys):
    task = tiny_task()
    main(task, tiny_argv(tmp_path))
    path = tmp_path / "checkpoint.npz"
    whole = path.read_bytes()
    for broken in (b"", whole[: len(whole) // 2]):  # empty; cut off while copied
        path.write_bytes(broken)
        with pytest.raises(SystemExit) as exit_info:
            main(task, [*tiny_argv(tmp_path), "--resume"])
        assert exit_info.value.code == 2
        assert f"{path}: cannot be read as a checkpoint" in capsys.readouterr().err


def test_a_checkpoint_with_a_corrupt_array_is_an_error_before_the_run(tmp_path, capsys):
    """The Config and episode counter read, but a later member does not: found before training, not in it."""
    import zipfile

    task = tiny_task()
    main(task, tiny_argv(tmp_path))
    path = tmp_path / "checkpoint.npz"
    with zipfile.ZipFile(path) as old:
        members = {info.filename: old.read(info) for info in old.infolist()}
    members["memory/s.npy"] = b"\x93NUMPY junk"
    with zipfile.ZipFile(path, "w") as new:
        for name, data in members.items():
            new.writestr(name, data)
    with pytest.raises(SystemExit) as exit_info:
        main(task, [*tiny_argv(tmp_path), "--resume"])
    assert exit_info.value.code == 2
    assert f"{path}: cannot be read as a checkpoint" in capsys.readouterr().err
    assert len(records(tmp_path)) == 1  # the run did not start


def test_a_checkpoint_the_agent_cannot_restore_is_a_usage_error_before_the_run(tmp_path, capsys):
    """Arrays that read but are not the agent's (missing, NaN, extra): a usage error naming the array, as the
    README says, and the run does not start; it was a traceback from restore_agent."""
    task = tiny_task()
    main(task, tiny_argv(tmp_path))
    path = tmp_path / "checkpoint.npz"
    state = load_npz(path)
    w0 = state["policy/W0"]
    for state_now, message in (
            ({k: v for k, v in state.items() if k != "policy/W0"}, "no array 'policy/W0'"),
            ({**state, "policy/W0": np.full_like(w0, np.nan)}, "'policy/W0' holds NaN or inf"),
            ({**state, "policy/W9": w0}, "unexpected arrays ['policy/W9']"),
            # these four were TypeErrors (int() of a (2,) array, a bit generator state that is not a dict), and
            # a negative episode counter was taken
            ({**state, "episode": np.array([1, 1])}, "'episode' is int64 (2,) [1, 1]; expected a 0-d integer >= 0"),
            ({**state, "episode": np.array(-1)}, "'episode' is int64 () -1; expected a 0-d integer >= 0"),
            ({**state, "checkpoint_version": np.array([1, 1])}, "'checkpoint_version' is int64 (2,) [1, 1]"),
            ({**state, "rng/start": np.array("[1, 2]")}, "'rng/start' is not a PCG64 state (TypeError")):
        save_npz(path, state_now)
        with pytest.raises(SystemExit) as exit_info:
            main(task, [*tiny_argv(tmp_path, episodes=2), "--resume"])
        assert exit_info.value.code == 2
        err = capsys.readouterr().err
        assert f"error: {path}: " in err and f"checkpoint: {message}" in err and "Traceback" not in err, err
        assert len(records(tmp_path)) == 1  # the run did not start


def test_load_checkpoint_names_an_array_it_cannot_restore(tmp_path):
    task = tiny_task()
    run(task, dataclasses.replace(task.config, K=1), tmp_path, quiet=True)
    with np.load(tmp_path / "checkpoint.npz") as data:
        state = {k: data[k] for k in data.files}
    env = task.make_env()
    w0 = state["policy/W0"]
    for change, message in (
            ({"policy/W0": w0[:-1]}, f"'policy/W0' is float64 {w0[:-1].shape}; expected float64 {w0.shape}"),
            ({"policy/W0": np.full_like(w0, np.nan)}, "'policy/W0' holds NaN or inf; expected finite numbers"),
            ({"memory/r": state["memory/r"][:-1]}, "memory's arrays differ in rows"),
            ({"memory/s": state["memory/s"][:, :1]}, "'memory/s' is float64 (200, 1); expected float64 (rows, 3)"),
            ({"opt/value/step": np.array(1.5)}, "'opt/value/step' is float64 (); expected int64 ()"),
            ({"opt/value/step": np.array(1, np.int32)}, "'opt/value/step' is int32 (); expected int64 ()"),
            ({"policy/W0": w0.astype(np.float32)}, f"'policy/W0' is float32 {w0.shape}; expected float64 {w0.shape}"),
            ({"policy/W9": w0}, r"unexpected arrays ['policy/W9']; expected only those that agent_state writes")):
        bad = tmp_path / "bad.npz"
        np.savez(bad, **{**state, **change})
        with pytest.raises(ValueError, match="checkpoint: ") as err:
            load_checkpoint(bad, env.observation_space, env.action_space)
        assert f"{bad}: checkpoint: {message}" in str(err.value)
    np.savez(bad, **{k: v for k, v in state.items() if k != "opt/model/v/W1"})
    with pytest.raises(ValueError, match=r"no array 'opt/model/v/W1'; expected every array that agent_state writes"):
        load_checkpoint(bad, env.observation_space, env.action_space)


def test_v_slow_copy_is_checked_as_v_and_refused_where_the_config_has_none(tmp_path):
    """value_target_tau < 1: a checkpoint past episode 0 holds V' (value_target/...), whole and finite; a
    checkpoint without it once loaded as V' = None, and the resumed run's targets used V."""
    task = tiny_task()
    slow = tmp_path / "slow"
    run(task, dataclasses.replace(task.config, K=1, value_target_tau=0.5), slow, quiet=True)
    state = load_npz(slow / "checkpoint.npz")
    env = task.make_env()
    restored = load_checkpoint(slow / "checkpoint.npz", env.observation_space, env.action_space)
    for k, v in restored.value_target.items():
        np.testing.assert_array_equal(v, state[f"value_target/{k}"])
    w0 = state["value_target/W0"]
    for change, message in (
            ({k: v for k, v in state.items() if not k.startswith("value_target/")}, "no array 'value_target/W0'"),
            ({k: v for k, v in state.items() if k != "value_target/b1"}, "no array 'value_target/b1'"),
            ({**state, "value_target/W0": np.full_like(w0, np.nan)}, "'value_target/W0' holds NaN or inf")):
        save_npz(tmp_path / "bad.npz", change)
        with pytest.raises(ValueError, match=rf"checkpoint: {message}"):
            load_checkpoint(tmp_path / "bad.npz", env.observation_space, env.action_space)
    run(task, dataclasses.replace(task.config, K=1), tmp_path / "plain", quiet=True)  # value_target_tau = 1
    plain = load_npz(tmp_path / "plain" / "checkpoint.npz")
    save_npz(tmp_path / "bad.npz", {**plain, "value_target/W0": plain["value/W0"]})
    with pytest.raises(ValueError, match=r"unexpected arrays \['value_target/W0'\]"):
        load_checkpoint(tmp_path / "bad.npz", env.observation_space, env.action_space)


def test_config_json_is_strict_json_and_older_files_with_infinity_still_read(tmp_path):
    task = tiny_task()
    run(task, dataclasses.replace(task.config, K=1), tmp_path, quiet=True)
    text = (tmp_path / "config.json").read_text()

    def refuse(name: str) -> None:
        raise AssertionError(f"config.json holds {name}, which strict JSON has not")

    assert json.loads(text, parse_constant=refuse)["perturb_cap"] == "inf"
    assert read_config(tmp_path).perturb_cap == float("inf")
    (tmp_path / "config.json").write_text(text.replace('"inf"', "Infinity"))  # as older runs wrote it
    assert read_config(tmp_path) == dataclasses.replace(task.config, K=1)
    # the checkpoint holds the Config in the same strict JSON, and reads its older bare Infinity too
    with np.load(tmp_path / "checkpoint.npz") as data:
        state = {k: data[k] for k in data.files}
    assert json.loads(str(state["config"]), parse_constant=refuse)["perturb_cap"] == "inf"
    state["config"] = np.array(str(state["config"]).replace('"inf"', "Infinity"))
    np.savez(tmp_path / "old.npz", **state)
    env = task.make_env()
    old = load_checkpoint(tmp_path / "old.npz", env.observation_space, env.action_space)
    assert old.config == dataclasses.replace(task.config, K=1)


# --- checks that a mutation test of the run plumbing found untested ---------------------------------------------
def _drop_the_task_from_the_checkpoint(run_dir: Path) -> None:
    """As a checkpoint written before checkpoints held their task: only summary.json names it."""
    arrays = load_npz(run_dir / "checkpoint.npz")
    del arrays["task"]
    save_npz(run_dir / "checkpoint.npz", arrays)


def test_a_resume_of_an_older_checkpoint_reads_its_task_from_the_summary(tmp_path, capsys):
    task = tiny_task()
    run(task, dataclasses.replace(task.config, K=1), tmp_path, quiet=True)
    _drop_the_task_from_the_checkpoint(tmp_path)
    other = dataclasses.replace(task, name="sparse_pendulum_renamed")
    with pytest.raises(SystemExit) as stop:
        main(other, [*tiny_argv(tmp_path, episodes=2), "--resume"])
    assert stop.value.code == 2
    assert "holds a run of sparse_pendulum, not sparse_pendulum_renamed" in capsys.readouterr().err


def test_a_sweep_plan_reads_an_older_checkpoints_task_from_the_summary(tmp_path):
    sweep("sparse_pendulum", ["dve"], [0], tmp_path, overrides={"K": 1, **TINY}, workers=1)
    _drop_the_task_from_the_checkpoint(tmp_path / "dve-seed0")
    saved = dataclasses.asdict(read_config(tmp_path / "dve-seed0"))
    same = {k: v for k, v in saved.items() if k != "seed"}  # the run's Config for the car: only the task differs
    assert plan("sparse_pendulum", ["dve"], [0], tmp_path, same)[0][3] == "skip"
    with pytest.raises(ValueError, match=r"dve-seed0: a run of sparse_pendulum, not sparse_mountain_car\. Give"):
        plan("sparse_mountain_car", ["dve"], [0], tmp_path, same)


@pytest.mark.parametrize("version", [CHECKPOINT_VERSION - 1, CHECKPOINT_VERSION + 1])
def test_a_checkpoint_of_another_version_is_refused(version):
    env = gym.make("Pendulum-v1")
    state = agent_state(DOVE(env.observation_space, env.action_space, Config(**TINY)))
    state["checkpoint_version"] = np.array(version)
    with pytest.raises(ValueError, match=f"checkpoint: expected version {CHECKPOINT_VERSION}, got {version}"):
        restore_agent(state, env.observation_space, env.action_space)


def test_resume_and_overwrite_together_is_a_usage_error(tmp_path, capsys):
    with pytest.raises(SystemExit) as stop:
        main(tiny_task(), [*tiny_argv(tmp_path), "--resume", "--overwrite"])
    assert stop.value.code == 2
    message = "--resume continues the run in --out and --overwrite replaces it: give one of them"
    assert message in capsys.readouterr().err


def test_a_metrics_line_without_an_episode_is_no_record(tmp_path):
    (tmp_path / "metrics.jsonl").write_text('{"episode": 1}\n{"return": 3}\n')
    with pytest.raises(ValueError, match="line 2: expected an episode's record, an object with an 'episode'"):
        read_records(tmp_path)
