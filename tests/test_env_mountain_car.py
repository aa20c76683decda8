"""SparseMountainCar: exact MountainCarContinuous-v0 dynamics, sparse reward, start at rest."""

from __future__ import annotations

import dove_envs  # noqa: F401  (registers the envs)
import gymnasium as gym
import numpy as np
import pytest
from dove_envs import sparse_mountain_car as mc

ID = "dove_envs/SparseMountainCar-v0"
F32 = np.float32


def pump(state: np.ndarray, force: float = 1.0) -> np.ndarray:
    """Push along the velocity: reaches the goal from the valley bottom in about 105 steps."""
    return np.array([force if state[1] >= 0 else -force], dtype=np.float32)


def test_starts_exactly_at_rest_at_the_valley_bottom():
    env = gym.make(ID)
    for seed in (0, 1, None):
        obs, info = env.reset(seed=seed)
        assert np.array_equal(env.unwrapped.state, [F32(-np.pi / 6), 0.0])
        assert np.array_equal(obs, np.array([-np.pi / 6, 0.0], dtype=np.float32))
        assert env.unwrapped.state.dtype == np.float64 and info == {}
    assert abs(mc.START_POSITION + np.pi / 6) < 1e-7


def test_randomize_option_samples_like_the_original():
    env = gym.make(ID).unwrapped
    xs = []
    for seed in range(200):
        env.reset(seed=seed, options={"randomize": True})
        assert env.state[1] == 0.0 and env.state[0] == F32(env.state[0])
        xs.append(env.state[0])
    assert -0.6 <= min(xs) < -0.59 and -0.41 < max(xs) <= -0.4
    original = gym.make("MountainCarContinuous-v0").unwrapped
    original.reset(seed=5)
    env.reset(seed=5, options={"randomize": True})
    assert env.state[0] == F32(original.state[0])  # the same draw, rounded to float32


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_states_are_identical_to_gymnasium_mountain_car_continuous(seed):
    """Trajectories equal the original's bit for bit (the original started from our float32 state)."""
    env = gym.make(ID).unwrapped
    original = gym.make("MountainCarContinuous-v0").unwrapped
    rng = np.random.default_rng(seed)
    env.reset(seed=seed)
    original.reset(seed=seed)
    seen = dict.fromkeys(["clipped action", "speed limit", "left wall", "right bound", "goal"], 0)
    for t in range(4000):
        if t % 200 == 0:
            env.reset(options={"randomize": t % 400 == 0})
            original.state = env.state.astype(np.float32)
        phase = (t // 50) % 4  # random forces beyond the limits, and pumping that reaches walls and limits
        if phase == 0:
            action = rng.uniform(-1.5, 1.5, size=1).astype(np.float32)
        else:
            action = pump(env.state, force=(1.0, 1.2, 0.7)[phase - 1])
        obs, *_ = env.step(action)
        original_obs, *_ = original.step(action)
        assert np.array_equal(env.state, original.state), t
        assert np.array_equal(obs, original_obs), t
        seen["clipped action"] += abs(action[0]) > 1.0
        seen["speed limit"] += abs(env.state[1]) == F32(0.07)
        seen["left wall"] += env.state[0] == F32(-1.2)
        seen["right bound"] += env.state[0] == F32(0.6)
        seen["goal"] += env.state[0] >= 0.45
    assert all(count > 0 for count in seen.values()), seen


def test_dynamics_equal_one_original_step_from_any_float32_state():
    rng = np.random.default_rng(0)
    n = 20_000
    states = np.stack([rng.uniform(-1.25, 0.65, n), rng.uniform(-0.08, 0.08, n)], axis=-1).astype(np.float32)
    actions = rng.uniform(-1.5, 1.5, size=(n, 1)).astype(np.float32)
    actions[:500] = 1.0
    actions[500:1000] = -1.0
    states[1000:1500, 0] = -1.2  # at the left wall
    next_states = mc.dynamics(states.astype(np.float64), actions)
    original = gym.make("MountainCarContinuous-v0").unwrapped
    original.reset(seed=0)
    for i in range(n):
        original.state = states[i].copy()
        original.step(actions[i])
        assert np.array_equal(next_states[i], original.state), i


def test_pure_functions_agree_with_step_on_a_grid():
    x, v = np.meshgrid(np.linspace(-1.2, 0.6, 37), np.linspace(-0.07, 0.07, 15), indexing="ij")
    states = np.stack([x, v], axis=-1).astype(np.float32).astype(np.float64)  # (37, 15, 2) on the f32 grid
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1.3, 1.3, size=(37, 15, 1)).astype(np.float32)
    next_states = mc.dynamics(states, actions)
    rewards = mc.reward(states, actions, ctrl_cost_weight=0.1)
    goals = mc.goal(next_states)
    assert next_states.shape == (37, 15, 2) and rewards.shape == goals.shape == (37, 15)
    assert next_states.dtype == rewards.dtype == np.float64
    assert goals.any() and not goals.all()
    env = mc.SparseMountainCarEnv(ctrl_cost_weight=0.1)
    env.reset(seed=0)
    for i, j in np.ndindex(37, 15):
        env.state = states[i, j].copy()
        obs, r, terminated, truncated, info = env.step(actions[i, j])
        assert np.array_equal(env.state, next_states[i, j])
        assert r == rewards[i, j]
        assert info["in_goal"] == goals[i, j]
        assert np.array_equal(obs, next_states[i, j].astype(np.float32))
        assert not terminated and not truncated
    flat = mc.reward(states.reshape(-1, 2), actions.reshape(-1, 1), ctrl_cost_weight=0.1)
    assert np.array_equal(flat, rewards.reshape(-1))


