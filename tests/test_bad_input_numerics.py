"""Bad input to the numerical functions (rollouts, losses, Adam, the normaliser, initial states, the MLPs)
raises ValueError naming what was wrong; never a silent number.

Each case here once returned a number or failed deep inside NumPy (an audit of the package's inputs).
"""

from __future__ import annotations

import numpy as np
import pytest

from dove_ref import adam, blocks, ensemble, memory, mlp, normalizer, rollout, value
from dove_ref.checks import as_f64
from dove_ref.config import Config
from dove_ref.networks import squash_penalty
from tests.small_nets import S0, networks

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
    """A review found each of these silent: an unstacked model read as M = d_in particles, a stacked policy or V
    run one per particle, a dy of (B, 1) for an output of (B, 2) broadcast into the gradients, a (M, B)
    cotangent of the UCB returned as (M, B), and ucb_backward's beta < 0 or sigma = 0. (A state box that pins a
    dimension, low = high, is accepted.)"""
    rng = np.random.default_rng(0)
    policy, model, val = networks()
    single = mlp.init_mlp(rng, (4, 8, 4), hidden_activation="swish")  # n + m = 4 inputs, n + 1 outputs, no M axis
    with pytest.raises(ValueError, match=r"rollout model: expected M stacked particles, weights \(M, d_in, d_out\)"):
        rollout.ucb_returns(policy, single, val, S0, **RULES)
    for name, stacked in [("policy", mlp.init_mlp(rng, (3, 8, 1), hidden_activation="tanh", members=2)),
                          ("value", mlp.init_mlp(rng, (3, 8, 1), hidden_activation="tanh", members=2))]:
        nets = {"policy": policy, "model": model, "value": val, name: stacked}  # was one policy or V per particle
        with pytest.raises(ValueError, match=rf"rollout {name}: expected one network shared by the particles"):
            rollout.ucb_returns(nets["policy"], nets["model"], nets["value"], S0, **RULES)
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
    with pytest.raises(ValueError, match=r"beta \(eq\. 5\)"):  # was a gradient of the pessimistic bound
        rollout.ucb_backward(eta, mu, sigma, -1.0, np.ones(4))
    with pytest.raises(ValueError, match="ucb_backward: expected sigma > 0"):  # was inf with a RuntimeWarning
        rollout.ucb_backward(eta, mu, np.zeros(4), 1.0, np.ones(4))
    for box, match in [((np.ones(3), np.zeros(3)), "expected low <= high"),
                       ((np.zeros(4), np.ones(4)), r"each of shape \(3,\)"),
                       ((np.array([0.0, np.nan, 0.0]), np.ones(3)), "expected low <= high")]:
        with pytest.raises(ValueError, match=rf"state_box: .*{match}"):
            rollout.ucb_returns(policy, model, val, S0, **RULES, state_box=box)
    low, high = np.full(3, -np.inf), np.full(3, np.inf)
    low[1] = high[1] = 0.25  # low == high pins a dimension: a box, not an error
    pinned = rollout.ucb_returns(policy, model, val, S0, **RULES, state_box=(low, high)).ucb
    assert np.isfinite(pinned).all() and not np.array_equal(pinned, rollout.ucb_returns(policy, model, val, S0,
                                                                                        **RULES).ucb)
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
