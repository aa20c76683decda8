"""Bad input to Config, to `DOVE` and to the envs and their functions raises ValueError naming what was
wrong; never a silent number.

Each case here once returned a number or failed deep inside NumPy (an audit of the package's inputs).
"""

from __future__ import annotations

import dataclasses

import dove_envs
import gymnasium as gym
import numpy as np
import pytest
from dove_envs import hopper, sparse_mountain_car, sparse_pendulum
from gymnasium import spaces

from dove_ref.agent import DOVE
from dove_ref.checks import DivergenceError
from dove_ref.config import Config
from tests.small_nets import SMALL


@pytest.mark.parametrize(
    ("overrides", "match"),
    [
        ({"beta": "2"}, r"Config.beta: expected a number, got '2'"),
        ({"gamma": None}, r"Config.gamma: expected a number, got None"),
        ({"beta": True}, r"Config.beta: expected a number, got True"),
        ({"model_lr": False}, r"Config.model_lr: expected a number"),
        ({"beta": float("inf")}, r"Config.beta: expected a finite beta >= 0"),
        ({"beta": 10**400}, r"Config.beta: expected a number within float64's range, got an integer of 1329 bits"),
        ({"perturb_cap": -(10**400)}, r"Config.perturb_cap: expected a number within float64's range"),
        ({"model_activation": ["tanh"]}, r"Config.model_activation: expected one of"),
    ],
)
def test_config_rejects_what_is_not_a_number_with_a_value_error(overrides, match):
    with pytest.raises(ValueError, match=match):
        Config(**overrides)


def test_config_takes_numpy_scalars_as_python_numbers():
    cfg = Config(M=np.int64(3), seed=np.int64(2), model_lr=np.float32(1e-3))
    assert (type(cfg.M), type(cfg.seed), type(cfg.model_lr)) == (int, int, float)
    assert cfg.model_lr == float(np.float32(1e-3))


def test_agent_rejects_an_integer_action_box_and_an_env_with_other_bounds():
    obs = spaces.Box(-1.0, 1.0, (3,))
    with pytest.raises(ValueError, match="action_space: expected a floating-point Box, got dtype int64"):
        DOVE(obs, spaces.Box(-2, 2, (1,), np.int64), SMALL)
    env = gym.make("dove_envs/SparsePendulum-v0")
    agent = DOVE(env.observation_space, spaces.Box(-0.1, 0.1, (1,), np.float32), SMALL)
    with pytest.raises(ValueError, match=r"env action_space: expected the agent's bounds \[-0.1\]..\[0.1\]"):
        agent.train(env, 1)
    agent = DOVE(env.observation_space, spaces.Box(-2.0, 1.0, (1,), np.float32), SMALL)  # the env's low, not high
    with pytest.raises(ValueError, match=r"env action_space: expected the agent's bounds \[-2.\]..\[1.\]"):
        agent.train(env, 1)


def test_agent_misuse_gets_a_clear_error():
    env = gym.make("dove_envs/SparsePendulum-v0")
    with pytest.raises(ValueError, match="project_states: expected None or a function"):
        DOVE(env.observation_space, env.action_space, SMALL, project_states="x")
    agent = DOVE(env.observation_space, env.action_space, SMALL)
    with pytest.raises(ValueError, match="improve: memory is empty; collect an episode first"):
        agent.improve()
    with pytest.raises(ValueError, match="train episodes: expected an integer >= 0, got -1"):
        agent.train(env, -1)
    with pytest.raises(ValueError, match="info_keys to be a tuple of str, got 'in_goal'"):
        agent.train(env, 1, info_keys="in_goal")


@pytest.mark.filterwarnings("ignore:overflow encountered")
def test_overflowing_ucb_targets_stop_the_run_as_a_divergence():
    env = gym.make("dove_envs/SparsePendulum-v0")
    agent = DOVE(env.observation_space, env.action_space, dataclasses.replace(SMALL, value_init_scale=1e300))
    with pytest.raises(DivergenceError, match="UCB target"):
        agent.train(env, 1)


