"""Bad input to the public functions raises ValueError naming what was wrong; never a silent number.

Each case here once returned a number or failed deep inside NumPy (an audit of the package's inputs).
"""

from __future__ import annotations

import dataclasses
import warnings

import dove_envs
import gymnasium as gym
import numpy as np
import pytest
from dove_envs import hopper, sparse_mountain_car, sparse_pendulum
from gymnasium import spaces

from dove_ref import adam, blocks, ensemble, memory, mlp, normalizer, oracle, rollout, value
from dove_ref.agent import DOVE
from dove_ref.checks import DivergenceError, as_f64
from dove_ref.config import Config
from dove_ref.networks import init_model, init_policy, init_value, squash_penalty

SMALL = Config(M=2, T=2, B=2, N=5, batch_size=4, model_hidden=(8,), policy_hidden=(8,), value_hidden=(8,),
               model_steps=2, model_batch_size=4)


def networks(cfg: Config = SMALL, n: int = 3, m: int = 1):
    rng = np.random.default_rng(0)
    scale = np.ones(n)
    return (init_policy(rng, scale, np.zeros(m), np.ones(m), cfg), init_model(rng, n, m, cfg),
            init_value(rng, scale, cfg))


S0 = np.random.default_rng(1).normal(size=(4, 3))
RULES = {"T": 2, "gamma": 0.9, "beta": 1.0, "eps_sigma": 1e-8}


@pytest.mark.parametrize(
    ("change", "match"),
    [
        ({"beta": -1.0}, r"beta \(eq. 5\): expected a number in \[0, inf\), got -1.0"),
        ({"beta": np.nan}, r"beta \(eq. 5\): expected a number in \[0, inf\), got nan"),
        ({"beta": True}, r"beta \(eq. 5\): expected a number in \[0, inf\), got True"),
        ({"gamma": 1.5}, r"gamma \(eq. 3\): expected a number in \[0, 1\)"),
        ({"gamma": 1.0}, r"gamma \(eq. 3\): expected a number in \[0, 1\), got 1.0"),  # as Config.gamma
        ({"beta": 10**400}, r"beta \(eq. 5\): expected a number in \[0, inf\)"),  # float() would overflow
        ({"T": 0}, r"rollout horizon T: expected an integer >= 1, got 0"),
        ({"T": 2.5}, r"rollout horizon T: expected an integer >= 1, got 2.5"),
        ({"eps_sigma": -1.0}, r"eps_sigma: expected a number in \(0, inf\)"),
        ({"s0": np.full((4, 3), np.nan)}, r"initial states s0: expected finite values"),
        ({"s0": np.zeros((0, 3))}, r"initial states s0: expected a batch of shape \(B, d\) with B >= 1"),
        ({"s0": np.zeros((4, 2))}, r"initial states s0: expected shape \(\*, 3\)"),
        ({"s0": S0.tolist()}, None),  # a nested list is an array like any other
    ],
)
def test_rollouts_check_their_constants_and_initial_states(change, match):
    policy, model, val = networks()
    kw = {**RULES, **change}
    s0 = kw.pop("s0", S0)
    if match is None:
        assert np.isfinite(rollout.ucb_returns(policy, model, val, s0, **kw).J)
        return
    for fn in (rollout.ucb_rollout, rollout.ucb_returns):
        with pytest.raises(ValueError, match=match):
            fn(policy, model, val, s0, **kw)


def test_rollout_backward_checks_its_cotangent():
    policy, model, val = networks()
    out, cache = rollout.ucb_rollout(policy, model, val, S0, **RULES)
    for bad, match in [(np.full(4, np.nan), "expected finite"), (np.ones(3), r"expected shape \(4,\)")]:
        with pytest.raises(ValueError, match=rf"cotangent d_ucb: {match}"):
            rollout.ucb_rollout_backward(policy, model, val, out, cache, d_ucb=bad)


