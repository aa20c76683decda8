"""Run directories, resume and the run scripts' command line: what a researcher relies on when a run is
stopped and started (the sweep's are in test_sweep.py)."""

import dataclasses
import json
import platform
import re
import signal
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

from dove_ref import DOVE, Config
from dove_ref.checkpoint import CHECKPOINT_VERSION, agent_state, load_checkpoint, restore_agent, save_checkpoint
from dove_ref.oracle_files import load_npz, save_npz
from dove_ref.plots import table, variant_table
from dove_ref.run_files import read_config, read_records
from dove_ref.runs import VARIANTS, default_run_dir, keep_freed_memory, main, outcome, run, variant_config
from dove_ref.sweep import main as sweep_main
from dove_ref.sweep import plan, sweep
from dove_ref.tasks import TASKS, Task, get_task

ROOT = Path(__file__).resolve().parents[1]
TINY = {"B": 2, "model_steps": 3, "batch_size": 8, "model_batch_size": 32, "model_hidden": (8,),
        "policy_hidden": (8,), "value_hidden": (8,)}


def tiny_task(name: str = "sparse_pendulum") -> Task:
    task = TASKS[name]
    return Task(task.name, task.env_id, Config(K=3, **TINY), task.env_kwargs, task.plane, task.info_keys)


def records(path: Path) -> list[dict]:
    return [json.loads(line) for line in (path / "metrics.jsonl").read_text().splitlines()]


def without_time(rows: list[dict]) -> list[dict]:
    return [{k: v for k, v in r.items() if k != "seconds"} for r in rows]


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


def test_resume_refuses_different_flags_naming_each_with_both_values(tmp_path):
    task = tiny_task()
    run(task, dataclasses.replace(task.config, K=1), tmp_path, quiet=True)
    other = dataclasses.replace(task.config, beta=1.0, B=3)
    with pytest.raises(ValueError, match="--resume") as err:
        run(task, other, tmp_path, resume=True, quiet=True)
    assert "B: 2 in the run, 3 given; beta: 2.0 in the run, 1.0 given" in str(err.value)
    with pytest.raises(ValueError, match=r"--resume: .*: seed: 0 in the run, 7 given$"):
        run(task, dataclasses.replace(task.config, seed=7), tmp_path, resume=True, quiet=True)


def test_run_directory_holds_the_documented_files(tmp_path):
    task = tiny_task()
    summary = run(task, task.config, tmp_path, quiet=True)
    assert read_config(tmp_path) == task.config
    rows = records(tmp_path)
    assert [r["episode"] for r in rows] == [1, 2, 3]
    for key in ("return", "goal_steps", "seconds", "model_loss", "value_loss", "J", "sigma", "explained_variance",
                "s0_at_bounds", "value_loop_gain"):
        assert all(np.isfinite(r[key]) for r in rows), key
    saved = json.loads((tmp_path / "summary.json").read_text())
    assert saved == summary and saved["returns"] == [r["return"] for r in rows]
    assert saved["first_reward_episode"] is None and saved["finished"]
    assert sorted(p.name for p in (tmp_path / "maps").iterdir()) == [f"ep00{i}.npz" for i in range(4)]


def test_the_example_script_runs_and_prints_one_line_per_episode(tmp_path):
    flags = ["--episodes", "2", "--B", "2", "--model_steps", "3", "--model_hidden", "8", "--policy_hidden", "8",
             "--value_hidden", "8", "--batch_size", "8", "--out", str(tmp_path)]
    out = subprocess.run([sys.executable, str(ROOT / "examples" / "sparse_pendulum.py"), *flags],
                         capture_output=True, text=True, check=True, cwd=tmp_path).stdout
    lines = [line for line in out.splitlines() if line.startswith("episode=")]
    assert [line.split()[0] for line in lines] == ["episode=1", "episode=2"]
    assert "goal_steps=" in lines[0] and "seconds=" in lines[0]
    assert json.loads((tmp_path / "summary.json").read_text())["episodes"] == 2


def test_the_mujoco_example_runs_reacher_v5(tmp_path):
    """Through the `mujoco` extra; also guards against a script that shadows the mujoco package (a file
    examples/mujoco.py did: the script's directory comes first on sys.path)."""
    pytest.importorskip("mujoco", reason="mujoco is not installed (pip install -e '.[mujoco]')")
    flags = ["reacher_mujoco", "--episodes", "1", "--B", "2", "--model_steps", "3", "--model_hidden", "8",
             "--policy_hidden", "8", "--value_hidden", "8", "--batch_size", "8", "--out", str(tmp_path)]
    subprocess.run([sys.executable, str(ROOT / "examples" / "mujoco_tasks.py"), *flags],
                   capture_output=True, text=True, check=True, cwd=tmp_path)
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["episodes"] == 1 and summary["env_id"] == "Reacher-v5"