@pytest.mark.parametrize(
    ("call", "match"),
    [
        (lambda: dove_envs.pendulum_reward(np.array([np.nan, 0.0]), np.zeros(1)), "expected finite values"),
        (lambda: dove_envs.mountain_car_dynamics(np.array([-0.5, 0.0]), np.array([np.nan])), "action: expected finite"),
        (lambda: sparse_pendulum.project_observation(np.array([np.nan, 0.0, 0.0])), "expected finite values"),
        (lambda: sparse_pendulum.project_observation(np.zeros(4)), r"expected shape \(\.\.\., 3\), got \(4,\)"),
        (lambda: sparse_mountain_car.project_observation(np.array([np.nan, 0.0])), "expected finite values"),
        (lambda: dove_envs.pendulum_dynamics(np.array([0.1, 0.2, 99.0]), np.zeros(1)), r"state .*\(\.\.\., 2\)"),
        (lambda: dove_envs.pendulum_dynamics(np.zeros(2), np.array([1.0, -1.0])), r"action: expected shape"),
        (lambda: dove_envs.pendulum_dynamics(np.zeros(2), 0.5), r"action: expected shape \(\.\.\., 1\), got \(\)"),
        (lambda: hopper.HopperEnv(terminate_when_unhealthy="False"), "terminate_when_unhealthy must be True or False"),
        (lambda: hopper.HopperEnv(ctrl_cost_weight=True), "ctrl_cost_weight must be a finite number >= 0"),
        (lambda: hopper.HopperEnv(height_cost_weight=-3.0), "height_cost_weight must be a finite number >= 0"),
        (lambda: hopper.HopperEnv(alive_bonus=np.nan), "alive_bonus must be a finite number >= 0"),
        (lambda: hopper.HopperEnv(target_height=np.inf), "target_height must be a finite number, got inf"),
        (lambda: hopper.HopperEnv(target_height="1.3m"), "target_height must be a finite number, got '1.3m'"),
        (lambda: sparse_pendulum.SparsePendulumEnv().reset(options={"randomize": "no"}), "must be True or False"),
        (lambda: sparse_mountain_car.SparseMountainCarEnv().reset(options={"randomize": 1}), "must be True or False"),
        # the goal and observation functions take states (..., 2), not observations
        (lambda: dove_envs.pendulum_goal(np.array([1.0, 0.0, 0.0])), r"pendulum goal: .* \(\.\.\., 2\), got \(3,\)"),
        (lambda: dove_envs.pendulum_goal(np.array([np.nan, 0.0])), "pendulum goal: .* expected finite values"),
        (lambda: dove_envs.pendulum_observation(np.zeros(3)), r"pendulum observation: .* \(\.\.\., 2\), got \(3,\)"),
        (lambda: dove_envs.mountain_car_goal(np.array([0.5])), r"mountain car goal: .* \(\.\.\., 2\), got \(1,\)"),
        (lambda: dove_envs.mountain_car_goal(np.array([np.nan, 0.0])), "mountain car goal: .* expected finite values"),
        (lambda: dove_envs.mountain_car_goal("far"), r"mountain car goal: .* expected a numeric array"),
        # integers beyond float64's range: a ValueError, not NumPy's OverflowError
        (lambda: dove_envs.mountain_car_dynamics(np.array([10**400, 0]), np.zeros(1)), "expected a numeric array"),
        (lambda: sparse_pendulum.SparsePendulumEnv().step(10**400), "expected a numeric action"),
        (lambda: sparse_pendulum.SparsePendulumEnv(ctrl_cost_weight=10**400), "must be a finite number >= 0"),
        # strings, bools and complex numbers, which NumPy would turn into numbers
        (lambda: sparse_pendulum.SparsePendulumEnv().step("1.5"), "expected a numeric action"),
        (lambda: sparse_pendulum.SparsePendulumEnv().step(True), "expected a numeric action"),
        (lambda: sparse_pendulum.SparsePendulumEnv().step(np.array([1 + 1j])), "expected a numeric action"),
        (lambda: sparse_pendulum.SparsePendulumEnv().step(np.array([True])), "expected a numeric action"),
        (lambda: dove_envs.mountain_car_goal(np.array([[True, False]])), "expected a numeric array"),
        (lambda: dove_envs.pendulum_dynamics([["3.0", "0"]], [["1.5"]]), "state .*expected a numeric array"),
        # ... also inside a list, where NumPy makes a bool an int, or in an object array
        (lambda: hopper.HopperEnv().step([True, 0, 0]), r"expected a numeric action .*bool True is not a real"),
        (lambda: sparse_pendulum.SparsePendulumEnv().step(np.array(["1.5"], dtype=object)), "str '1.5' is not a"),
        (lambda: dove_envs.pendulum_dynamics([[np.pi, True]], [[0.0]]), "state .*bool True is not a real number"),
        (lambda: dove_envs.mountain_car_goal(np.array([[0.5 + 5j, 0]])), "expected a numeric array"),
        (lambda: hopper.HopperEnv(healthy_z_range="12"), r"healthy_z_range must be a pair \(low, high\), got '12'"),
        (lambda: hopper.HopperEnv(healthy_z_range={0.5: 1, 2.0: 2}), "healthy_z_range must be a pair"),
        (lambda: hopper.HopperEnv(healthy_z_range=("0.5", 2)), "healthy_z_range must be a pair"),
        (lambda: hopper.HopperEnv(healthy_z_range=(0.5, 0.5)), r"healthy_z_range must be a pair .* with low < high"),
        (lambda: sparse_pendulum.SparsePendulumEnv(ctrl_cost_weight="0.5"), "must be a finite number >= 0, got '0.5'"),
        # the pure reward functions check their weight as the constructors do
        (lambda: dove_envs.pendulum_reward(np.zeros(2), np.zeros(1), np.nan), "pendulum reward: ctrl_cost_weight"),
        (lambda: dove_envs.pendulum_reward(np.zeros(2), np.zeros(1), -5.0), "pendulum reward: ctrl_cost_weight"),
        (lambda: dove_envs.mountain_car_reward(np.zeros(2), np.zeros(1), None), "mountain car reward: ctrl_cost"),
        # reset options of mixed key types are named, not compared
        (lambda: sparse_pendulum.SparsePendulumEnv().reset(options={1: True, "x": 2}), r"option\(s\) \['x', 1\]"),
        (lambda: hopper.HopperEnv().reset(options={1: True, "x": 2}), r"unknown reset option\(s\) \['x', 1\]"),
    ],
)
def test_env_functions_and_arguments_reject_what_would_give_a_wrong_number(call, match):
    with pytest.raises(ValueError, match=match):
        call()


@pytest.mark.filterwarnings("ignore:overflow encountered", "ignore:invalid value encountered")  # the NaN to stop at
@pytest.mark.parametrize(("make", "reset_only"), [
    (lambda: hopper.HopperEnv(gear=1e300), False),
    (lambda: hopper.HopperEnv(reset_noise_scale=1e300), True),
    (lambda: hopper.HopperEnv(height_cost_weight=1.0, target_height=1e300), False),
    (lambda: sparse_pendulum.SparsePendulumEnv(ctrl_cost_weight=1e308), False),  # 1e308 * 2^2
])
def test_extreme_env_arguments_stop_at_the_first_non_finite_number(make, reset_only):
    """Finite but extreme arguments pass the constructors' checks; the first NaN or inf they cause raises."""
    env = make()
    with pytest.raises(ValueError, match="gave a non-finite observation or reward"):
        env.reset(seed=0)
        assert not reset_only, "the reset should have raised"
        env.step(env.action_space.high)