def test_value_loss_and_squash_penalty_need_a_finite_nonempty_batch():
    policy, _, val = networks()
    with pytest.raises(ValueError, match="value_loss target: expected finite values"):
        value.value_loss(val, S0, np.full(4, np.nan))
    with pytest.raises(ValueError, match=r"value_loss s0: expected a batch of shape \(B, d\) with B >= 1"):
        value.value_loss(val, np.zeros((0, 3)), np.zeros(0))
    with pytest.raises(ValueError, match=r"squash_penalty s0: expected a batch"):
        squash_penalty(policy, np.zeros((0, 3)), 0.01)
    with pytest.raises(ValueError, match=r"explained_variance std_floor"):
        value.explained_variance(np.ones(4), np.ones(4), 0.0)


def test_the_oracles_loss_functions_reject_nan_in_their_arrays():
    policy, model, val = networks()
    bad_s0 = S0.copy()
    bad_s0[1, 2] = np.nan
    match = r"value_loss s0: expected finite values, found 1 NaN/inf \(first at index \(1, 2\)"
    with pytest.raises(ValueError, match=match):
        value.value_loss(val, bad_s0, np.zeros(4))
    with pytest.raises(ValueError, match="squash_penalty s0: expected finite values"):
        squash_penalty(policy, bad_s0, 0.01)
    with pytest.raises(ValueError, match="ucb_forward eta: expected finite values"):
        rollout.ucb_forward(np.array([[0.0, np.inf], [1.0, 2.0]]), 1.0, 1e-8)
    with pytest.raises(ValueError, match="explained_variance target: expected finite values"):
        value.explained_variance(np.ones(2), np.array([np.nan, 1.0]), 1.0)
    s, a, r = np.zeros((2, 4, 3)), np.zeros((2, 4, 1)), np.zeros((2, 4))
    for args, match in [((s, a, np.full_like(s, np.nan), r), "model_loss s_next: expected finite values"),
                        ((s, a, s, np.zeros((2, 3))), r"model_loss r: expected shape \(2, 4\), got \(2, 3\)"),
                        ((s[0], a, s, r), r"model_loss s: expected shape \(\*, \*, \*\)")]:
        with pytest.raises(ValueError, match=match):
            ensemble.model_loss(model, *args)


def test_an_empty_batch_passes_through_the_elementwise_blocks():
    called = []
    blocks.for_blocks(lambda *args: called.append(args), (0, 5, 3))
    blocks.for_blocks(lambda *args: called.append(args), (2, 0, 3))
    assert called == []


@pytest.mark.parametrize(
    ("grads", "kw", "match"),
    [
        ({"W": np.ones((2, 3))}, {}, r"gradient 'W' of shape \(2, 3\) does not match .* \(shape \(3,\)\)"),
        ({"V": np.ones(3)}, {}, r"gradient 'V' .* does not match a trainable parameter"),
        ({"W": np.ones(3)}, {"lr": -1.0}, r"adam lr: expected a number in \(0, inf\)"),
        ({"W": np.ones(3)}, {"lr": np.nan}, r"adam lr"),
        ({"W": np.ones(3)}, {"beta1": 1.0}, r"adam beta1: expected a number in \[0, 1\)"),
        ({"W": np.ones(3)}, {"eps": 0.0}, r"adam eps"),
        ({"W": np.array([1.0, np.nan, 1.0])}, {},
         r"gradient 'W': expected finite values, found 1 NaN/inf \(first at index \(1,\)"),
        ({"W": np.array([1.0, 1.0, -np.inf])}, {},
         r"gradient 'W': expected finite values, found 1 NaN/inf \(first at index \(2,\)"),
    ],
)
def test_adam_step_rejects_mismatched_gradients_and_bad_constants(grads, kw, match):
    params = {"W": np.ones(3)}
    with pytest.raises(ValueError, match=match):
        adam.adam_step(params, grads, adam.adam_init(params, ["W"]), **{"lr": 1e-3, **kw})