def test_mujoco_hopper_runs_every_step_of_its_episodes():
    # Hopper-v5 ends an episode on the first fall by default; DOVE's rollouts do not model termination, so the
    # task turns it off and a still hopper's episode lasts its 1000 steps.
    pytest.importorskip("mujoco", reason="mujoco is not installed (pip install -e '.[mujoco]')")
    env = TASKS["hopper_mujoco"].make_env()
    env.reset(seed=0)
    steps = 0
    while True:
        _, _, terminated, truncated, _ = env.step(np.zeros(3, dtype=np.float32))
        steps += 1
        if terminated or truncated:
            break
    assert steps == 1000 and truncated and not terminated


def test_the_mujoco_example_prints_its_usage_without_mujoco():
    script = str(ROOT / "examples" / "mujoco_tasks.py")
    helped = subprocess.run([sys.executable, script, "--help"], capture_output=True, text=True)
    assert helped.returncode == 0 and "reacher_mujoco" in helped.stdout and "TASK --help" in helped.stdout
    wrong = subprocess.run([sys.executable, script, "pendulum"], capture_output=True, text=True)
    assert wrong.returncode == 2 and wrong.stderr.startswith("usage: python examples/mujoco_tasks.py")
    assert "mujoco_tasks.py: error: unknown task 'pendulum'; expected one of reacher_mujoco, " in wrong.stderr


def test_random_baseline_prints_a_line_per_seed():
    out = subprocess.run([sys.executable, str(ROOT / "examples" / "random_baseline.py"), "sparse_pendulum",
                          "--episodes", "2", "--seeds", "0", "1"], capture_output=True, text=True, check=True).stdout
    lines = out.splitlines()
    assert len(lines) == 2 and all("policy=random" in line and "mean_return=" in line for line in lines)


def test_still_baseline_takes_the_action_box_centre(capsys):
    """--policy still: zero torque leaves the pendulum hanging at rest, so every return is exactly 0 (with the
    Box's low or high end instead it would swing and pay the control cost)."""
    from tests.builders import load_example

    baseline = load_example("random_baseline")
    baseline.main(["sparse_pendulum", "--episodes", "2", "--seeds", "0", "3", "--policy", "still"])
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == 2 and all("policy=still" in line and "mean_return=0.000 " in line for line in lines)
    assert baseline.baseline_returns("sparse_pendulum", 2, 0, "still") == [0.0, 0.0]
    with pytest.raises(ValueError, match="policy: expected one of"):
        baseline.baseline_returns("sparse_pendulum", 1, 0, "zero")


def test_hold_baseline_keeps_the_hopper_up_where_still_falls(capsys):
    """--policy hold: the joint PD torques keep the pymunk hopper healthy at every one of 1000 steps, in three
    resets; zero torque falls within them. So the hopper can stand, and a standing hopper's return is ~1000."""
    from tests.builders import load_example

    baseline = load_example("random_baseline")
    env = TASKS["hopper"].make_env()
    for policy in ("hold", "still"):
        for seed in (0, 1, 2):
            obs, _ = env.reset(seed=seed)
            healthy = []
            for _ in range(1000):
                action = baseline.hold_pose(obs) if policy == "hold" else np.zeros(3)
                obs, _, _, _, info = env.step(action.astype(np.float32))
                healthy.append(info["healthy"])
            assert all(healthy) if policy == "hold" else not healthy[-1]
    assert baseline.baseline_returns("hopper", 1, 0, "hold")[0] > 990.0  # 1 a healthy step, no forward motion
    with pytest.raises(ValueError, match="policy hold: expected one of the hopper tasks"):
        baseline.baseline_returns("sparse_pendulum", 1, 0, "hold")
    with pytest.raises(SystemExit):
        baseline.main(["sparse_mountain_car", "--policy", "hold"])
    assert "policy hold: expected one of the hopper tasks" in capsys.readouterr().err


def test_keep_freed_memory_takes_effect_under_glibc():
    """The examples' mallopt call (runs.keep_freed_memory) works where glibc is the C library."""
    assert keep_freed_memory() is (platform.libc_ver()[0] == "glibc")


