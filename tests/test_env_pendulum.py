"""SparsePendulum: exact Pendulum-v1 dynamics, sparse reward, start at rest, pure functions."""

from __future__ import annotations

import dove_envs  # noqa: F401  (registers the envs)
import gymnasium as gym
import numpy as np
import pytest
from dove_envs import sparse_pendulum as sp

ID = "dove_envs/SparsePendulum-v0"


def pump(state: np.ndarray) -> np.ndarray:
    """Energy pumping: full torque along the velocity; swings up from rest in about 50 steps."""
    return np.array([2.0 if state[1] >= 0 else -2.0], dtype=np.float32)


def test_starts_exactly_at_rest_hanging_down():
    env = gym.make(ID)
    for seed in (0, 1, None):
        obs, info = env.reset(seed=seed)
        assert np.array_equal(env.unwrapped.state, [np.pi, 0.0])
        assert np.array_equal(obs, np.array([-1.0, np.sin(np.pi), 0.0], dtype=np.float32))
        assert obs[0] == -1.0 and 0.0 < obs[1] < 1.3e-16 and obs[2] == 0.0
        assert info == {}
    obs, _ = env.reset(options={"randomize": False})
    assert np.array_equal(env.unwrapped.state, [np.pi, 0.0])


def test_randomize_option_samples_like_pendulum_v1():
    env = gym.make(ID).unwrapped
    states = []
    for seed in range(200):
        env.reset(seed=seed, options={"randomize": True})
        states.append(env.state.copy())
    states = np.array(states)
    assert np.all(np.abs(states[:, 0]) <= np.pi) and np.all(np.abs(states[:, 1]) <= 1.0)
    assert states[:, 0].std() > 1.0 and states[:, 1].std() > 0.3
    env.reset(seed=7, options={"randomize": True})
    again = env.state.copy()
    env.reset(seed=7, options={"randomize": True})
    assert np.array_equal(env.state, again)
    original = gym.make("Pendulum-v1").unwrapped
    original.reset(seed=7)
    assert np.array_equal(original.state, again)  # the same draw as Pendulum-v1's own reset


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_states_are_identical_to_gymnasium_pendulum_v1(seed):
    env = gym.make(ID).unwrapped
    original = gym.make("Pendulum-v1").unwrapped
    rng = np.random.default_rng(seed)
    env.reset(seed=seed)
    original.reset(seed=seed)
    clipped_actions = speed_limited = 0
    for t in range(3000):
        if t % 200 == 0:  # a new episode, alternating the default and random starts
            env.reset(options={"randomize": t % 400 == 0})
            original.state = env.state.copy()
        # Random torques beyond the limits, and pumping phases that reach the speed limit.
        if (t // 100) % 2:
            action = pump(env.state)
        else:
            action = rng.uniform(-3.0, 3.0, size=1).astype(np.float32)
        obs, *_ = env.step(action)
        original_obs, *_ = original.step(action)
        assert np.array_equal(env.state, original.state), t
        assert np.array_equal(obs, original_obs), t
        clipped_actions += abs(action[0]) > 2.0
        speed_limited += abs(env.state[1]) == 8.0
    assert clipped_actions > 300 and speed_limited > 10  # both clipping branches were exercised


def test_pure_functions_agree_with_step_on_a_grid():
    th, thdot = np.meshgrid(np.linspace(-7.0, 7.0, 41), np.linspace(-8.0, 8.0, 17), indexing="ij")
    states = np.stack([th, thdot], axis=-1)  # (41, 17, 2)
    rng = np.random.default_rng(0)
    actions = rng.uniform(-2.5, 2.5, size=(41, 17, 1)).astype(np.float32)
    actions[0, :, 0] = 2.0  # exact limits and
    actions[1, :, 0] = -2.0
    actions[2, :, 0] = 0.0  # no torque
    next_states = sp.dynamics(states, actions)
    rewards = sp.reward(states, actions, ctrl_cost_weight=0.01)
    goals = sp.goal(next_states)
    observations = sp.observation(next_states)
    assert next_states.shape == (41, 17, 2) and rewards.shape == goals.shape == (41, 17)
    assert observations.shape == (41, 17, 3) and next_states.dtype == rewards.dtype == np.float64
    assert goals.any() and not goals.all()
    env = sp.SparsePendulumEnv(ctrl_cost_weight=0.01)
    env.reset(seed=0)
    for i, j in np.ndindex(41, 17):
        env.state = states[i, j].copy()
        obs, r, terminated, truncated, info = env.step(actions[i, j])
        assert np.array_equal(env.state, next_states[i, j])
        assert r == rewards[i, j]
        assert info["in_goal"] == goals[i, j]
        assert np.array_equal(obs, observations[i, j].astype(np.float32))
        assert not terminated and not truncated
    # Any batch shape, the same numbers as elementwise.
    flat = sp.reward(states.reshape(-1, 2), actions.reshape(-1, 1), ctrl_cost_weight=0.01)
    assert np.array_equal(flat, rewards.reshape(-1))
    assert sp.dynamics(np.array([np.pi, 0.0]), np.array([0.0])).shape == (2,)


def test_goal_region_is_15_degrees_around_upright_and_wraps():
    eps = 1e-9  # angle_normalize moves angles by an ulp or so, so stay off the exact edge
    edge = np.deg2rad(15.0)
    th = np.array(
        [0.0, edge - eps, eps - edge, edge + eps, -edge - eps, 2 * np.pi, 2 * np.pi + edge - eps, np.pi, -4 * np.pi]
    )
    expected = [True, True, True, False, False, True, True, False, True]
    assert sp.goal(np.stack([th, np.zeros_like(th)], axis=-1)).tolist() == expected
    assert sp.goal(np.array([0.1, 8.0])) and not sp.goal(np.array([0.3, 0.0]))  # velocity does not matter


def test_reward_is_the_goal_indicator_after_the_step_minus_the_control_cost():
    env = sp.SparsePendulumEnv()
    env.reset(seed=0)
    # Just outside the goal, moving into it: the reward counts the state after the step.
    env.state = np.array([np.deg2rad(15.5), -1.0])
    _, r, _, _, info = env.step(np.array([3.0], dtype=np.float32))  # clipped to 2
    assert info["in_goal"] and abs(env.state[0]) <= np.deg2rad(15.0)
    assert r == 1.0 - 0.001 * 2.0**2
    # Inside the goal, leaving it.
    env.state = np.array([np.deg2rad(14.9), 8.0])
    _, r, _, _, info = env.step(np.array([0.5], dtype=np.float32))
    assert not info["in_goal"] and r == -0.001 * 0.25
    env = sp.SparsePendulumEnv(ctrl_cost_weight=0.0)
    env.reset()
    assert env.step(np.array([2.0]))[1] == 0.0


def test_random_torques_never_reach_the_goal():
    """Sparsity: 100 episodes (20,000 steps) of uniform random torques from rest, none in the goal.

    Measured with the pure dynamics over 2,000,000 random steps: no goal step, and the closest
    approach to upright was 50.9 degrees.
    """
    env = gym.make(ID)
    env.action_space.seed(0)
    env.reset(seed=0)
    goal_steps = steps = 0
    closest = np.pi
    for _ in range(100):
        truncated = False
        while not truncated:
            _, _, _, truncated, info = env.step(env.action_space.sample())
            goal_steps += info["in_goal"]
            steps += 1
            closest = min(closest, abs(sp.angle_normalize(env.unwrapped.state[0])))
        env.reset()
    assert steps == 20_000
    assert goal_steps == 0
    assert closest > np.deg2rad(30.0)
    # ...while a swing-up controller finds it within one episode, so the indicator can fire.
    env.reset()
    found = []
    for _ in range(sp.EPISODE_STEPS):
        found.append(env.step(pump(env.unwrapped.state))[4]["in_goal"])
    assert any(found)


def test_project_observation_keeps_valid_observations_and_maps_others_onto_the_circle():
    rng = np.random.default_rng(0)
    th, thdot = rng.uniform(-np.pi, np.pi, 1000), rng.uniform(-8.0, 8.0, 1000)
    valid = sp.observation(np.stack([th, thdot], axis=-1))
    np.testing.assert_allclose(sp.project_observation(valid), valid, rtol=0, atol=1e-15)
    scale = rng.uniform(0.1, 3.0, (1000, 1))
    off = valid * np.concatenate([scale, scale, 2 * np.ones((1000, 1))], axis=1)  # off the circle, thdot x2
    projected = sp.project_observation(off)
    np.testing.assert_allclose(projected[:, :2], valid[:, :2], rtol=0, atol=1e-15)  # same angle
    np.testing.assert_array_equal(projected[:, 2], 2 * thdot)  # speeds are left alone
    np.testing.assert_array_equal(sp.project_observation(np.zeros((2, 4, 3))), np.tile([1.0, 0.0, 0.0], (2, 4, 1)))
