"""Resume: a resumed run equals the uninterrupted one bit for bit, and what a resume refuses (other flags, another
task, no checkpoint, damaged run files) or runs again (an episode whose line was not checkpointed)."""

import dataclasses
import json
import re

import numpy as np
import pytest

from dove_ref.checkpoint import agent_state, load_checkpoint
from dove_ref.run_files import read_config, read_records
from dove_ref.runs import main, run
from tests.run_helpers import records, tiny_argv, tiny_task, without_time


def test_a_resumed_run_equals_the_uninterrupted_run_bit_for_bit(tmp_path):
    task = tiny_task()
    run(task, task.config, tmp_path / "straight", quiet=True)
    run(task, dataclasses.replace(task.config, K=1), tmp_path / "stopped", quiet=True)
    untrained = (tmp_path / "stopped" / "maps" / "ep000.npz").read_bytes()
    run(task, task.config, tmp_path / "stopped", resume=True, quiet=True)
    assert without_time(records(tmp_path / "straight")) == without_time(records(tmp_path / "stopped"))
    # the map before any training is not redrawn from the resumed agent
    assert (tmp_path / "stopped" / "maps" / "ep000.npz").read_bytes() == untrained
    assert (tmp_path / "straight" / "maps" / "ep000.npz").read_bytes() == untrained
    env = task.make_env()
    a = load_checkpoint(tmp_path / "straight" / "checkpoint.npz", env.observation_space, env.action_space)
    b = load_checkpoint(tmp_path / "stopped" / "checkpoint.npz", env.observation_space, env.action_space)
    # every array: networks, Adam states, memory, the RNG streams (the reset seeds' among them, which this
    # env's fixed start ignores) and the episode counter
    a_state, b_state = agent_state(a), agent_state(b)
    assert list(a_state) == list(b_state)
    assert [k for k in a_state if not np.array_equal(a_state[k], b_state[k])] == []
    assert a.episode == b.episode == 3


def test_resume_refuses_different_flags_naming_each_with_both_values(tmp_path):
    task = tiny_task()
    run(task, dataclasses.replace(task.config, K=1), tmp_path, quiet=True)
    other = dataclasses.replace(task.config, beta=1.0, B=3)
    with pytest.raises(ValueError, match="--resume") as err:
        run(task, other, tmp_path, resume=True, quiet=True)
    assert "B: 2 in the run, 3 given; beta: 2.0 in the run, 1.0 given" in str(err.value)
    with pytest.raises(ValueError, match=r"--resume: .*: seed: 0 in the run, 7 given$"):
        run(task, dataclasses.replace(task.config, seed=7), tmp_path, resume=True, quiet=True)


def test_resume_without_a_checkpoint_is_an_error_naming_the_directory(tmp_path, capsys):
    with pytest.raises(SystemExit):
        main(tiny_task(), [*tiny_argv(tmp_path / "typo"), "--resume"])
    assert f"--resume: no checkpoint in {tmp_path / 'typo'}" in capsys.readouterr().err
    assert not (tmp_path / "typo").exists()


@pytest.mark.parametrize(("damage", "message"), [
    (lambda d: (d / "metrics.jsonl").write_text('{"episode": 1}\n{"episode": 2, "ret\n'),
     r"metrics.jsonl, line 2: expected one JSON record per line"),
    (lambda d: (d / "metrics.jsonl").write_text('{"episode": 1}\n5\n'),
     r"metrics.jsonl, line 2: expected an episode's record, an object with an 'episode', got '5'"),
    (lambda d: (d / "metrics.jsonl").write_text((d / "metrics.jsonl").read_text().split("\n", 1)[0] + "\n"),
     r"metrics.jsonl holds 1 episodes, its checkpoint 2; expected a record of every episode"),
    (lambda d: (d / "summary.json").write_text("{"), r"summary.json: expected a run's summary in JSON"),
    (lambda d: (d / "summary.json").write_text("[1]"), r"summary.json: expected a run's summary, .*; got list"),
    (lambda d: (d / "summary.json").write_text('{"x": 1}'), r"summary.json: expected .*; it lacks task, variant"),
])
def test_a_resume_from_damaged_run_files_is_a_usage_error_naming_the_file(tmp_path, capsys, damage, message):
    """Each was a traceback, or (a metrics.jsonl shorter than the checkpoint) a summary that never finished."""
    task = tiny_task()
    run(task, dataclasses.replace(task.config, K=2), tmp_path, quiet=True)
    damage(tmp_path)
    with pytest.raises(SystemExit) as stop:
        main(task, [*tiny_argv(tmp_path, episodes=3), "--resume"])
    assert stop.value.code == 2 and re.search(message, capsys.readouterr().err)


