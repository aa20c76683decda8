"""examples/car_schedules.py: bang-bang schedules of the sparse mountain car, and a run's first push."""

import dataclasses
import re
import shutil
import subprocess
import sys
from types import SimpleNamespace

import dove_envs  # noqa: F401  (registers the envs)
import gymnasium as gym
import numpy as np
import pytest
from dove_envs.sparse_mountain_car import START_POSITION

from dove_ref.config import Config
from dove_ref.mlp import predict
from dove_ref.run_files import append_record, write_records
from dove_ref.runs import run
from tests.builders import ROOT, load_example
from tests.run_helpers import records, tiny_task


def load_schedules():
    return load_example("car_schedules")


@pytest.fixture(scope="module")
def car_run(tmp_path_factory):
    """One tiny car run, read (never written) by the tests of the script on a run directory."""
    out = tmp_path_factory.mktemp("car") / "run"
    run(tiny_task("sparse_mountain_car"), tiny_task("sparse_mountain_car").config, out, quiet=True)
    return out


@pytest.mark.parametrize("sign,k,j", [(-1.0, 19, 90), (1.0, 4, 24), (1.0, 57, 22), (-1.0, 0, 0), (1.0, 200, 0)])
def test_schedule_goal_steps_equal_the_env_stepped_with_the_schedule(sign, k, j):
    env = gym.make("dove_envs/SparseMountainCar-v0")
    env.reset(seed=0)
    in_goal = 0
    for t in range(200):
        action = -sign if k <= t < k + j else sign
        in_goal += env.step(np.array([action], dtype=np.float32))[4]["in_goal"]
    assert load_schedules().schedule_goal_steps(sign, np.array([k]), np.array([j]))[0] == in_goal


def test_first_push_counts_the_steps_before_the_action_changes_sign():
    first_push = load_schedules().first_push
    assert first_push(np.array([0.98, 0.7, 0.2, -1.0])) == (1.0, 3)
    assert first_push(np.array([-0.4, -1.0, 0.0, -1.0])) == (-1.0, 2)
    assert first_push(np.array([-1.0, -0.6, -0.55])) == (-1.0, 3)


def test_the_script_prints_the_best_schedules_and_each_runs_last_episode(car_run):
    out = subprocess.run([sys.executable, str(ROOT / "examples" / "car_schedules.py"), str(car_run)],
                         capture_output=True, text=True, check=True).stdout.splitlines()
    assert out[:2] == ["best first_push=-1 k=19 j=90 goal_steps=135 stops_after=44 longest_push_over_half=65",
                       "best first_push=+1 k=1 j=20 goal_steps=133 stops_after=44 longest_push_over_half=36"]
    assert out[2].startswith(f"run={car_run} first_push=")
    assert f" goal_steps={records(car_run)[-1]['goal_steps']} " in out[2]
    every = subprocess.run([sys.executable, str(ROOT / "examples" / "car_schedules.py"), "--every-episode",
                            str(car_run)], capture_output=True, text=True, check=True).stdout.splitlines()
    assert every[:2] == out[:2]
    assert [line.split(" first_push=")[0] for line in every[2:]] == [
        f"run={car_run} episode={record['episode']}" for record in records(car_run)]
    assert all(f" goal_steps={record['goal_steps']} " in line for line, record in zip(every[2:], records(car_run)))
    assert all(re.search(r" best_j=\d+ first_goal_step=\d+ goal_exits=\d+$", line) for line in every[2:])
    assert all(line.endswith(" first_goal_step=0 goal_exits=0") for line, record in zip(every[2:], records(car_run))
               if record["goal_steps"] == 0)
    assert every[-1].replace(f" episode={len(records(car_run))}", "") == out[2]


@pytest.mark.parametrize("sign", [-1.0, 1.0])
def test_the_car_stops_after_the_steps_that_stops_after_gives(sign):
    env = gym.make("dove_envs/SparseMountainCar-v0")
    env.reset(seed=0)
    velocities = [env.step(np.array([sign], dtype=np.float32))[0][1] for _ in range(100)]
    k = load_schedules().stops_after(sign)
    assert all(v * sign > 0 for v in velocities[: k - 1]) and velocities[k - 1] * sign < 0


@pytest.mark.parametrize("sign", [-1.0, 1.0])
def test_longer_first_pushes_than_the_longest_over_half_keep_at_most_half_of_the_episode(sign):
    schedules = load_schedules()
    k = schedules.longest_push_over_half(schedules.best_per_push(sign, np.arange(1, 121))[0])
    assert schedules.best_schedule(sign, k)[0] > 100
    assert schedules.best_schedule(sign, np.arange(k + 1, 121))[0] <= 100


