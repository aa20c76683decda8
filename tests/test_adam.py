"""Adam (`adam.adam_step`) against a two-step trace worked out by hand, purity, and torch.optim.Adam.

The hand trace uses beta1 = 1/2, beta2 = 3/4, eps = 1/4, lr = 1/10 so every moment is an exact
fraction and eps is large enough that putting it inside the square root, or dropping a bias
correction, changes the result in the first digits.
"""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest

from dove_ref.adam import AdamState, adam_init, adam_step

HAND = {"lr": 0.1, "beta1": 0.5, "beta2": 0.75, "eps": 0.25}


def test_two_step_trace_scalar():
    """p0 = 1, g1 = 2, g2 = 4.

    step 1: m = 0.5 * 2 = 1,             v = 0.25 * 4 = 1,
            m_hat = 1 / (1 - 0.5) = 2,   v_hat = 1 / (1 - 0.75) = 4,
            p = 1 - 0.1 * 2 / (sqrt(4) + 0.25) = 1 - 0.2 / 2.25 = 41/45
    step 2: m = 0.5 * 1 + 0.5 * 4 = 2.5,   v = 0.75 * 1 + 0.25 * 16 = 4.75,
            m_hat = 2.5 / (1 - 0.25) = 10/3,  v_hat = 4.75 / (1 - 0.5625) = 76/7,
            p = 41/45 - 0.1 * (10/3) / (sqrt(76/7) + 0.25)
    """
    params = {"p": np.array(1.0)}
    state = adam_init(params, ["p"])
    params, state = adam_step(params, {"p": np.array(2.0)}, state, **HAND)
    assert state.step == 1
    assert state.m["p"] == 1.0 and state.v["p"] == 1.0
    assert params["p"] == pytest.approx(41 / 45, rel=1e-15)
    params, state = adam_step(params, {"p": np.array(4.0)}, state, **HAND)
    assert state.step == 2
    assert state.m["p"] == 2.5 and state.v["p"] == 4.75
    assert params["p"] == pytest.approx(41 / 45 - (1 / 3) / (math.sqrt(76 / 7) + 0.25), rel=1e-15)


def test_two_step_trace_vector():
    """p0 = [0.5, -1], g1 = [-2, 1], g2 = [0, -3].

    step 1: m = [-1, 0.5], v = [1, 0.25], m_hat = [-2, 1], v_hat = [4, 1],
            p = [0.5 + 0.2 / 2.25, -1 - 0.1 / 1.25] = [53/90, -1.08]
    step 2: m = [-0.5, 0.25 - 1.5] = [-0.5, -1.25], v = [0.75, 0.1875 + 2.25] = [0.75, 2.4375],
            m_hat = m / 0.75 = [-2/3, -5/3], v_hat = v / 0.4375 = [12/7, 39/7],
            p = [53/90 + (1/15) / (sqrt(12/7) + 0.25), -1.08 + (1/6) / (sqrt(39/7) + 0.25)]
    (a zero gradient in step 2 still moves the first entry: the first moment remembers step 1).
    """
    params = {"w": np.array([0.5, -1.0])}
    state = adam_init(params, ["w"])
    params, state = adam_step(params, {"w": np.array([-2.0, 1.0])}, state, **HAND)
    np.testing.assert_array_equal(state.m["w"], [-1.0, 0.5])
    np.testing.assert_array_equal(state.v["w"], [1.0, 0.25])
    np.testing.assert_allclose(params["w"], [53 / 90, -1.08], rtol=1e-15)
    params, state = adam_step(params, {"w": np.array([0.0, -3.0])}, state, **HAND)
    np.testing.assert_array_equal(state.m["w"], [-0.5, -1.25])
    np.testing.assert_array_equal(state.v["w"], [0.75, 2.4375])
    expected = [53 / 90 + (1 / 15) / (math.sqrt(12 / 7) + 0.25), -1.08 + (1 / 6) / (math.sqrt(39 / 7) + 0.25)]
    np.testing.assert_allclose(params["w"], expected, rtol=1e-15)