def test_normaliser_and_initial_states_reject_nan_floors_and_scales():
    with pytest.raises(ValueError, match="fit_normalizer floor: expected finite values"):
        normalizer.fit_normalizer(np.ones((3, 2)), np.nan)
    with pytest.raises(ValueError, match="expected finite std floors > 0"):
        normalizer.fit_normalizer(np.ones((3, 2)), 0.0)
    with pytest.raises(ValueError, match="fit_normalizer data: expected finite values"):
        normalizer.fit_normalizer(np.array([[np.nan], [1.0]]), 0.1)
    mem = memory.Memory.empty(2, 1).add(np.zeros((3, 2)), np.zeros((3, 1)), np.ones((3, 2)), np.zeros(3))
    rng = np.random.default_rng(0)
    for args, kw, match in [
        ((4, np.nan, 0.1), {}, "perturb_scale"),
        ((4, -1.0, 0.1), {}, "perturb_scale"),
        ((4, 2.0, np.nan), {}, "expected finite floors >= 0 and caps > 0"),
        ((4, 2.0, 0.1), {"cap": -1.0}, "expected finite floors >= 0 and caps > 0"),
        ((-1, 2.0, 0.1), {}, r"initial_states batch_size: expected an integer >= 1, got -1"),
    ]:
        with pytest.raises(ValueError, match=match):
            memory.initial_states(mem, rng, *args, **kw)


@pytest.mark.parametrize(
    ("x", "match"),
    [(None, "expected a real numeric array, got NoneType"), (np.array([1 + 2j]), "expected a real numeric array"),
     ([10**400], "expected a numeric array")],
)
def test_as_f64_names_what_is_not_a_real_number(x, match):
    with pytest.raises(ValueError, match=match):
        as_f64(x, "x")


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
        (lambda: dove_envs.pendulum_dynamics([["3.0", "0"]], [["1.5"]]), "state .*expected a numeric array"),
        # ... also inside a list, where NumPy makes a bool an int, or in an object array
        (lambda: hopper.HopperEnv().step([True, 0, 0]), r"expected a numeric action .*bool True is not a real"),
        (lambda: sparse_pendulum.SparsePendulumEnv().step(np.array(["1.5"], dtype=object)), "str '1.5' is not a"),
        (lambda: dove_envs.pendulum_dynamics([[np.pi, True]], [[0.0]]), "state .*bool True is not a real number"),
        (lambda: dove_envs.mountain_car_goal(np.array([[0.5 + 5j, 0]])), "expected a numeric array"),
        (lambda: hopper.HopperEnv(healthy_z_range="12"), r"healthy_z_range must be a pair \(low, high\), got '12'"),
        (lambda: hopper.HopperEnv(healthy_z_range={0.5: 1, 2.0: 2}), "healthy_z_range must be a pair"),
        (lambda: hopper.HopperEnv(healthy_z_range=("0.5", 2)), "healthy_z_range must be a pair"),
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


def test_networks_take_a_generator_and_float64_arrays_only():
    rng = np.random.default_rng(0)
    for kw, match in [({"rng": np.random}, r"init_mlp rng: expected an np\.random\.Generator"),
                      ({"members": 0}, "init_mlp members: expected an integer >= 1, got 0"),
                      ({"last_layer_scale": np.nan}, "init_mlp last_layer_scale")]:
        with pytest.raises(ValueError, match=match):
            mlp.init_mlp(**{"rng": rng, "sizes": (3, 4, 1), "hidden_activation": "tanh", **kw})
    params = mlp.init_mlp(rng, (3, 4, 1), hidden_activation="tanh")
    for x in ([[1.0, 2.0, 3.0]], np.ones((2, 3), np.float32)):
        with pytest.raises(ValueError, match="mlp input: expected a float64 NumPy array"):
            mlp.forward(params, x)
    mem = memory.Memory.empty(2, 1).add(np.zeros((3, 2)), np.zeros((3, 1)), np.ones((3, 2)), np.zeros(3))
    with pytest.raises(ValueError, match=r"initial_states rng: expected an np\.random\.Generator"):
        memory.initial_states(mem, 0, 4, 1.0, 0.1)
    with pytest.raises(ValueError, match="minibatch_indices size: expected an integer >= 1, got 0"):
        ensemble.minibatch_indices(rng, 0, 3, 2)
    _, model, _ = networks()
    with pytest.raises(ValueError, match="fit_model: expected 2 member_rngs, got 1"):
        ensemble.fit_model(model, adam.adam_init(model, mlp.trainable_keys(model)), mem, [rng], steps=1,
                           batch_size=2, lr=1e-3, input_floor=np.ones(3), target_floor=np.ones(3), adam={})


