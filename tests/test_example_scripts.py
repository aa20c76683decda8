"""The example scripts run: sparse_pendulum.py, hopper.py's two rewards, mujoco_tasks.py (its tasks where mujoco
is installed, its usage without) and random_baseline.py's random, still and hold policies."""

import json
import platform
import subprocess
import sys

import numpy as np
import pytest

from dove_ref.runs import keep_freed_memory
from dove_ref.tasks import TASKS
from tests.builders import ROOT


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


def test_the_sweep_example_runs_the_sweeps_command_line():
    done = subprocess.run([sys.executable, str(ROOT / "examples" / "sweep.py"), "--help"], capture_output=True,
                          text=True, timeout=60)
    assert done.returncode == 0 and done.stdout.startswith("usage: sweep.py ") and "--variants" in done.stdout


def test_the_mujoco_example_refuses_a_task_of_dove_envs():
    from dove_ref.tasks import TASKS
    from tests.builders import load_example

    mujoco = load_example("mujoco_tasks")
    assert mujoco.mujoco_task("reacher_mujoco") is TASKS["reacher_mujoco"]
    for name in ("sparse_pendulum", "hopper"):  # tasks, but not MuJoCo's
        with pytest.raises(ValueError, match=f"unknown task '{name}'; expected one of reacher_mujoco, "):
            mujoco.mujoco_task(name)
