"""`DOVE`'s initial conditions: perturbed states of memory, clipped to the observation box or projected, with
the perturbation's floor and cap in units of the observation scale, and the record of those on a bound."""

from __future__ import annotations

import copy
import dataclasses

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces

from dove_ref import DOVE
from dove_ref.memory import initial_states
from tests.agent_envs import Drift, pendulum
from tests.builders import TINY_AGENT as TINY


def test_float32_max_observation_bounds_do_not_blow_up_the_initial_conditions():
    """Many gymnasium envs write an unbounded dimension as +-np.finfo(np.float32).max (CartPole's
    velocities, for one). Such a bound must count as unbounded: with it taken as a finite half-range of
    3.4e38, perturb_floor * scale = 1.7e37, and the initial conditions drawn around ordinary O(1) states
    of memory land at ~1e37, where every rollout overflows."""
    big = np.finfo(np.float32).max
    obs_space = spaces.Box(np.array([-1.0, -big], np.float32), np.array([1.0, big], np.float32))
    agent = DOVE(obs_space, spaces.Box(-1.0, 1.0, (1,), np.float32), TINY)
    rng = np.random.default_rng(0)
    states = rng.uniform(-1.0, 1.0, (20, 2))
    agent.memory = agent.memory.add(states, rng.uniform(-1, 1, (20, 1)), states, rng.standard_normal(20))
    s0 = initial_states(agent.memory, agent.start_rng, 64, agent.config.perturb_scale, agent.start_floor)
    assert np.abs(s0).max() < 100.0, f"initial conditions reach {np.abs(s0).max():.3g}"


def test_initial_conditions_stay_in_the_observation_box_and_are_projected():
    """Perturbed initial conditions are clipped to the bounded observation dimensions, or mapped by
    `project_states` when given: for the pendulum onto the unit circle that every real observation lies
    on (unprojected, perturb_scale = 2 puts most of them off it, where the models never get data)."""
    from dove_envs.sparse_pendulum import project_observation

    env = gym.make("dove_envs/SparsePendulum-v0")
    cfg = dataclasses.replace(TINY, perturb_scale=2.0)
    rng = np.random.default_rng(0)
    th, thdot = rng.uniform(-np.pi, np.pi, 50), rng.uniform(-7.9, 7.9, 50)
    states = np.stack([np.cos(th), np.sin(th), thdot], axis=1)
    for project in (None, project_observation):
        agent = DOVE(env.observation_space, env.action_space, cfg, project_states=project)
        agent.memory = agent.memory.add(states, rng.uniform(-2, 2, (50, 1)), states, np.zeros(50))
        s0 = agent.initial_states()
        assert s0.shape == (cfg.batch_size, 3)
        assert np.all(np.abs(s0[:, :2]) <= 1.0)
        if project is None:  # the Box bounds thdot to +-8; the pendulum's projection leaves it alone
            assert np.all(np.abs(s0[:, 2]) <= 8.0)
        radius = np.hypot(s0[:, 0], s0[:, 1])
        if project is None:
            assert np.abs(radius - 1.0).max() > 0.1  # the test can see an unprojected batch
        else:
            np.testing.assert_allclose(radius, 1.0, rtol=0, atol=1e-15)


def test_the_record_shows_how_many_initial_conditions_sit_on_the_observation_box():
    """s0_at_bounds: 0 for unperturbed states inside the Box, 1 when the perturbation dwarfs the Box
    (the clip then puts every initial condition on a bound)."""
    env = Drift()
    rng = np.random.default_rng(0)
    states = rng.uniform(-5.0, 5.0, (50, 2))
    for scale, expected in ((0.0, 0.0), (1e6, 1.0)):
        agent = DOVE(env.observation_space, env.action_space, dataclasses.replace(TINY, perturb_scale=scale))
        agent.memory = agent.memory.add(states, rng.uniform(-1, 1, (50, 1)), states, np.zeros(50))
        assert agent.improve()["s0_at_bounds"] == expected