def test_shapes_that_numpy_would_broadcast_are_refused_where_they_would_give_wrong_numbers():
    """A review found each of these silent: an unstacked model read as M = d_in particles, a dy of (B, 1) for an
    output of (B, 2) broadcast into the gradients, a (M, B) cotangent of the UCB returned as (M, B)."""
    rng = np.random.default_rng(0)
    policy, model, val = networks()
    single = mlp.init_mlp(rng, (4, 8, 4), hidden_activation="swish")  # n + m = 4 inputs, n + 1 outputs, no M axis
    with pytest.raises(ValueError, match=r"rollout model: expected M stacked particles, weights \(M, d_in, d_out\)"):
        rollout.ucb_returns(policy, single, val, S0, **RULES)
    two_outputs = mlp.init_mlp(rng, (3, 8, 2), hidden_activation="tanh")
    with pytest.raises(ValueError, match="rollout value: expected V with one output, got 2"):
        rollout.ucb_returns(policy, model, two_outputs, S0, **RULES)
    with pytest.raises(ValueError, match="value_loss: expected V with one output, got 2"):
        value.value_loss(two_outputs, S0, np.zeros(4))
    _, cache = mlp.forward(two_outputs, S0)
    for dy in (np.ones((4, 1)), np.ones((4, 3)), [[1.0, 1.0]] * 4):
        with pytest.raises(ValueError, match=r"mlp backward: expected dy of the output's shape \(4, 2\)"):
            mlp.backward(two_outputs, cache, dy)
    eta = rng.normal(size=(2, 4))
    mu, sigma, _ = rollout.ucb_forward(eta, 1.0, 1e-8)
    with pytest.raises(ValueError, match=r"ucb_backward d_ucb: expected shape \(4,\), got \(2, 4\)"):
        rollout.ucb_backward(eta, mu, sigma, 1.0, np.ones((2, 4)))
    for box, match in [((np.ones(3), np.zeros(3)), "expected low <= high"),
                       ((np.zeros(4), np.ones(4)), r"each of shape \(3,\)"),
                       ((np.array([0.0, np.nan, 0.0]), np.ones(3)), "expected low <= high")]:
        with pytest.raises(ValueError, match=rf"state_box: .*{match}"):
            rollout.ucb_returns(policy, model, val, S0, **RULES, state_box=box)
    s, a = np.zeros((2, 4, 3)), np.zeros((2, 5, 1))
    with pytest.raises(ValueError, match=r"model step: expected s .* of one batch"):
        ensemble.model_step(model, s, a)
    with pytest.raises(ValueError, match="model step: expected a model of 3 outputs"):
        ensemble.model_step(model, s[..., :2], np.zeros((2, 4, 2)))