def test_episodes_slices_the_memory_into_the_runs_episodes_in_turn():
    a = np.array([[0.5], [-1.0], [1.0], [-0.2], [-0.3]])
    s_next = np.array([[0.5, 0.0], [0.0, 0.0], [0.46, 0.0], [0.47, 0.0], [0.6, 0.0]])  # goal: x >= 0.45
    agent = SimpleNamespace(memory=SimpleNamespace(a=a, s_next=s_next))
    got = list(load_schedules().episodes(agent, [3, 2]))
    assert [actions.tolist() for actions, _ in got] == [[0.5, -1.0, 1.0], [-0.2, -0.3]]
    assert [in_goal.tolist() for _, in_goal in got] == [[True, False, True], [True, True]]


@pytest.mark.parametrize("in_goal,expected", [
    ([False, False, True, True, True], (3, 0)),  # in from step 3 to the end
    ([True, False, True, True, False], (1, 2)),
    ([False, False], (0, 0)),
    ([False, True, False], (2, 1)),
])
def test_goal_stretch_gives_the_first_step_in_the_goal_and_the_exits_after_it(in_goal, expected):
    assert load_schedules().goal_stretch(np.array(in_goal)) == expected


def test_policy_returns_equal_the_discounted_rewards_of_the_env_stepped_with_the_policy():
    env = gym.make("dove_envs/SparseMountainCar-v0", max_episode_steps=None)
    pump = SimpleNamespace(config=Config(), act=lambda s: np.where(np.asarray(s)[..., 1:] >= 0, 0.9, -0.7))
    obs, _ = env.reset(seed=0)
    gamma, expected, in_goal = pump.config.gamma, 0.0, 0
    for t in range(250):
        obs, r, _, _, info = env.step(pump.act(obs))
        expected, in_goal = expected + gamma**t * r, in_goal + info["in_goal"]
    assert in_goal > 100  # the goal's reward is in the sum, not only the control cost
    start = np.array([[START_POSITION, 0.0]])
    got = load_schedules().policy_returns(pump, start, tol=gamma**249.5)  # 250 steps
    np.testing.assert_allclose(got, [expected], rtol=1e-12)


def test_the_value_check_prints_the_value_against_the_policys_returns(car_run, capsys):
    load_schedules().main(["--value", str(car_run)])
    line = capsys.readouterr().out.splitlines()[-1]
    assert line.startswith(f"value run={car_run} states=")
    numbers = dict(item.split("=") for item in line.split()[2:])
    assert list(numbers) == ["states", "corr_value_return", "mean_value", "mean_return", "value_pick_real", "best_real",
                             "push_left_value", "push_right_value", "push_left_real", "push_right_real"]
    schedules = load_schedules()
    expected = schedules.value_check(schedules.load_car_run(car_run)[0])
    assert numbers == {key: f"{x:.3f}" if key != "states" else str(x) for key, x in expected.items()}
    assert -1.0 <= expected["corr_value_return"] <= 1.0 and expected["best_real"] >= expected["value_pick_real"]


def full_push_by_hand(agent, sign: float) -> tuple[float, float, float]:
    """(rewards + gamma^T V(s_T), rewards + gamma^T return, return) of a push `sign` for T steps from rest, the
    return the policy's in the env from s_T, to gamma^t < 1e-3: the env stepped by hand."""
    gamma, T = agent.config.gamma, agent.config.T
    env = gym.make("dove_envs/SparseMountainCar-v0", max_episode_steps=None)
    obs, _ = env.reset(seed=0)
    head = ret = 0.0
    for t in range(T):
        obs, r, *_ = env.step(np.array([sign]))
        head += gamma**t * r
    value = head + gamma**T * float(predict(agent.value, obs.astype(np.float64)[None])[0, 0])
    for t in range(int(np.ceil(np.log(1e-3) / np.log(gamma)))):
        obs, r, *_ = env.step(agent.act(obs))
        ret += gamma**t * r
    return value, head + gamma**T * ret, ret


def test_value_check_of_two_schedules_equals_the_env_stepped_by_hand(car_run):
    schedules = load_schedules()
    agent, _ = schedules.load_car_run(car_run)
    got = schedules.value_check(agent, max_push=0)  # k = j = 0: one sign for the first T steps, either sign
    _, real, returns = zip(*(full_push_by_hand(agent, sign) for sign in (-1.0, 1.0)))
    assert got["best_real"] == pytest.approx(max(real), rel=1e-12, abs=1e-15)
    assert got["mean_return"] == pytest.approx(np.mean(returns), rel=1e-12, abs=1e-15)
    assert got["value_pick_real"] in [pytest.approx(x, rel=1e-12, abs=1e-15) for x in real]