def test_a_boolean_config_flag_reads_true_and_false_and_rejects_anything_else(capsys):
    from dove_ref.runs import build_parser, config_from_args

    parser = build_parser(TASKS["sparse_mountain_car"])
    for text, value in (("true", True), ("False", False), ("TRUE", True)):
        args = parser.parse_args(["--clip_rollout_states", text])
        assert config_from_args(TASKS["sparse_mountain_car"], args).clip_rollout_states is value
    with pytest.raises(SystemExit):
        parser.parse_args(["--clip_rollout_states", "yes"])
    assert "expected true or false, got 'yes'" in capsys.readouterr().err


@pytest.mark.parametrize("name", sorted(TASKS))
def test_every_run_script_prints_its_help_with_every_config_field(name, capsys):
    """--help formats each Config field's docstring (a '%' in one once broke argparse's formatting)."""
    from dove_ref.runs import build_parser

    with pytest.raises(SystemExit) as exit_info:
        build_parser(TASKS[name]).parse_args(["--help"])
    out = capsys.readouterr().out
    assert exit_info.value.code == 0
    assert "--perturb_cap" in out and "90% of the initial conditions" in " ".join(out.split())


def test_a_diverging_run_stops_with_its_message_and_a_sweep_goes_on(tmp_path):
    """Config.divergence_factor tiny: the first policy step's J is past the bound. The run directory
    keeps a summary that says why (finished: run again, it would diverge again); the example's command
    line exits with the message; a sweep records the stop and tabulates the run."""
    task = tiny_task()
    summary = run(task, dataclasses.replace(task.config, divergence_factor=1e-12), tmp_path / "run", quiet=True)
    assert summary["episodes"] == 0 and summary["finished"]
    assert summary["stopped"].startswith("policy objective J (eq. 6) = ")
    assert json.loads((tmp_path / "run" / "summary.json").read_text()) == summary
    with pytest.raises(SystemExit, match=r"^# stopped: policy objective J \(eq. 6\)"):
        main(task, ["--divergence_factor", "1e-12", "--out", str(tmp_path / "cli"), "--quiet"])
    summaries = sweep("sparse_pendulum", ["dve"], [0], tmp_path / "sweep", workers=1,
                      overrides={"K": 2, **TINY, "divergence_factor": 1e-12})
    assert summaries[0]["finished"] and summaries[0]["stopped"].startswith("policy objective J (eq. 6) = ")
    assert "| dve | 0 | - | (stopped: diverged) | - |" in table(tmp_path / "sweep", summaries, "return")
    assert variant_table(tmp_path / "sweep", summaries, "return").endswith("| dve | 1 | - | - | - |")


def test_an_env_that_fails_mid_run_stops_the_run_script_and_the_sweep_with_its_message(tmp_path, capsys):
    # they ended in a traceback (the sweep's in three chained ones) that a user had to read for the message
    from tests.bad_env import ENV_ID

    task = dataclasses.replace(get_task(ENV_ID), config=Config(K=3, **TINY))
    with pytest.raises(SystemExit) as stopped:
        main(task, ["--out", str(tmp_path / "run"), "--quiet"])
    lines = str(stopped.value.code).splitlines()
    assert lines[0] == "# failed: episode 2, step 1: env.step: reward: expected finite values, found 1 NaN/inf " \
        "(first at index (): nan)"
    assert lines[1] == "# stopped: once the env is mended, the same command with --resume runs the failed episode " \
        "again (--overwrite if the first)"
    assert [r["episode"] for r in records(tmp_path / "run")] == [1]
    with pytest.raises(SystemExit) as failed:
        sweep_main([ENV_ID, "--variants", "dve", "--seeds", "0", "--episodes", "2", "--workers", "1",
                    "--out", str(tmp_path / "sweep"), "--set",
                    *(f"{k}={','.join(map(str, v)) if isinstance(v, tuple) else v}" for k, v in TINY.items())])
    assert str(failed.value.code).startswith(f"# failed: dve seed 0 ({tmp_path / 'sweep' / 'dve-seed0'}): "
                                             "episode 2, step 1: env.step: reward: expected finite values")


def test_elementwise_threads_give_the_same_run_bit_for_bit(tmp_path, capsys):
    """--elementwise-threads shares the blocks of mlp's elementwise work (dove_ref.blocks): here the
    model's hidden layer (M, 64, 256) is several blocks, so the threads take part."""
    from dove_ref import blocks
    from tests.builders import elementwise_threads

    task = tiny_task()
    argv = ["--episodes", "2", "--model_hidden", "256", "--batch_size", "64", "--quiet"]
    with elementwise_threads(1):  # main sets the count for the process; this puts it back
        for n in (1, 2):
            main(task, [*argv, "--elementwise-threads", str(n), "--out", str(tmp_path / f"threads{n}")])
            assert blocks.threads() == n
        with pytest.raises(SystemExit):
            main(task, [*argv, "--elementwise-threads", "0"])
        assert "expected an integer >= 1, got '0'" in capsys.readouterr().err
    assert without_time(records(tmp_path / "threads1")) == without_time(records(tmp_path / "threads2"))