def test_weights_scalings_and_floors_are_checked_where_they_enter():
    rng = np.random.default_rng(0)
    policy, _, _ = networks()
    for weight in (-1.0, np.nan, "0.1"):
        with pytest.raises(ValueError, match=r"squash_penalty weight: expected a number in \[0, inf\)"):
            squash_penalty(policy, S0, weight)
    base = {"rng": rng, "sizes": (3, 4, 1), "hidden_activation": "tanh"}
    for kw, match in [({"sizes": (3, 4.0, 1)}, "sizes: expected"),
                      ({"in_std": np.zeros(3)}, "in_std: expected entries > 0"),
                      ({"in_mean": np.zeros(4)}, r"in_mean: expected shape \(3,\)"),
                      ({"out_std": [np.nan]}, "out_std: expected finite values")]:
        with pytest.raises(ValueError, match=match):
            mlp.init_mlp(**{**base, **kw})
    with pytest.raises(ValueError, match=r"fit_normalizer: expected a floor of shape \(\) or \(3,\), got \(4,\)"):
        normalizer.fit_normalizer(np.ones((2, 3)), np.ones(4))
    mean, std = normalizer.fit_normalizer(np.ones((2, 3), np.float32), 0.1)
    assert mean.dtype == std.dtype == np.float64
    mem = memory.Memory.empty(2, 1).add(np.zeros((3, 2)), np.zeros((3, 1)), np.ones((3, 2)), np.zeros(3))
    for kw, match in [({"floor": np.ones(3)}, r"floor and cap of shape \(\) or \(2,\)"),
                      ({"floor": 0.1, "cap": np.ones(4)}, "floor and cap of shape"),
                      ({"floor": 0.1, "unperturbed": 1.5}, r"unperturbed must be in \[0, 4\] rows, got 1.5")]:
        with pytest.raises(ValueError, match=match):
            memory.initial_states(mem, rng, 4, 1.0, **kw)
    cfg = Config(model_hidden=(np.int64(8),))
    assert type(cfg.model_hidden[0]) is int and cfg.to_dict()["model_hidden"] == [8]


# --- a fuzz review: each of these was a misleading message, a TypeError, or a silent complex, inf or NaN ----------
@pytest.mark.parametrize(
    ("grads", "state", "match"),
    [
        # W1 is a parameter with W0's shape but no moments: the message said the equal shapes did not match
        ({"W1": np.ones(3)}, {}, r"gradient 'W1' has no Adam moments: 'W1' is not among the state's keys \['W0'\]"),
        ({"W0": np.ones(3, dtype=object)}, {}, r"gradient 'W0': expected float64, got object"),  # was a TypeError
        ({"W0": np.ones(3, dtype=complex)}, {}, r"gradient 'W0': expected float64, got complex128"),  # was complex
        ({"W0": np.ones(3)}, {"step": -1}, r"state\.step \(steps already taken\): expected an integer >= 0, got -1"),
        ({"W0": np.ones(3)}, {"step": 1.5}, r"state\.step .*expected an integer >= 0, got 1\.5"),
        ({"W0": np.ones(3)}, {"v": {"W0": np.array([1.0, -1e-3, 1.0])}},
         r"state\.v\['W0'\]: expected second moments >= 0 .*got -0\.001"),  # was a NaN parameter
        ({"W0": np.ones(3)}, {"v": {"W0": np.array([1.0, np.nan, 1.0])}}, r"state\.v\['W0'\]: .* got nan"),
        ({"W0": np.ones(3)}, {"m": {"W0": np.ones((2, 3))}}, r"state\.m\['W0'\]: expected the parameter's shape"),
    ],
    ids=["no moments", "object", "complex", "step -1", "step 1.5", "v < 0", "v nan", "m of another shape"],
)
def test_adam_step_names_a_gradient_without_moments_and_refuses_what_would_give_no_real_step(grads, state, match):
    params = {"W0": np.ones(3), "W1": np.ones(3)}
    opt = adam.adam_init(params, ["W0"])._replace(**state)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # refused before any NumPy warning of a NaN
        with pytest.raises(ValueError, match=rf"^adam_step: {match}"):
            adam.adam_step(params, grads, opt, lr=1e-3)


@pytest.mark.parametrize("dtype", [complex, object, np.float32])
def test_mlp_backward_checks_the_dtype_of_dy_as_forward_checks_x(dtype):
    params = mlp.init_mlp(np.random.default_rng(0), (3, 4, 2), hidden_activation="tanh")
    _, cache = mlp.forward(params, S0)
    for fn in (mlp.backward, mlp.param_backward, mlp.input_backward):
        with pytest.raises(ValueError, match=rf"mlp backward dy: expected a float64 NumPy array, got ndarray "
                                             rf"{np.dtype(dtype)}"):
            fn(params, cache, np.ones((4, 2), dtype=dtype))


