"""Tests shared by the three environments: registration, Gymnasium's env checker, rendering, observations, argument
errors and docs. What their frames draw is in test_env_frames.py; the task planes, in test_maps.py."""

from __future__ import annotations

import importlib
import warnings

import dove_envs
import gymnasium as gym
import numpy as np
import pytest
from dove_envs import hopper, hopper_body, sparse_mountain_car, sparse_pendulum
from gymnasium.utils.env_checker import check_env

EPISODE_STEPS = {
    "dove_envs/SparsePendulum-v0": 200,
    "dove_envs/SparseMountainCar-v0": 200,
    "dove_envs/Hopper-v0": 1000,
}
ACTION_SHAPES = {
    "dove_envs/SparsePendulum-v0": (1,),
    "dove_envs/SparseMountainCar-v0": (1,),
    "dove_envs/Hopper-v0": (3,),
}
ENV_NAMES = {
    "dove_envs/SparsePendulum-v0": "SparsePendulum",
    "dove_envs/SparseMountainCar-v0": "SparseMountainCar",
    "dove_envs/Hopper-v0": "Hopper",
}
# The only warnings check_env may raise (it warns about non-normalised action boxes and infinite bounds).
ALLOWED_WARNINGS = {
    "dove_envs/SparsePendulum-v0": ["symmetric and normalized space"],
    "dove_envs/SparseMountainCar-v0": [],
    "dove_envs/Hopper-v0": ["minimum value is -infinity", "maximum value is infinity"],
}
IDS = list(EPISODE_STEPS)


def test_every_env_is_registered_with_its_episode_length():
    assert set(dove_envs.ENV_IDS) == set(IDS)
    for env_id, steps in EPISODE_STEPS.items():
        assert gym.spec(env_id).max_episode_steps == steps
        env = gym.make(env_id)
        assert env.spec.max_episode_steps == steps


@pytest.mark.parametrize("env_id", ["dove_envs/SparsePendulum-v0", "dove_envs/SparseMountainCar-v0"])
def test_truncation_happens_exactly_at_max_episode_steps(env_id):
    env = gym.make(env_id)
    env.reset(seed=0)
    for t in range(1, EPISODE_STEPS[env_id] + 1):
        _, _, terminated, truncated, _ = env.step(env.action_space.sample())
        assert not terminated
        assert truncated == (t == EPISODE_STEPS[env_id])


def test_registration_is_idempotent():
    before = {env_id: gym.spec(env_id) for env_id in IDS}
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        importlib.reload(dove_envs)
        dove_envs.register_envs()
        importlib.import_module("dove_envs")
    for env_id in IDS:
        assert gym.spec(env_id) == before[env_id]
    gym.make("dove_envs/SparsePendulum-v0").reset(seed=0)


def test_exports():
    for name in dove_envs.__all__:
        assert hasattr(dove_envs, name), name
    assert dove_envs.SparsePendulumEnv is sparse_pendulum.SparsePendulumEnv
    assert dove_envs.pendulum_reward is sparse_pendulum.reward
    assert dove_envs.mountain_car_dynamics is sparse_mountain_car.dynamics
    assert dove_envs.HopperEnv is hopper.HopperEnv


@pytest.mark.parametrize("render_mode", [None, "rgb_array"])
@pytest.mark.parametrize("env_id", IDS)
def test_check_env_passes_with_only_the_expected_warnings(env_id, render_mode):
    env = gym.make(env_id, render_mode=render_mode)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped)
    unexpected = [
        str(w.message) for w in caught if not any(a in str(w.message) for a in ALLOWED_WARNINGS[env_id])
    ]
    assert unexpected == []


@pytest.mark.parametrize("env_id", IDS)
def test_render_returns_fresh_frames_of_the_current_state(env_id):
    env = gym.make(env_id, render_mode="rgb_array")
    env.reset(seed=0)
    first = env.render()
    assert first.dtype == np.uint8 and first.ndim == 3 and first.shape[2] == 3
    assert len(np.unique(first.reshape(-1, 3), axis=0)) > 2  # something is drawn
    action = np.ones(ACTION_SHAPES[env_id], dtype=np.float32)
    for _ in range(30):
        env.step(action)
    assert not np.array_equal(env.render(), first)
    no_render = gym.make(env_id)
    no_render.reset(seed=0)
    with pytest.warns(UserWarning, match=f'without specifying any render mode.*gym.make\\("{env_id}", '
                                         'render_mode="rgb_array"\\)'):
        assert no_render.render() is None