def tiny_flags() -> list[str]:
    """TINY as the run scripts' flags."""
    widths = [f"--{k}={','.join(map(str, v))}" for k, v in TINY.items() if isinstance(v, tuple)]
    numbers = [f"--{k}={v}" for k, v in TINY.items() if not isinstance(v, tuple)]
    return [*widths, *numbers]


def tiny_argv(out: Path, episodes: int = 1) -> list[str]:
    """The run scripts' flags for a tiny run of `episodes` into `out`."""
    return ["--episodes", str(episodes), *tiny_flags(), "--out", str(out), "--quiet"]


def test_a_fresh_run_refuses_a_directory_with_a_run_and_overwrite_replaces_that_run_only(tmp_path, capsys):
    """Stale maps of an earlier, longer run would be drawn by --plot as the new run's (plot_run takes the last)."""
    task = tiny_task()
    run(task, dataclasses.replace(task.config, K=2), tmp_path, quiet=True)
    (tmp_path / "notes.txt").write_text("mine")
    for figure in ("learning_curve.png", "fig1_value.png"):  # as plots.plot_run names them
        (tmp_path / figure).write_bytes(b"an old run's figure")
    with pytest.raises(SystemExit):
        main(task, [*tiny_argv(tmp_path), "--seed", "7"])
    assert f"{tmp_path} already holds a run" in capsys.readouterr().err and len(records(tmp_path)) == 2
    with pytest.raises(ValueError, match="pass --resume to continue it, --overwrite to replace it"):
        run(task, dataclasses.replace(task.config, K=1, seed=7), tmp_path, quiet=True)
    main(task, [*tiny_argv(tmp_path), "--seed", "7", "--overwrite"])
    assert [r["episode"] for r in records(tmp_path)] == [1] and read_config(tmp_path).seed == 7
    assert sorted(p.name for p in (tmp_path / "maps").iterdir()) == ["ep000.npz", "ep001.npz"]
    assert not (tmp_path / "learning_curve.png").exists() and not (tmp_path / "fig1_value.png").exists()
    assert (tmp_path / "notes.txt").read_text() == "mine"


def test_resume_without_a_checkpoint_is_an_error_naming_the_directory(tmp_path, capsys):
    with pytest.raises(SystemExit):
        main(tiny_task(), [*tiny_argv(tmp_path / "typo"), "--resume"])
    assert f"--resume: no checkpoint in {tmp_path / 'typo'}" in capsys.readouterr().err
    assert not (tmp_path / "typo").exists()


def test_an_out_that_cannot_be_made_is_an_error_before_any_training(tmp_path, capsys):
    """A file where a directory must go: the script and `run` name the directory and the reason."""
    (tmp_path / "file").write_text("not a directory")
    out = tmp_path / "file" / "run"
    with pytest.raises(SystemExit):
        main(tiny_task(), tiny_argv(out))
    assert f"{out}: cannot make this directory (Not a directory)" in capsys.readouterr().err
    with pytest.raises(ValueError, match="cannot make this directory"):
        run(tiny_task(), tiny_task().config, out, quiet=True)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file"]


def test_a_run_out_of_memory_stops_with_numpys_message_and_names_the_run_in_a_sweep(tmp_path, monkeypatch):
    # a size too large for the machine (--batch_size 100000000000) ended in a traceback; here improve stands in for it
    from dove_ref import workers

    def too_large(self, on_progress=None):
        raise MemoryError("Unable to allocate 745. GiB for an array with shape (100000000000,) and data type int64")

    monkeypatch.setattr(DOVE, "improve", too_large)
    with pytest.raises(SystemExit) as stopped:
        main(tiny_task(), ["--out", str(tmp_path / "run"), "--quiet"])
    assert str(stopped.value.code).startswith("# failed: out of memory: Unable to allocate 745. GiB for an array")
    assert str(stopped.value.code).endswith("\n# stopped: the same sizes run out again; smaller ones need --overwrite")
    with pytest.raises(MemoryError, match=rf"^dve seed 0 \({re.escape(str(tmp_path / 'sweep'))}\): Unable to allocate"):
        workers.run_one("sparse_pendulum", "dve", 0, {"K": 1, **TINY}, str(tmp_path / "sweep"))