def test_empty_batches_are_refused_where_their_mean_would_be_nan():
    _, model, _ = networks()
    s, a, r = np.zeros((2, 0, 3)), np.zeros((2, 0, 1)), np.zeros((2, 0))
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a mean over nothing warned, then returned nan
        with pytest.raises(ValueError, match=r"model_loss s: expected a batch \(M, b, n\) of b >= 1 transitions"):
            ensemble.model_loss(model, s, a, s, r)
        with pytest.raises(ValueError, match=r"explained_variance: .* of one shape \(B,\) with B >= 1, got \(0,\)"):
            value.explained_variance(np.ones(0), np.ones(0), 1.0)
        case = oracle.random_case(0)
        case.update({key: case[key][:, :0] for key in ("batch/s", "batch/a", "batch/s_next", "batch/r")})
        with pytest.raises(ValueError, match=r"batch/s: expected shape \(M, b, n\) with b >= 1, got \(3, 0, 3\)"):
            oracle.evaluate(case)


@pytest.mark.parametrize(("data", "match"), [
    ([[1e200, 0.0], [-1e200, 0.0]], r"dimension 0 overflows float64 \(mean 0\.0, std inf"),  # only std overflows
    ([[0.0, 1.7e308], [0.0, 1.7e308]], r"dimension 1 overflows float64 \(mean inf"),  # the mean's sum overflows
])
def test_fit_normalizer_refuses_data_whose_scale_overflows(data, match):
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # it warned of the overflow and returned std (or mean) inf
        with pytest.raises(ValueError, match=rf"fit_normalizer data: the scale of {match}"):
            normalizer.fit_normalizer(np.array(data), 1.0)


@pytest.mark.parametrize("floor", ["a", None, 1 + 1j, [[1.0], "x"]])
def test_fit_normalizer_names_a_floor_that_is_no_number(floor):
    with pytest.raises(ValueError, match=r"fit_normalizer floor: expected a (real )?numeric array, got"):
        normalizer.fit_normalizer(np.ones((3, 1)), floor)


def test_oracle_and_config_arguments_are_named_in_their_errors():
    with pytest.raises(ValueError, match=r"random_case: expected seed to be an integer >= 0, got -1"):
        oracle.random_case(seed=-1)
    with pytest.raises(ValueError, match=r"Config\.from_dict: expected a mapping of field names to values"):
        Config.from_dict([1, 2])
    with pytest.raises(ValueError, match=r"Config: unknown fields \[1, 'x'\]"):  # names of mixed types: no TypeError
        Config.from_dict({1: 2, "x": 3})
    expected = oracle.evaluate(oracle.random_case(0))
    for fn, args, name in [(oracle.compare, (expected, [1, 2]), "compare actual"),
                           (oracle.discrepancies, (expected, None), "discrepancies actual"),
                           (oracle.compare, ((1, 2), expected), "compare expected")]:
        with pytest.raises(ValueError, match=rf"^{name}: expected a mapping of output keys to arrays"):
            fn(*args)
    with pytest.raises(AssertionError, match="1 of 1 keys differ"):  # a real mismatch stays an AssertionError
        oracle.compare({"J": np.array(1.0)}, {"J": np.array(2.0)})


@pytest.mark.parametrize(("argv", "bad", "what"), [
    (["verify", "missing.npz"], "missing.npz", "an oracle case file"),
    (["verify", "."], ".", "an oracle case file"),  # a directory
    (["check", "missing.npz", "good.npz"], "missing.npz", "an oracle case file"),
    (["check", "good.npz", "missing.npz"], "missing.npz", "an .npz of output keys"),
])
def test_oracle_cli_names_an_unopenable_file_and_what_it_was_to_be(tmp_path, capsys, argv, bad, what):
    oracle.export(tmp_path / "good.npz", oracle.random_case(0, n=2, m=1, M=2, B=2, T=1, hidden=(3,), batch=2))
    assert oracle.main([argv[0], *(str(tmp_path / name) for name in argv[1:])]) == 2
    err = capsys.readouterr().err  # it was "error: [Errno 2] No such file or directory: ..."
    assert err.startswith(f"error: {tmp_path / bad}: cannot be read as {what} (") and "Errno" not in err, err
    assert err.count("\n") == 1, err