@pytest.mark.parametrize("env_id", IDS)
def test_observations_are_new_float32_arrays_inside_the_space(env_id):
    env = gym.make(env_id).unwrapped
    obs0, _ = env.reset(seed=0)
    obs1, *_ = env.step(env.action_space.sample())
    obs2, *_ = env.step(env.action_space.sample())
    for obs in (obs0, obs1, obs2):
        assert obs.dtype == np.float32 and obs in env.observation_space
    assert not np.shares_memory(obs1, obs2) and not np.shares_memory(obs0, obs1)


BAD_ACTIONS = {
    "wrong size": lambda shape: np.zeros(shape[0] + 1),
    "empty": lambda shape: np.zeros(0),
    "too many dims": lambda shape: np.zeros((2, shape[0])),
    "nan": lambda shape: np.full(shape, np.nan),
    "inf": lambda shape: np.full(shape, np.inf),
    "-inf": lambda shape: np.full(shape, -np.inf),
    "string": lambda shape: "left",
    "None": lambda shape: None,
}


@pytest.mark.parametrize("kind", list(BAD_ACTIONS))
@pytest.mark.parametrize("env_id", IDS)
def test_bad_actions_raise_a_clear_value_error(env_id, kind):
    env = gym.make(env_id)
    env.reset(seed=0)
    shape = ACTION_SHAPES[env_id]
    with pytest.raises(ValueError) as err:
        env.step(BAD_ACTIONS[kind](shape))
    message = str(err.value)
    assert ENV_NAMES[env_id] in message and str(shape) in message
    if kind in ("wrong size", "empty", "too many dims"):
        assert str(np.shape(BAD_ACTIONS[kind](shape))) in message