@pytest.mark.parametrize("out", ["", " "])
def test_an_empty_out_is_a_usage_error_not_the_current_directory(out, tmp_path, monkeypatch, capsys):
    # Path("") is "."; run from the repository, it wrote the run's files into the repository's root
    monkeypatch.chdir(tmp_path)
    with pytest.raises(SystemExit) as refused:
        main(tiny_task(), ["--out", out, "--quiet"])
    assert refused.value.code == 2 and list(tmp_path.iterdir()) == []
    assert f"--out: expected a directory, got {out!r} (give '.' for the current one)" in capsys.readouterr().err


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


def test_a_file_named_maps_in_the_run_directory_is_refused_before_any_training(tmp_path, capsys):
    (tmp_path / "maps").write_text("mine")
    with pytest.raises(SystemExit):
        main(tiny_task(), tiny_argv(tmp_path))
    assert f"{tmp_path / 'maps'}: a file where a run keeps its maps directory" in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["maps"]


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
            ({"opt/value/step": np.array(1.5)}, "'opt/value/step' is float64 (); expected int64 ()")):
        bad = tmp_path / "bad.npz"
        np.savez(bad, **{**state, **change})
        with pytest.raises(ValueError, match="checkpoint: ") as err:
            load_checkpoint(bad, env.observation_space, env.action_space)
        assert f"{bad}: checkpoint: {message}" in str(err.value)
    np.savez(bad, **{k: v for k, v in state.items() if k != "opt/model/v/W1"})
    with pytest.raises(ValueError, match=r"no array 'opt/model/v/W1'; expected every array that agent_state writes"):
        load_checkpoint(bad, env.observation_space, env.action_space)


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


def test_an_env_whose_package_is_missing_and_a_variant_contradicted_are_argparse_errors(tmp_path, monkeypatch,
                                                                                         capsys):
    import gymnasium

    with pytest.raises(SystemExit):
        main(tiny_task(), [*tiny_argv(tmp_path / "M1"), "--variant", "dove", "--M", "1"])
    assert "M=1: not a dove run (dove: beta > 0, M > 1;" in capsys.readouterr().err

    def missing(entry_point):  # as gymnasium's MuJoCo module raises on import without mujoco
        raise gymnasium.error.DependencyNotInstalled("No module named 'mujoco'")

    monkeypatch.setattr(gymnasium.envs.registration, "load_env_creator", missing)
    with pytest.raises(SystemExit):
        main(tiny_task(), tiny_argv(tmp_path / "env"))
    err = capsys.readouterr().err
    assert "needs a package that is not installed: No module named 'mujoco'" in err
    assert 'pip install -e ".[mujoco]"' in err
    assert not (tmp_path / "M1").exists() and not (tmp_path / "env").exists()


def test_a_mujoco_task_without_mujoco_is_an_argparse_error(tmp_path, capsys):
    import importlib.util

    if importlib.util.find_spec("mujoco") is not None:
        pytest.skip("mujoco is installed")
    with pytest.raises(SystemExit):
        main(TASKS["reacher_mujoco"], ["--out", str(tmp_path / "reacher")])
    err = capsys.readouterr().err  # the project's install command alone (gymnasium's was beside it)
    assert 'Reacher-v5 needs a package that is not installed: MuJoCo is not installed; for MuJoCo\'s envs: pip ' \
        'install -e ".[mujoco]"' in err and "gymnasium[mujoco]" not in err
    assert not (tmp_path / "reacher").exists()


def test_the_variants_set_m_and_beta_as_the_paper_compares_them_and_nothing_else():
    task = TASKS["sparse_pendulum"]
    assert task.config.M > 1 and task.config.beta > 0.0
    expected = {"dove": (task.config.M, task.config.beta), "dve": (task.config.M, 0.0), "single": (1, 0.0)}
    for variant, (M, beta) in expected.items():
        cfg = variant_config(task, variant, {})
        assert (cfg.M, cfg.beta) == (M, beta), variant
        assert dataclasses.replace(cfg, M=task.config.M, beta=task.config.beta) == task.config, variant
    assert sorted(VARIANTS) == sorted(expected)


