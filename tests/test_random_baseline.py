"""examples/random_baseline.py's command line and the flag readers it shares (its runs are tested in
tests/test_example_scripts.py)."""

from __future__ import annotations

import gymnasium
import numpy as np
import pytest
from gymnasium import spaces

from dove_ref.flags import positive_int, seed_int
from tests.builders import load_example


@pytest.mark.parametrize("value", ["-1", "x", "1.5", "²"])
def test_a_seed_that_is_not_an_integer_at_least_zero_is_an_argparse_error(value, capsys):
    """A negative seed used to reach gymnasium, whose 'Seed must be greater or equal to zero' was a traceback."""
    baseline = load_example("random_baseline")
    with pytest.raises(SystemExit) as exit_:
        baseline.main(["sparse_pendulum", "--episodes", "1", "--seeds", value, "0"])
    assert exit_.value.code == 2
    assert f"argument --seeds: expected a seed, an integer >= 0, got '{value}'" in capsys.readouterr().err
    assert seed_int("0") == 0 and seed_int(" 7") == 7 and positive_int("3") == 3


@pytest.mark.parametrize(("argv", "message"), [
    (["--seeds", "1", "0", "1"], "--seeds: 1 given more than once; expected each once"),
    (["--episodes", "1", "--episodes", "2"], "--episodes given twice"),
    (["--policy", "still", "--policy", "random"], "--policy given twice"),
    (["--epi", "1"], "unrecognized arguments: --epi 1"),
])
def test_a_flag_or_seed_given_twice_and_an_abbreviated_flag_are_argparse_errors(argv, message, capsys):
    """argparse kept the last use of a flag and took --epi for --episodes; a seed given twice ran twice."""
    with pytest.raises(SystemExit) as exit_:
        load_example("random_baseline").main(["sparse_pendulum", *argv])
    assert exit_.value.code == 2 and message in capsys.readouterr().err


def test_the_last_tenth_mean_is_over_the_last_tenth_of_the_episodes(capsys):
    baseline = load_example("random_baseline")
    baseline.main(["sparse_pendulum", "--episodes", "20", "--seeds", "0"])
    returns = baseline.baseline_returns("sparse_pendulum", 20, 0)
    line = capsys.readouterr().out.strip()
    assert line.endswith(f" mean_return={np.mean(returns):.3f} mean_return_last_tenth={np.mean(returns[-2:]):.3f}")


def test_the_random_baseline_gives_the_same_returns_for_the_same_seed():
    baseline = load_example("random_baseline")
    assert baseline.baseline_returns("sparse_pendulum", 2, 3) == baseline.baseline_returns("sparse_pendulum", 2, 3)


def test_seeds_do_not_share_their_episodes_start_states():
    """Reset seeds seed + episode would give seed 0's second episode seed 1's first start; the hopper's start is
    random and `still` deterministic, so equal starts would give equal returns."""
    baseline = load_example("random_baseline")
    second_of_seed_0 = baseline.baseline_returns("hopper", 2, 0, "still")[1]
    assert second_of_seed_0 != baseline.baseline_returns("hopper", 1, 1, "still")[0]


def test_an_env_with_a_nan_reward_stops_the_baseline_with_its_message():
    # it printed mean_return=nan and exited 0
    from tests.bad_env import ENV_ID

    baseline = load_example("random_baseline")
    with pytest.raises(SystemExit, match=r"^# failed: seed 0, episode 2, step 1: env.step: reward: expected finite"):
        baseline.main([ENV_ID, "--episodes", "3"])


class ActionRewardEnv(gymnasium.Env):
    """Reward = the action, observation always 0: a return is the sum of the actions taken."""

    observation_space = spaces.Box(-1.0, 1.0, (2,))
    action_space = spaces.Box(-1.0, 1.0, (1,))

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        return np.zeros(2, dtype=np.float32), {}

    def step(self, action):
        return np.zeros(2, dtype=np.float32), float(action[0]), False, False, {}


@pytest.fixture
def action_reward_env():
    env_id = "DoveTestActionReward-v0"
    gymnasium.register(env_id, entry_point=ActionRewardEnv, max_episode_steps=3, disable_env_checker=True)
    yield env_id
    gymnasium.registry.pop(env_id)


def _sampled_sum(seed: int, steps: int) -> float:
    box = spaces.Box(-1.0, 1.0, (1,))
    box.seed(seed)
    total = 0.0
    for _ in range(steps):
        total += float(box.sample()[0])
    return total


def test_random_actions_are_drawn_from_the_action_space_seeded_by_the_seed(action_reward_env):
    """Each seed draws its own actions: with action_space.seed(0) every seed would take seed 0's actions."""
    baseline = load_example("random_baseline")
    returns = {seed: baseline.baseline_returns(action_reward_env, 1, seed)[0] for seed in (0, 1)}
    assert returns == {seed: _sampled_sum(seed, 3) for seed in (0, 1)}
    assert returns[0] != returns[1]


def test_n_stops_an_episode_after_exactly_n_steps(action_reward_env):
    """--N 2 in an env whose time limit is 3: two actions summed, not three."""
    baseline = load_example("random_baseline")
    assert baseline.baseline_returns(action_reward_env, 1, 0, N=2) == [_sampled_sum(0, 2)]
    assert baseline.baseline_returns(action_reward_env, 1, 0, N=1) == [_sampled_sum(0, 1)]


def test_hold_runs_on_every_hopper_task_it_names():
    baseline = load_example("random_baseline")
    for task in ("hopper", "hopper_mbbl"):  # hopper_mujoco needs the mujoco extra
        baseline.check_policy(task, "hold")
    [total] = baseline.baseline_returns("hopper_mbbl", 1, 0, "hold", N=5)
    assert np.isfinite(total)


def test_hold_pose_is_pd_on_the_joint_angles_and_the_joint_rates():
    """Hopper-v5's observation: z, torso angle, thigh/leg/foot angles (2:5), x/z/torso velocities (5:8), and the
    three joints' rates (8:11); the torso's rate must not enter."""
    baseline = load_example("random_baseline")
    obs = np.zeros(11)
    obs[2:5] = [0.01, -0.02, 0.0]
    obs[5:8] = [3.0, -4.0, 5.0]  # body velocities: no part of the joints' PD
    obs[8:11] = [1.0, -2.0, 0.5]
    np.testing.assert_allclose(baseline.hold_pose(obs), [-8 * 0.01 - 0.2, 8 * 0.02 + 0.4, -0.1], rtol=1e-12)
    assert np.array_equal(baseline.hold_pose(np.full(11, 10.0)), [-1.0, -1.0, -1.0])  # clipped to the Box