def test_a_run_that_diverged_in_its_first_episode_points_to_overwrite(tmp_path, capsys):
    """It has files but no checkpoint: neither --resume nor a fresh start may send the user to the other."""
    task = tiny_task()
    with pytest.raises(SystemExit) as stop:
        main(task, [*tiny_argv(tmp_path), "--divergence_factor", "1e-12"])
    assert stop.value.code != 0 and not (tmp_path / "checkpoint.npz").exists()
    capsys.readouterr()
    for flags, message in ((["--resume"], "it holds a run that did not finish its first episode (stopped, or "
                                          "diverged in it): pass --overwrite instead of --resume to start it again"),
                           ([], "it has no checkpoint to resume (it finished no episode): pass --overwrite to "
                                "replace it")):
        with pytest.raises(SystemExit) as exit_info:
            main(task, [*tiny_argv(tmp_path), "--divergence_factor", "1e-12", *flags])
        assert exit_info.value.code == 2
        assert message in capsys.readouterr().err
    main(task, [*tiny_argv(tmp_path), "--overwrite"])
    assert len(records(tmp_path)) == 1


def test_resume_leaves_out_a_metrics_line_cut_off_and_names_a_bad_one(tmp_path, capsys):
    """A run stopped while appending an episode's line has not checkpointed that episode: resuming runs it
    again, and the file then holds each episode once."""
    task = tiny_task()
    main(task, tiny_argv(tmp_path))
    metrics = tmp_path / "metrics.jsonl"
    whole = metrics.read_text()
    metrics.write_text(whole + '{"episode": 2, "retu')
    assert read_records(tmp_path) == [json.loads(whole)]
    main(task, [*tiny_argv(tmp_path, episodes=2), "--resume"])
    assert [r["episode"] for r in records(tmp_path)] == [1, 2]
    metrics.write_text("not json\n" + metrics.read_text())
    with pytest.raises(ValueError, match=r"metrics.jsonl, line 1: expected one JSON record per line"):
        read_records(tmp_path)


def test_resume_runs_again_an_episode_whose_line_was_written_but_not_checkpointed(tmp_path):
    """A run stopped between appending an episode's line and writing its checkpoint: the resumed run drops
    that line, runs the episode again and equals the uninterrupted run."""
    task = tiny_task()
    run(task, dataclasses.replace(task.config, K=2), tmp_path / "straight", quiet=True)
    run(task, dataclasses.replace(task.config, K=1), tmp_path / "stopped", quiet=True)
    straight_lines = (tmp_path / "straight" / "metrics.jsonl").read_text().splitlines(keepends=True)
    with (tmp_path / "stopped" / "metrics.jsonl").open("a") as f:
        f.write(straight_lines[1])  # episode 2's whole line; the checkpoint still holds episode 1
    run(task, dataclasses.replace(task.config, K=2), tmp_path / "stopped", resume=True, quiet=True)
    assert [r["episode"] for r in records(tmp_path / "stopped")] == [1, 2]
    assert without_time(records(tmp_path / "stopped")) == without_time(records(tmp_path / "straight"))


def test_resume_refuses_the_run_of_another_task(tmp_path):
    car, pendulum = tiny_task("sparse_mountain_car"), tiny_task()
    assert car.config == pendulum.config  # only the task tells them apart
    run(car, dataclasses.replace(car.config, K=1), tmp_path, quiet=True)
    with pytest.raises(ValueError, match="holds a run of sparse_mountain_car, not sparse_pendulum"):
        run(pendulum, pendulum.config, tmp_path, resume=True, quiet=True)


def test_resume_keeps_the_seconds_of_earlier_sessions_and_never_shrinks_k(tmp_path):
    task = tiny_task()
    first = run(task, dataclasses.replace(task.config, K=2), tmp_path, quiet=True)
    again = run(task, dataclasses.replace(task.config, K=2), tmp_path, resume=True, quiet=True)
    # the earlier session's seconds include its maps and checkpoints, not only its episodes
    assert first["seconds"] <= again["seconds"] < first["seconds"] + 1.0
    assert again["seconds"] > sum(r["seconds"] for r in records(tmp_path))
    with pytest.raises(ValueError, match="has 2 episodes; expected --episodes >= 2, got 1"):
        run(task, dataclasses.replace(task.config, K=1), tmp_path, resume=True, quiet=True)
    assert read_config(tmp_path).K == 2 == len(records(tmp_path))
