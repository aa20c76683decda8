"""Gradients of the model step, eq. (1), the UCB aggregation (4)-(5) and the value loss (6), each against
central finite differences with random cotangents; the T-step UCB objective (2)-(5) is in
tests/test_rollout_gradients.py.

Finite differences use the five-point stencil (`gradcheck.FD`, which says why). Where relu is used, examples whose
stencil crosses a kink are rejected (`KinkWatch`).
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import assume, example, given
from hypothesis import strategies as st

from dove_ref.ensemble import model_loss, model_step, model_step_backward, model_step_input_backward
from dove_ref.mlp import forward, trainable_keys
from dove_ref.networks import squash_penalty
from dove_ref.rollout import ucb_backward, ucb_forward
from dove_ref.value import value_loss
from tests.builders import (
    KinkWatch,
    activations,
    batches,
    dims,
    hidden_sizes,
    members,
    positive_betas,
    random_mlp,
    reference_forward,
    seeds,
)
from tests.gradcheck import FD, assert_grad_close, fd_scale_floor, numerical_param_vjp, numerical_vjp


def check_scalar_gradients(rng, net, x, act, loss_of, loss, grads, what):
    """grads of the scalar loss_of(params) of `net` (applied to x) against five-point central differences
    in every trainable key, with a random scalar cotangent; an example whose stencil crosses a relu kink
    of `net` is rejected."""
    c = rng.standard_normal()
    watch = KinkWatch([(forward(net, x)[1], act)])

    def watched(p):
        watch.see([(forward(p, x)[1], act)])
        return loss_of(p)

    numeric = {k: numerical_param_vjp(watched, net, k, c, **FD) for k in trainable_keys(net)}
    assume(not watch.crossed)
    assert sorted(grads) == sorted(trainable_keys(net))
    for key in trainable_keys(net):
        assert_grad_close(c * grads[key], numeric[key], f"{what} d/d{key}", scale_floor=fd_scale_floor(c, loss))


# --- one model step --------------------------------------------------------------------------------------


@given(seed=seeds, n=dims, m=dims, hidden=hidden_sizes, act=activations, M=members, B=batches)
def test_model_step_gradients(seed, n, m, hidden, act, M, B):
    """VJP of (s_next, r) = model_step(model, s, a) w.r.t. s (including the s_next = s + ... identity
    path), a, and every model parameter; `model_step_input_backward` (no parameter gradients, used by
    the rollout) gives the same ds, da."""
    rng = np.random.default_rng(seed)
    model = random_mlp(rng, (n + m, *hidden, n + 1), act, members=M)
    s, a = rng.standard_normal((M, B, n)), rng.standard_normal((M, B, m))
    s_next, r, cache = model_step(model, s, a)
    assert s_next.shape == (M, B, n) and r.shape == (M, B)
    ds_next, dr = rng.standard_normal(s_next.shape), rng.standard_normal(r.shape)
    grads, ds, da = model_step_backward(model, cache, ds_next, dr)
    dy = np.concatenate([ds_next, dr[..., None]], axis=-1)
    watch = KinkWatch([(cache.mlp, act)])

    def step(model_, s_, a_):
        s_next_, r_, cache_ = model_step(model_, s_, a_)
        watch.see([(cache_.mlp, act)])
        return np.concatenate([s_next_, r_[..., None]], axis=-1)

    numeric_s = numerical_vjp(lambda x: step(model, x, a), s, dy, **FD)
    numeric_a = numerical_vjp(lambda x: step(model, s, x), a, dy, **FD)
    numeric = {k: numerical_param_vjp(lambda p: step(p, s, a), model, k, dy, **FD) for k in trainable_keys(model)}
    assume(not watch.crossed)
    floor = fd_scale_floor(dy, np.concatenate([s_next, r[..., None]], axis=-1))
    assert_grad_close(ds, numeric_s, "model step d/ds", scale_floor=floor)
    assert_grad_close(da, numeric_a, "model step d/da", scale_floor=floor)
    for key in trainable_keys(model):
        assert_grad_close(grads[key], numeric[key], f"model step d/d{key}", scale_floor=floor)
    ds_only, da_only = model_step_input_backward(model, cache, ds_next, dr)  # the rollout's variant
    np.testing.assert_array_equal(ds_only, ds)
    np.testing.assert_array_equal(da_only, da)


# --- eq. (1) ---------------------------------------------------------------------------------------------


@given(seed=seeds, n=dims, m=dims, hidden=hidden_sizes, act=activations, M=members, b=batches)
def test_model_loss_value_and_gradients(seed, n, m, hidden, act, M, b):
    """Eq. (1) on normalised targets, 1/M sum_i 1/b sum_k ||(tau - g_i) / out_std||^2, and its gradient."""
    rng = np.random.default_rng(seed)
    model = random_mlp(rng, (n + m, *hidden, n + 1), act, members=M)
    s, a = rng.standard_normal((M, b, n)), rng.standard_normal((M, b, m))
    s_next, r = s + rng.standard_normal((M, b, n)), rng.standard_normal((M, b))
    loss, grads = model_loss(model, s, a, s_next, r)

    expected = 0.0  # written out, one particle and one sample at a time
    for i in range(M):
        member = {k: (v[i, 0] if k[0] == "b" else v[i]) if k in trainable_keys(model) else v for k, v in model.items()}
        for k in range(b):
            g = forward(member, np.concatenate([s[i, k], a[i, k]]))[0]
            tau = np.append(s_next[i, k] - s[i, k], r[i, k])
            expected += np.sum(((tau - g) / model["out_std"]) ** 2) / (M * b)
    np.testing.assert_allclose(loss, expected, rtol=1e-12)

    check_scalar_gradients(rng, model, np.concatenate([s, a], -1), act, lambda p: model_loss(p, s, a, s_next, r)[0],
                           loss, grads, "model loss")


# --- eq. (6), value part -----------------------------------------------------------------------------------


@given(seed=seeds, n=dims, hidden=hidden_sizes, act=activations, B=batches)
def test_value_loss_value_and_gradients(seed, n, hidden, act, B):
    rng = np.random.default_rng(seed)
    value = random_mlp(rng, (n, *hidden, 1), act)
    s0, target = rng.standard_normal((B, n)), rng.standard_normal(B)
    loss, grads = value_loss(value, s0, target)
    v = np.array([forward(value, s0[b])[0][0] for b in range(B)])
    np.testing.assert_allclose(loss, np.sum((v - target) ** 2) / B, rtol=1e-12)

    check_scalar_gradients(rng, value, s0, act, lambda p: value_loss(p, s0, target)[0], loss, grads, "value loss")


@given(seed=seeds, n=dims, m=dims, hidden=hidden_sizes, act=activations, B=batches,
       weight=st.floats(1e-3, 10.0))
@example(seed=133, n=1, m=2, hidden=(2,), act="identity", B=2, weight=1.0)  # saturated: P = 49.5
def test_squash_penalty_value_and_gradients(seed, n, m, hidden, act, B, weight):
    rng = np.random.default_rng(seed)
    policy = random_mlp(rng, (n, *hidden, m), act, output_activation="tanh")
    s0 = rng.standard_normal((B, n))
    penalty, grads = squash_penalty(policy, s0, weight)
    # z, the last layer's pre-activation, from the whole-array definition (arctanh of the output loses z's digits
    # where tanh saturates: 3.8e-7 of P in one thorough-profile example, with P = 49.5)
    z = reference_forward(policy, s0)[1][1][-1]
    np.testing.assert_allclose(penalty, weight * np.mean(z**2), rtol=1e-12)

    check_scalar_gradients(rng, policy, s0, act, lambda p: squash_penalty(p, s0, weight)[0], penalty, grads,
                           "squash penalty")


def test_value_loss_rejects_a_target_of_the_wrong_shape():
    value = random_mlp(np.random.default_rng(0), (2, 3, 1), "tanh")
    with pytest.raises(ValueError, match=r"value_loss target: expected shape \(4,\)"):
        value_loss(value, np.zeros((4, 2)), np.zeros((4, 1)))


# --- eqs. (4)-(5) ------------------------------------------------------------------------------------------


@pytest.mark.parametrize("spread", ["independent", "near_zero", "identical"])
@pytest.mark.parametrize("beta_kind", ["zero", "positive"])
@given(seed=seeds, M=members, B=batches, beta=positive_betas, eps_sigma=st.sampled_from([1e-8, 1e-6, 1e-4]))
def test_ucb_gradient(spread, beta_kind, seed, M, B, beta, eps_sigma):
    """d(sum_b d_ucb_b ucb_b)/d eta for eta (M, B), with independent particles, a spread of 1e-7 around
    a common value, and identical particles (var = 0: only eps_sigma keeps 1/sigma finite)."""
    rng = np.random.default_rng(seed)
    beta = 0.0 if beta_kind == "zero" else beta
    centre = rng.standard_normal((1, B))
    scale = {"independent": 1.0, "near_zero": 1e-7, "identical": 0.0}[spread]
    eta = centre + scale * rng.standard_normal((M, B))
    mu, sigma, _ = ucb_forward(eta, beta, eps_sigma)
    d_ucb = rng.standard_normal(B)
    d_eta = ucb_backward(eta, mu, sigma, beta, d_ucb)
    # In eta-space the curvature scale of sigma = sqrt(var + eps_sigma) is sigma itself (>= sqrt(eps_sigma),
    # 1e-4 at the default eps_sigma): the stencil must be much narrower than sigma, h = sigma / 100, to
    # keep the O((h / sigma)^4) truncation error below 1e-8. The values are O(1), so the rounding error
    # ~ 1e-16 / h <= 1e-10 stays small too.
    h = min(1e-4, 1e-2 * float(sigma.min()))
    numeric = numerical_vjp(lambda e: ucb_forward(e, beta, eps_sigma)[2], eta, d_ucb, h=h, order=4)
    assert_grad_close(d_eta, numeric, f"ucb d/d eta ({spread}, beta={beta})")


@pytest.mark.parametrize("M", [1, 2, 5])
def test_ucb_at_zero_spread_is_finite_and_the_optimism_term_vanishes(M):
    eta = np.tile(np.array([[0.3, -1.2, 4.0]]), (M, 1))
    mu, sigma, ucb = ucb_forward(eta, 2.0, 1e-8)
    np.testing.assert_array_equal(sigma, np.full(3, np.sqrt(1e-8)))
    np.testing.assert_allclose(ucb, eta[0] + 2.0 * 1e-4, rtol=1e-15)
    d_ucb = np.array([0.7, -0.2, 1.9])
    np.testing.assert_array_equal(ucb_backward(eta, mu, sigma, 2.0, d_ucb), np.tile(d_ucb / M, (M, 1)))