def test_first_step_with_pytorch_defaults():
    """beta1 = 0.9, beta2 = 0.999, eps = 1e-8, lr = 1e-3, p0 = 1, g = 2: m = 0.2, v = 0.004, m_hat = 2,
    v_hat = 4, p = 1 - 1e-3 * 2 / (2 + 1e-8): the first step moves every entry by about lr, whatever g."""
    params = {"p": np.array([1.0, 1.0])}
    state = adam_init(params, ["p"])
    params, state = adam_step(params, {"p": np.array([2.0, -5e-6])}, state, lr=1e-3)
    # rtol 1e-14, not 1e-15: 1 - 0.999 is 0.0010000000000000009 in float64
    np.testing.assert_allclose(state.m["p"], [0.2, -5e-7], rtol=1e-14)
    np.testing.assert_allclose(state.v["p"], [0.004, 2.5e-14], rtol=1e-14)
    np.testing.assert_allclose(params["p"], [1.0 - 1e-3 * 2.0 / (2.0 + 1e-8), 1.0 + 1e-3 * 5e-6 / (5e-6 + 1e-8)],
                               rtol=1e-14)


def test_inputs_are_not_mutated_and_other_keys_pass_through():
    rng = np.random.default_rng(0)
    params = {
        "W0": rng.standard_normal((3, 2)), "b0": rng.standard_normal(2),
        "in_mean": rng.standard_normal(3), "hidden_activation": np.array("tanh"),
    }
    state = adam_init(params, ["W0", "b0"])
    params, state = adam_step(params, {"W0": rng.standard_normal((3, 2)), "b0": rng.standard_normal(2)}, state, lr=0.1)
    grads = {"W0": rng.standard_normal((3, 2))}  # b0 has no gradient this step
    before = (copy.deepcopy(params), copy.deepcopy(grads), copy.deepcopy(state))
    new_params, new_state = adam_step(params, grads, state, lr=0.1)
    for old, now in zip(before, (params, grads, state)):
        for key in old if isinstance(old, dict) else ("m", "v"):
            a = old[key] if isinstance(old, dict) else getattr(old, key)
            b = now[key] if isinstance(now, dict) else getattr(now, key)
            if isinstance(a, dict):
                assert all(np.array_equal(a[k], b[k]) for k in a), key
            else:
                assert np.array_equal(a, b), key
    assert state.step == 1 and new_state.step == 2
    assert not np.array_equal(new_params["W0"], params["W0"])
    for key in ("b0", "in_mean", "hidden_activation"):  # not in grads: unchanged
        assert np.array_equal(new_params[key], params[key]), key
    assert str(new_params["hidden_activation"]) == "tanh"
    np.testing.assert_array_equal(new_state.m["b0"], state.m["b0"])
    np.testing.assert_array_equal(new_state.v["b0"], state.v["b0"])


def test_adam_init_is_zero_moments_for_the_given_keys():
    params = {"W0": np.ones((2, 3)), "b0": np.ones(3), "in_std": np.ones(2)}
    state = adam_init(params, ["W0", "b0"])
    assert isinstance(state, AdamState) and state.step == 0
    assert sorted(state.m) == sorted(state.v) == ["W0", "b0"]
    for k in ("W0", "b0"):
        assert state.m[k].shape == params[k].shape and not state.m[k].any() and not state.v[k].any()


@pytest.mark.parametrize("hyper", [{"lr": 1e-2}, {"lr": 0.05, "beta1": 0.5, "beta2": 0.9, "eps": 1e-3}])
def test_equals_torch_adam_over_five_steps(hyper):
    torch = pytest.importorskip("torch", reason="torch is optional; the hand traces above cover Adam")
    rng = np.random.default_rng(1)
    params = {"W0": rng.standard_normal((4, 3)), "b0": rng.standard_normal(3)}
    grads_seq = [{k: rng.standard_normal(v.shape) for k, v in params.items()} for _ in range(5)]
    tensors = {k: torch.tensor(v, dtype=torch.float64, requires_grad=True) for k, v in params.items()}
    opt = torch.optim.Adam(
        list(tensors.values()), lr=hyper["lr"], betas=(hyper.get("beta1", 0.9), hyper.get("beta2", 0.999)),
        eps=hyper.get("eps", 1e-8),
    )
    state = adam_init(params, list(params))
    for grads in grads_seq:
        params, state = adam_step(params, grads, state, **hyper)
        for k, t in tensors.items():
            t.grad = torch.tensor(grads[k], dtype=torch.float64)
        opt.step()
        for k, t in tensors.items():
            np.testing.assert_allclose(params[k], t.detach().numpy(), rtol=1e-13, atol=1e-15)