def test_value_check_ranks_a_full_push_either_way_as_the_env_stepped_by_hand(car_run):
    schedules = load_schedules()
    agent, _ = schedules.load_car_run(car_run)
    got = schedules.value_check(agent, max_push=4)  # 9 schedules per sign, the full push first among them
    for name, sign in (("left", -1.0), ("right", 1.0)):
        value, real, _ = full_push_by_hand(agent, sign)
        assert got[f"push_{name}_value"] == pytest.approx(value, rel=1e-12, abs=1e-15)
        assert got[f"push_{name}_real"] == pytest.approx(real, rel=1e-12, abs=1e-15)


def test_value_check_weighs_each_state_once_however_many_schedules_reach_it(car_run):
    """Pushes of T steps or more reach no new state in T steps: schedules up to 2T add only copies of the states
    up to T, which leave the correlation and the means as they were (weighted per schedule, they moved them)."""
    schedules = load_schedules()
    agent, _ = schedules.load_car_run(car_run)
    T = agent.config.T
    up_to_T, up_to_2T = (schedules.value_check(agent, max_push=n, every=1) for n in (T, 2 * T))
    assert up_to_T["states"] == up_to_2T["states"] < 2 * (T + 1) ** 2
    for key in ("states", "corr_value_return", "mean_value", "mean_return", "best_real"):
        assert up_to_2T[key] == pytest.approx(up_to_T[key], rel=1e-12, abs=1e-15), key


def test_the_script_reads_a_run_of_shorter_episodes_against_schedules_of_as_many_steps(tmp_path, capsys):
    task = tiny_task("sparse_mountain_car")
    run(task, dataclasses.replace(task.config, K=1, N=30), tmp_path, quiet=True)
    load_schedules().main([str(tmp_path)])
    line = capsys.readouterr().out.splitlines()[-1]
    assert line.startswith(f"run={tmp_path} first_push=")
    assert f" goal_steps={records(tmp_path)[-1]['goal_steps']} best_with_that_push=0 " in line  # none in 30 steps


def test_the_script_names_a_directory_that_is_not_a_car_run(tmp_path, capsys):
    pendulum = tmp_path / "pendulum"
    run(tiny_task(), dataclasses.replace(tiny_task().config, K=1), pendulum, quiet=True)
    for directory, message in ((tmp_path / "missing", "no checkpoint.npz; expected the directory of a "
                                                      "sparse_mountain_car run"),
                               (pendulum, "expected a sparse_mountain_car run of at least one episode")):
        with pytest.raises(SystemExit):
            load_schedules().main([str(directory)])
        assert f"{directory}: {message}" in capsys.readouterr().err


def test_a_metrics_line_past_the_checkpoint_is_not_read_as_an_episode(car_run, tmp_path):
    """A run stopped after a metrics line but before its checkpoint: the script reads the checkpoint's episodes."""
    shutil.copytree(car_run, tmp_path / "run")
    extra = {**records(car_run)[-1], "episode": len(records(car_run)) + 1, "steps": 7}
    append_record(tmp_path / "run" / "metrics.jsonl", extra)
    agent, steps = load_schedules().load_car_run(tmp_path / "run")
    assert steps == [record["steps"] for record in records(car_run)] and len(steps) == agent.episode == 3


@pytest.mark.parametrize("steps", [None, 0, "x", 5, -3, 9999])
def test_steps_per_episode_that_do_not_add_up_to_the_memory_are_refused(car_run, tmp_path, capsys, steps):
    # a missing or non-integer count was a traceback, and a wrong one cut another episode's steps out of memory
    shutil.copytree(car_run, tmp_path / "run")
    rows = records(car_run)
    rows[0] = {k: v for k, v in rows[0].items() if k != "steps"} if steps is None else {**rows[0], "steps": steps}
    write_records(tmp_path / "run" / "metrics.jsonl", rows)
    with pytest.raises(SystemExit):
        load_schedules().main([str(tmp_path / "run")])
    assert "metrics.jsonl's steps per episode" in capsys.readouterr().err


def test_policy_returns_at_gamma_0_are_the_first_reward():
    # the horizon log(tol) / log(gamma) was 0 steps at gamma 0: every return 0, whatever the reward
    pump = SimpleNamespace(config=Config(gamma=0.0), act=lambda s: np.full((len(s), 1), 1.0))
    start = np.array([[START_POSITION, 0.0], [0.5, 0.0]])
    expected = load_schedules().car.reward(start, pump.act(start))
    np.testing.assert_array_equal(load_schedules().policy_returns(pump, start), expected)
    assert expected[1] > 0 > expected[0]