@pytest.mark.parametrize("env_id", IDS)
def test_finite_actions_beyond_float32_are_clipped_to_its_range_without_a_warning(env_id):
    """A finite 1e300 is the box's bound, as a float32 max would be: clipped before the cast, which would overflow
    to inf with a RuntimeWarning (an error under -W error)."""
    env, reference = gym.make(env_id), gym.make(env_id)
    env.reset(seed=0)
    reference.reset(seed=0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        obs = env.step(np.full(ACTION_SHAPES[env_id], 1e300))[0]
    assert np.array_equal(obs, reference.step(reference.action_space.high)[0])


@pytest.mark.parametrize("env_id", ["dove_envs/SparsePendulum-v0", "dove_envs/SparseMountainCar-v0"])
def test_one_dim_actions_accept_scalars_and_any_shape_with_one_element(env_id):
    states = []
    for action in (0.5, np.float32(0.5), np.array(0.5), [[0.5]], np.array([0.5], dtype=np.float64)):
        env = gym.make(env_id).unwrapped
        env.reset(seed=0)
        env.step(action)
        states.append(env.state.copy())
    for state in states[1:]:
        assert np.array_equal(state, states[0])


@pytest.mark.parametrize(
    ("cls", "kwargs"),
    [
        (sparse_pendulum.SparsePendulumEnv, {"ctrl_cost_weight": -0.1}),
        (sparse_pendulum.SparsePendulumEnv, {"ctrl_cost_weight": float("nan")}),
        (sparse_pendulum.SparsePendulumEnv, {"ctrl_cost_weight": float("inf")}),
        (sparse_pendulum.SparsePendulumEnv, {"ctrl_cost_weight": "big"}),
        (sparse_pendulum.SparsePendulumEnv, {"render_mode": "human"}),
        (sparse_mountain_car.SparseMountainCarEnv, {"ctrl_cost_weight": -1e-9}),
        (sparse_mountain_car.SparseMountainCarEnv, {"ctrl_cost_weight": float("-inf")}),
        (sparse_mountain_car.SparseMountainCarEnv, {"render_mode": "rgb"}),
        (hopper.HopperEnv, {"gear": 0.0}),
        (hopper.HopperEnv, {"gear": -50.0}),
        (hopper.HopperEnv, {"gear": float("nan")}),
        (hopper.HopperEnv, {"ctrl_cost_weight": -1.0}),
        (hopper.HopperEnv, {"healthy_reward": float("inf")}),
        (hopper.HopperEnv, {"forward_reward_weight": float("nan")}),
        (hopper.HopperEnv, {"reset_noise_scale": -1e-3}),
        (hopper.HopperEnv, {"healthy_z_range": (1.0, 0.5)}),
        (hopper.HopperEnv, {"healthy_angle_range": (0.2,)}),
        (hopper.HopperEnv, {"healthy_state_range": (float("nan"), 1.0)}),
        (hopper.HopperEnv, {"render_mode": "human"}),
    ],
)
def test_bad_constructor_arguments_raise_value_error(cls, kwargs):
    with pytest.raises(ValueError, match=next(iter(kwargs))):
        cls(**kwargs)


@pytest.mark.parametrize(
    ("env_id", "options"),
    [
        ("dove_envs/SparsePendulum-v0", {"x_init": 1.0}),
        ("dove_envs/SparseMountainCar-v0", {"low": -0.5}),
        ("dove_envs/Hopper-v0", {"randomize": True}),
        ("dove_envs/SparsePendulum-v0", ["randomize"]),
    ],
)
def test_unknown_reset_options_raise_value_error(env_id, options):
    match = r"unknown reset option\(s\) \[|reset options must be a dict or None, got list"
    with pytest.raises(ValueError, match=match):
        gym.make(env_id).unwrapped.reset(seed=0, options=options)


SECTIONS = ["## Description", "## Action Space", "## Observation Space", "## Rewards", "## Starting State",
            "## Episode End", "## Arguments"]


@pytest.mark.parametrize(
    "cls", [sparse_pendulum.SparsePendulumEnv, sparse_mountain_car.SparseMountainCarEnv, hopper.HopperEnv]
)
def test_docstrings_have_gymnasium_sections(cls):
    doc = cls.__doc__
    positions = [doc.index(section) for section in SECTIONS]
    assert positions == sorted(positions)


def _space_str(box: gym.spaces.Box) -> str:
    fmt = "{:g}".format
    low = fmt(box.low[0]) if np.all(box.low == box.low[0]) else "[" + ", ".join(map(fmt, box.low)) + "]"
    high = fmt(box.high[0]) if np.all(box.high == box.high[0]) else "[" + ", ".join(map(fmt, box.high)) + "]"
    return f"Box({low}, {high}, {box.shape}, {box.dtype})"


def test_docstring_numbers_agree_with_the_code():
    pend, car, hop = (
        sparse_pendulum.SparsePendulumEnv(), sparse_mountain_car.SparseMountainCarEnv(), hopper.HopperEnv()
    )
    doc = pend.__doc__.replace("-2.0, 2.0", "-2, 2")
    assert _space_str(pend.action_space) in doc
    assert _space_str(pend.observation_space) in doc
    assert "truncated after 200 steps" in doc and sparse_pendulum.EPISODE_STEPS == 200
    assert "<= 15 deg" in doc and sparse_pendulum.GOAL_ANGLE == np.deg2rad(15.0)
    assert "`ctrl_cost_weight` | 0.001" in doc and pend.ctrl_cost_weight == 0.001
    assert "theta = pi, theta_dot = 0" in doc and np.array_equal(
        pend.reset()[0], np.array([-1.0, np.sin(np.pi), 0.0], dtype=np.float32)
    )
    assert "theta ~ U(-pi, pi), theta_dot ~ U(-1, 1)" in doc

    doc = car.__doc__.replace("-1.0, 1.0", "-1, 1")
    assert _space_str(car.action_space) in doc
    assert _space_str(car.observation_space) in doc
    assert "truncated after 200 steps" in doc and sparse_mountain_car.EPISODE_STEPS == 200
    assert "x_{t+1} >= 0.45" in doc and sparse_mountain_car.GOAL_POSITION == 0.45
    assert "`ctrl_cost_weight` | 0.01 " in doc and car.ctrl_cost_weight == 0.01
    assert "x ~ U(-0.6, -0.4)" in doc

    doc = hop.__doc__
    assert _space_str(hop.action_space) in doc
    assert hop.observation_space.shape == (11,) and "(11,), float32" in doc
    assert np.all(hop.observation_space.high[5:] == 10.0) and "clipped to +-10" in doc
    assert "truncated after 1000 steps" in doc and hopper.EPISODE_STEPS == 1000
    assert "The default gear is 50" in doc and hop.gear == 50.0
    assert "2 ms steps x 4" in doc and hopper_body.DT_PHYSICS == 0.002 and hopper_body.FRAME_SKIP == 4
    assert "20 solver iterations" in doc and hopper_body.ITERATIONS == 20
    assert "(0.7, inf)" in doc and hop.healthy_z_range == (0.7, float("inf"))
    assert "(-0.2, 0.2)" in doc and hop.healthy_angle_range == (-0.2, 0.2)
    assert "(-100, 100)" in doc and hop.healthy_state_range == (-100.0, 100.0)
    assert "(default False)" in doc and hop.terminate_when_unhealthy is False
    masses = [hopper_body.capsule_mass_inertia(half, r)[0] for _, half, r, _, _ in hopper_body.LINKS.values()]
    assert "torso 3.665, thigh 4.058, leg 2.781, foot 5.316 kg" in doc
    np.testing.assert_allclose(masses, [3.665, 4.058, 2.781, 5.316], atol=6e-4)