def test_the_default_run_directory_names_the_variant_the_seed_and_only_a_changed_beta_or_m():
    task = TASKS["sparse_pendulum"]

    def name(variant: str, **overrides) -> str:
        return str(default_run_dir(task, variant, variant_config(task, variant, overrides)))

    assert name("dove", seed=3) == "runs/sparse_pendulum-dove-seed3"
    assert name("single", seed=0) == "runs/sparse_pendulum-single-seed0"
    assert name("dove", seed=0, beta=1.5, M=7) == "runs/sparse_pendulum-dove-beta1.5-M7-seed0"
    assert name("dve", seed=1, M=3, B=7) == "runs/sparse_pendulum-dve-M3-seed1"  # B: refused on a clash instead


def test_the_closing_line_gives_the_last_episodes_goal_steps_or_return():
    summary = {"first_reward_episode": 2, "goal_steps": [0, 5, 3], "returns": [-1.0, 4.0, 2.5]}
    assert outcome(TASKS["sparse_pendulum"], summary) == "first_reward_episode=2 final_goal_steps=3"
    assert outcome(TASKS["hopper"], summary) == "final_return=2.5"


def test_read_records_reads_a_whole_last_line_without_its_newline(tmp_path):
    """A file written by other means may end without a newline; only a line cut off is left out."""
    (tmp_path / "metrics.jsonl").write_text('{"episode": 1}\n{"episode": 2}')
    assert read_records(tmp_path) == [{"episode": 1}, {"episode": 2}]
    (tmp_path / "metrics.jsonl").write_text('{"episode": 1}\n{"epis')
    assert read_records(tmp_path) == [{"episode": 1}]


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


def test_bad_flags_are_argparse_errors_that_name_the_flag(tmp_path, capsys):
    task = tiny_task()
    for flags, message in ((["--gamma", "1.5"], "Config.gamma: expected a value in [0, 1), got 1.5"),
                           (["--model_hidden", "128,,64"], "argument --model_hidden: expected hidden widths as "
                                                           "comma-separated integers such as 128,128"),
                           (["--model_hidden", "(128, 128)"], "('' for none), got '(128, 128)'"),
                           (["--model_hidden", "64,0"], "argument --model_hidden: expected hidden widths >= 1"),
                           (["--B", "abc"], "argument --B: expected an integer, got 'abc'"),
                           (["--episodes", "0"], "argument --episodes: expected an integer >= 1, got '0'"),
                           (["--model_activation", "sin"], "argument --model_activation: invalid choice"),
                           (["--variant", "dve", "--beta", "1"], "beta=1.0: the variant dve has beta = 0.0"),
                           (["--variant", "single", "--M", "3"], "M=3: the variant single has M = 1")):
        with pytest.raises(SystemExit):
            main(task, [*tiny_argv(tmp_path / "run"), *flags])
        assert message in capsys.readouterr().err, flags
    assert not (tmp_path / "run").exists()


def test_widths_read_as_comma_separated_integers_and_an_empty_value_is_none():
    from dove_ref.runs import build_parser, config_from_args

    parser = build_parser(TASKS["sparse_pendulum"])
    args = parser.parse_args(["--model_hidden", "32, 16", "--value_hidden", "", "--N", "none"])
    cfg = config_from_args(TASKS["sparse_pendulum"], args)
    assert (cfg.model_hidden, cfg.value_hidden, cfg.N) == ((32, 16), (), None)
    assert parser.parse_args(["--N", "None"]).N is None and parser.parse_args(["--N", "30"]).N == 30


@pytest.mark.parametrize("name", ["sparse_pendulum", "sparse_mountain_car", "hopper"])
def test_the_help_gives_the_tasks_episodes_the_resume_rule_and_every_flags_format(name, capsys):
    from dove_ref.mlp import ACTIVATIONS
    from dove_ref.runs import build_parser

    with pytest.raises(SystemExit):
        build_parser(TASKS[name]).parse_args(["--help"])
    out = " ".join(capsys.readouterr().out.split())
    k = TASKS[name].config.K
    assert f"episodes to run (Config.K; default {k}); with --resume, the episodes the run goes on to" in out
    assert "an error if --out holds no checkpoint" in out and "--overwrite" in out
    widths = ",".join(map(str, TASKS[name].config.model_hidden))
    assert "--model_hidden W,W" in out and f"'' for none. (default {widths})" in out
    assert "--clip_rollout_states {true,false}" in out and "(default false)" in out
    assert f"--policy_activation {{{','.join(sorted(ACTIVATIONS))}}}" in out


def test_plot_without_matplotlib_fails_before_any_training(tmp_path, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "matplotlib", None)  # import matplotlib raises ImportError
    with pytest.raises(SystemExit):
        main(tiny_task(), [*tiny_argv(tmp_path / "run"), "--plot"])
    assert 'figures need matplotlib: pip install -e ".[plot]"' in capsys.readouterr().err
    assert not (tmp_path / "run").exists()