def test_reward_counts_every_step_past_the_goal_without_terminating():
    env = mc.SparseMountainCarEnv()
    env.reset(seed=0)
    env.state = np.array([F32(0.44), F32(0.02)], dtype=np.float64)
    _, r, terminated, _, info = env.step(np.array([2.0], dtype=np.float32))  # clipped to 1
    assert info["in_goal"] and not terminated and env.state[0] >= 0.45
    assert r == 1.0 - 0.01 * 1.0
    # Past the goal but rolling back: still rewarded while x >= 0.45.
    env.state = np.array([F32(0.5), F32(-0.03)], dtype=np.float64)
    _, r, terminated, _, info = env.step(np.array([-0.5], dtype=np.float32))
    assert info["in_goal"] and not terminated and r == 1.0 - 0.01 * 0.25
    env.state = np.array([F32(0.46), F32(-0.05)], dtype=np.float64)
    _, r, _, _, info = env.step(np.array([0.0], dtype=np.float32))
    assert not info["in_goal"] and r == 0.0
    assert mc.goal(np.array([0.45, -0.07])) and not mc.goal(np.array([np.nextafter(0.45, 0), 0.07]))


def test_random_forces_never_reach_the_goal():
    """Sparsity: 100 episodes (20,000 steps) of uniform random forces from rest, none in the goal.

    Measured with the pure dynamics over 2,000,000 random steps: no goal step; the car never got
    further right than x = -0.105.
    """
    env = gym.make(ID)
    env.action_space.seed(0)
    env.reset(seed=0)
    goal_steps = steps = 0
    furthest = -np.inf
    for _ in range(100):
        truncated = False
        while not truncated:
            _, _, _, truncated, info = env.step(env.action_space.sample())
            goal_steps += info["in_goal"]
            steps += 1
            furthest = max(furthest, env.unwrapped.state[0])
        env.reset()
    assert steps == 20_000
    assert goal_steps == 0
    assert furthest < 0.2
    # ...while pumping reaches it well within one 200-step episode, and stays rewarded.
    env.reset()
    found = [env.step(pump(env.unwrapped.state))[4]["in_goal"] for _ in range(mc.EPISODE_STEPS)]
    assert found.index(True) < 150 and sum(found) > 50


def test_project_observation_maps_perturbed_states_onto_states_of_the_env():
    env = gym.make(ID).unwrapped
    low, high = env.observation_space.low.astype(np.float64), env.observation_space.high.astype(np.float64)
    rng = np.random.default_rng(0)
    valid = np.stack([rng.uniform(low[0], high[0], 50), rng.uniform(low[1], high[1], 50)], axis=-1)
    np.testing.assert_array_equal(mc.project_observation(valid), valid)
    wild = np.array([[-1.5, -0.1], [-1.5, 0.03], [0.9, 0.2], [-0.5, -0.5], [0.7, -0.01], [-1.2, -0.01]])
    expected = np.array([[low[0], 0.0], [low[0], 0.03], high, [-0.5, low[1]], [high[0], -0.01], [-1.2, 0.0]])
    np.testing.assert_array_equal(mc.project_observation(wild), expected)
    assert mc.project_observation(np.zeros((3, 4, 2))).shape == (3, 4, 2)
    with pytest.raises(ValueError, match=r"shape \(\.\.\., 2\)"):
        mc.project_observation(np.zeros((4, 3)))
    # in the Box, and never at the left wall moving left (the dynamics zero that velocity)
    for state in mc.project_observation(rng.uniform([-2, -0.2], [1, 0.2], (200, 2))):
        assert env.observation_space.contains(state.astype(np.float32))
        assert not (state[0] <= low[0] and state[1] < 0)