def test_the_config_caps_the_perturbation_and_leaves_a_share_of_each_batch_unperturbed():
    """Config.perturb_cap in units of the observation scale (Drift's Box: half-range 10), and
    Config.unperturbed_fraction of batch_size = 8 rows, rounded to the nearest (0.35: 2.8 -> 3 rows)."""
    env = Drift()
    rng = np.random.default_rng(0)
    states = rng.uniform(-5.0, 5.0, (50, 2))
    cfg = dataclasses.replace(TINY, perturb_scale=100.0, perturb_cap=1e-3, unperturbed_fraction=0.35)
    agent = DOVE(env.observation_space, env.action_space, cfg)
    agent.memory = agent.memory.add(states, rng.uniform(-1, 1, (50, 1)), states, np.zeros(50))
    draws = copy.deepcopy(agent.start_rng)  # the draws initial_states will make: rows of memory, then the noise
    s0 = agent.initial_states()
    distance = np.abs(s0[:, None, :] - states[None]).max(axis=2)  # (8, 50): to every memory state
    nearest = distance.min(axis=1)
    assert np.all(nearest[:3] == 0.0) and np.all(nearest[3:] > 0.0)
    rows, noise = draws.integers(50, size=8), draws.standard_normal((8, 2))
    noise[:3] = 0.0
    # perturb_scale 100 x the memory's std is far above the cap: std = 1e-3 x the observation scale 10, not 1e-3
    np.testing.assert_array_equal(s0, states[rows] + 1e-3 * np.full(2, 10.0) * noise)


def test_a_projection_of_the_wrong_shape_is_rejected():
    env = pendulum()
    agent = DOVE(env.observation_space, env.action_space, TINY, project_states=lambda s0: s0[:, :2])
    agent.memory = agent.memory.add(np.zeros((3, 3)), np.zeros((3, 1)), np.zeros((3, 3)), np.zeros(3))
    with pytest.raises(ValueError, match=r"project_states\(s0\): expected shape \(8, 3\)"):
        agent.initial_states()


def test_the_perturbation_floor_is_in_units_of_the_observation_scale():
    env = Drift()  # half-range 10
    cfg = dataclasses.replace(TINY, perturb_scale=2.0, perturb_floor=0.05)
    agent = DOVE(env.observation_space, env.action_space, cfg)
    state, k = np.array([1.0, -2.0]), 5
    agent.memory = agent.memory.add(np.tile(state, (k, 1)), np.zeros((k, 1)), np.tile(state, (k, 1)), np.zeros(k))
    draws = copy.deepcopy(agent.start_rng)
    s0 = agent.initial_states()
    draws.integers(k, size=cfg.batch_size)
    noise = draws.standard_normal((cfg.batch_size, 2))
    np.testing.assert_allclose(s0, state + 2.0 * 0.05 * 10.0 * noise, rtol=1e-15)  # std(D) = 0: the floor


def test_a_projection_is_applied_to_the_unclipped_draws():
    """A task's projection replaces the clip to the Box: the pendulum's perturbed thdot may lie beyond +-8."""
    from dove_envs.sparse_pendulum import project_observation

    env = gym.make("dove_envs/SparsePendulum-v0")
    cfg = dataclasses.replace(TINY, perturb_scale=2.0, batch_size=64)
    agent = DOVE(env.observation_space, env.action_space, cfg, project_states=project_observation)
    rng = np.random.default_rng(0)
    th, thdot = rng.uniform(-np.pi, np.pi, 50), rng.uniform(-7.9, 7.9, 50)
    states = np.stack([np.cos(th), np.sin(th), thdot], axis=1)
    agent.memory = agent.memory.add(states, np.zeros((50, 1)), states, np.zeros(50))
    draws = copy.deepcopy(agent.start_rng)
    s0 = agent.initial_states()
    raw = initial_states(agent.memory, draws, cfg.batch_size, cfg.perturb_scale, agent.start_floor)
    np.testing.assert_array_equal(s0, project_observation(raw))
    assert np.abs(s0[:, 2]).max() > 8.0


def test_s0_at_bounds_counts_a_state_with_one_coordinate_on_a_bound():
    env = Drift()  # Box +-10; floor 0.05 x 10, x 2: noise std 1 in each coordinate
    agent = DOVE(env.observation_space, env.action_space, dataclasses.replace(TINY, batch_size=64))
    k, state = 5, np.array([9.999, 0.0])  # x next to its bound, y far from both
    agent.memory = agent.memory.add(np.tile(state, (k, 1)), np.zeros((k, 1)), np.tile(state, (k, 1)), np.zeros(k))
    at_bounds = agent.improve()["s0_at_bounds"]
    assert 0.3 < at_bounds < 0.7  # about half the draws push x past 10; y never reaches +-10