def test_plot_draws_the_maps_and_the_learning_curve(tmp_path):
    """Skipped without matplotlib (the `plot` extra, which CI does not install)."""
    pytest.importorskip("matplotlib")
    main(tiny_task(), [*tiny_argv(tmp_path), "--plot"])
    for name in ("fig1_reward", "fig1_value", "fig1_policy", "learning_curve"):
        assert (tmp_path / f"{name}.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", name


def test_the_maps_name_the_run_label_their_colour_bars_and_share_scales_where_compared(tmp_path, monkeypatch):
    """D and E (before and after the first reward) share each map's colour scale, so that a drop in sigma shows as
    one; the policy's scale is the action's range. Skipped without matplotlib."""
    pytest.importorskip("matplotlib")
    from matplotlib.figure import Figure

    from dove_ref.oracle_files import load_npz
    from dove_ref.plots import plot_run

    main(tiny_task(), tiny_argv(tmp_path, episodes=2))
    lines = (tmp_path / "metrics.jsonl").read_text().splitlines()
    found = {**json.loads(lines[1]), "goal_steps": 1}  # as if episode 2 had found the reward
    (tmp_path / "metrics.jsonl").write_text("\n".join([lines[0], json.dumps(found)]) + "\n")
    drawn = {}
    monkeypatch.setattr(Figure, "savefig", lambda fig, path, **_: drawn.update({Path(path).name: fig}))
    plot_run(tmp_path)
    panels = {name: [(ax.get_title(), ax.collections[0]) for ax in fig.axes if ax.collections and ax.get_title()]
              for name, fig in drawn.items() if name.startswith("fig1_")}
    assert sorted(panels) == ["fig1_after_first_reward.png", "fig1_before_first_reward.png", "fig1_policy.png",
                              "fig1_reward.png", "fig1_value.png"]
    for name, fig in drawn.items():
        assert "sparse_pendulum dove seed 0" in fig._suptitle.get_text(), name
        bars = [ax.get_ylabel() for ax in fig.axes if not ax.get_title()]  # colour bars have no title
        assert name == "learning_curve.png" or (bars and all(bars)), name
    before, after = (load_npz(tmp_path / "maps" / f"ep00{ep}.npz") for ep in (1, 2))
    for i, key in enumerate(("value", "return_std")):
        shared = (min(before[key].min(), after[key].min()), max(before[key].max(), after[key].max()))
        for name in ("fig1_before_first_reward.png", "fig1_after_first_reward.png"):
            assert panels[name][i][1].get_clim() == shared, (name, key)
    from dove_envs.sparse_pendulum import GOAL_ANGLE

    for name, fig in drawn.items():  # the goal's edges, |theta| = 15 degrees, on every map
        for ax in (ax for ax in fig.axes if ax.collections and ax.get_title() and name != "learning_curve.png"):
            assert sorted(line.get_xdata()[0] for line in ax.lines) == [-GOAL_ANGLE, GOAL_ANGLE], name
    [(policy_title, policy)] = panels["fig1_policy.png"]
    assert policy_title == "policy pi(s)" and policy.get_clim() == (-2.0, 2.0) and policy.get_cmap().name == "coolwarm"
    [(value_title, _), _] = panels["fig1_value.png"]
    assert value_title == "optimistic value V(s)"
    main(tiny_task(), [*tiny_argv(tmp_path / "dve"), "--variant", "dve"])
    plot_run(tmp_path / "dve")
    value_axes = next(ax for ax in drawn["fig1_value.png"].axes if ax.collections and ax.get_title())
    assert value_axes.get_title() == "value V(s), beta = 0 (not optimistic)"


def test_the_learning_curve_sets_the_return_beside_goal_steps_or_else_an_info_mean(tmp_path, monkeypatch):
    """The second panel is the goal steps of a task with a goal, the hopper's mean_x_velocity, or none for an env id
    without either. Skipped without matplotlib."""
    pytest.importorskip("matplotlib")
    from matplotlib.figure import Figure

    drawn = []  # each figure's y labels, in the order they are saved
    monkeypatch.setattr(Figure, "savefig", lambda fig, *_, **__: drawn.append([a.get_ylabel() for a in fig.axes]))
    hopper = dataclasses.replace(TASKS["hopper"], config=Config(K=1, N=5, **TINY))
    env_id = dataclasses.replace(get_task("Pendulum-v1"), config=Config(K=1, **TINY))
    runs = ((tiny_task(), "pendulum"), (hopper, "hopper"), (env_id, "env_id"))
    for task, name in runs:
        main(task, [*tiny_argv(tmp_path / name), "--plot"])
        assert json.loads((tmp_path / name / "summary.json").read_text())["goal"] is task.goal
    learning = [labels for labels in drawn if labels[0] == "episodic return"]  # plots.METRIC_LABELS's
    assert learning == [["episodic return", "steps in goal region"],
                        ["episodic return", "forward velocity (m/s), episode mean"], ["episodic return"]]


def test_a_task_without_a_goal_does_not_report_reward_finding(tmp_path, capsys):
    hopper = dataclasses.replace(TASKS["hopper"], config=Config(K=1, N=5, **TINY))
    main(hopper, [arg for arg in tiny_argv(tmp_path) if arg != "--quiet"])
    last = capsys.readouterr().out.splitlines()[-1]
    assert last.startswith("# final_return=") and "first_reward_episode" not in last and "goal_steps" not in last
    main(tiny_task(), [arg for arg in tiny_argv(tmp_path / "pendulum") if arg != "--quiet"])
    assert capsys.readouterr().out.splitlines()[-1].startswith("# first_reward_episode=None final_goal_steps=")


def test_random_baseline_refuses_zero_episodes(capsys):
    from tests.builders import load_example

    with pytest.raises(SystemExit):
        load_example("random_baseline").main(["sparse_pendulum", "--episodes", "0"])
    assert "argument --episodes: expected an integer >= 1, got '0'" in capsys.readouterr().err


def test_hopper_example_picks_the_reward_by_flag(tmp_path):
    # --reward mbbl runs the task hopper_mbbl (MBBL's reward), the default the task hopper; the rest of the
    # command line is the run scripts'. The same seed and flags, so only the reward differs.
    flags = ["--episodes", "1", "--N", "20", "--quiet", "--B", "1", "--model_steps", "2", "--batch_size", "8",
             "--model_hidden", "8", "--policy_hidden", "8", "--value_hidden", "8"]
    summaries = {}
    for reward, task in (([], "hopper"), (["--reward", "mbbl"], "hopper_mbbl")):
        out = tmp_path / task
        subprocess.run([sys.executable, str(ROOT / "examples" / "hopper.py"), *reward, *flags, "--out", str(out)],
                       check=True, capture_output=True, text=True, timeout=120)
        summaries[task] = json.loads((out / "summary.json").read_text())
        assert summaries[task]["task"] == task
    # 20 healthy steps: v5 gives 1 per step, MBBL 1 - 3 (z - 1.3)^2 with z near 1.25 (both plus v_x and costs)
    assert summaries["hopper"]["returns"][0] != summaries["hopper_mbbl"]["returns"][0]
    assert 15.0 < summaries["hopper_mbbl"]["returns"][0] < summaries["hopper"]["returns"][0] < 25.0
    bad = subprocess.run([sys.executable, str(ROOT / "examples" / "hopper.py"), "--reward", "mujoco"],
                         capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and "invalid choice: 'mujoco'" in bad.stderr
    usage = subprocess.run([sys.executable, str(ROOT / "examples" / "hopper.py"), "--help"], capture_output=True,
                           text=True, timeout=60, check=True).stdout
    assert usage.startswith("usage: hopper.py ") and "\n  --reward {mbbl,v5}    Hopper-v5's reward" in usage


def test_ctrl_c_says_how_to_go_on_resume_after_a_finished_episode_else_overwrite(tmp_path, monkeypatch, capsys):
    import dove_ref.runs as runs_module

    def interrupted(*_, **__):
        raise KeyboardInterrupt

    handler = signal.getsignal(signal.SIGINT)  # main ignores SIGINT while it exits: give it back to pytest
    try:
        for finished in (0, 1):
            out = tmp_path / f"finished{finished}"
            if finished:
                main(tiny_task(), tiny_argv(out))
            monkeypatch.setattr(runs_module, "run", interrupted)
            with pytest.raises(SystemExit) as stop:
                main(tiny_task(), [*tiny_argv(out, episodes=2), *(["--resume"] if finished else [])])
            monkeypatch.undo()
            assert stop.value.code == 130
            err = capsys.readouterr().err.strip()
            assert err == (f"# interrupted: {out} keeps the episodes the run finished; the same command with --resume "
                           "continues it" if finished else "# interrupted before the run saved a checkpoint: the same "
                           f"command with --overwrite starts it in {out} again")
    finally:
        signal.signal(signal.SIGINT, handler)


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
