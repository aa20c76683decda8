"""Gradients of the model step, eq. (1), the UCB aggregation (4)-(5), the T-step UCB objective (2)-(5)
by BPTT, and the value loss (6), each against central finite differences with random cotangents.

Finite differences here use the five-point stencil (order 4) with h = H4 = 1e-4 (`FD`): its truncation
error is O(h^4) ~ 1e-16 and its rounding error ~ 1e-16 |f| / h ~ 1e-12 |f|. The plain three-point
stencil with h = 1e-6 has rounding ~ 1e-10 |f|, and a T-step rollout has |ucb| ~ 10 while the gradient
of a saturated or width-1 layer can be 1e-5, which puts that rounding at the 1e-5 relative level,
far above RTOL. Where relu is used, examples whose stencil crosses a kink are rejected (`KinkWatch`).
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import assume, example, given
from hypothesis import strategies as st

from dove_ref.ensemble import model_loss, model_step, model_step_backward, model_step_input_backward
from dove_ref.mlp import forward, trainable_keys
from dove_ref.networks import squash_penalty
from dove_ref.rollout import ucb_backward, ucb_forward, ucb_rollout, ucb_rollout_backward
from dove_ref.value import value_loss
from tests.builders import (
    HIDDEN_ACTIVATIONS,
    KinkWatch,
    dims,
    hidden_sizes,
    random_mlp,
    random_networks,
    reference_forward,
    seeds,
)
from tests.gradcheck import (
    FD_RESOLUTION,
    H4,
    RTOL,
    assert_grad_close,
    directional_check,
    fd_scale_floor,
    numerical_param_vjp,
    numerical_vjp,
)

FD = {"h": H4, "order": 4}
# Gradients are compared at a scale of at least FD_RESOLUTION * |f| (`assert_grad_close`'s scale_floor).
# It matters only for degenerate examples (a width-1 dead relu model with a small gamma leaves a gradient
# of 1e-7 next to |ucb| ~ 1); any gradient above 1e-5 |f| is held to RTOL relative to its own scale.
activations = st.sampled_from(HIDDEN_ACTIVATIONS)
members = st.integers(1, 5)
batches = st.integers(1, 6)
horizons = st.integers(1, 5)
# gamma = 0 exactly, or >= 0.01: a gamma of 1e-55 makes gamma^t terms that no finite difference resolves.
# gamma = 0 (J from r_0 alone: no gradient through time) in about 1 example in 10, not in 1 in 4 as a one_of
# of it would give, so that most examples back-propagate through every step
gammas = st.sampled_from(range(10)).flatmap(  # integers(0, 9) would favour 0 (about 1 in 5)
    lambda k: st.just(0.0) if k == 0 else st.just(0.99) if k == 1 else st.floats(0.01, 0.999))
positive_betas = st.floats(0.1, 5.0)
eps_sigmas = st.sampled_from([1e-8, 1e-6])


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


# --- the T-step UCB objective, eqs. (2)-(5), by BPTT -----------------------------------------------------


def rollout_pairs(cache, acts):
    """(cache, activation) pairs of every network evaluation in a rollout, for KinkWatch."""
    policy_act, model_act, value_act = acts
    return ([(c, policy_act) for c in cache.policy] + [(c.mlp, model_act) for c in cache.model]
            + [(cache.value, value_act)])


@pytest.mark.parametrize("cotangent", ["J", "random"])
@pytest.mark.parametrize("beta_kind", ["zero", "positive"])
@pytest.mark.parametrize("spread", ["independent", "near_zero"])
@given(
    seed=seeds, n=dims, m=dims, hidden=st.tuples(hidden_sizes, hidden_sizes, hidden_sizes),
    acts=st.tuples(activations, activations, activations),
    M=members, B=batches, T=horizons, gamma=gammas, beta=positive_betas, eps_sigma=eps_sigmas,
    member_spread=st.sampled_from([0.0, 1e-7, 1e-4]),
)
def test_ucb_rollout_gradients(
    spread, beta_kind, cotangent, seed, n, m, hidden, acts, M, B, T, gamma, beta, eps_sigma, member_spread
):
    """dJ/dtheta for every policy key and dJ/ds0, J = mean(ucb) (d_ucb=None) or sum(d_ucb * ucb).

    Near-zero spread: every particle gets member 0's weights plus member_spread * N(0, 1) (0, 1e-7 or
    1e-4). Unlike in test_ucb_gradient, h = 1e-4 is right here: theta and s0 are shared by all particles,
    so a step h moves every eta_i alike and changes their differences only by O(member_spread * h). As a
    function of theta, sigma = sqrt(member_spread^2 g(theta)^2 + eps_sigma) with g smooth on an O(1)
    scale, so its curvature in theta is O(1) whatever member_spread is: the stencil never resolves the
    sqrt's kink, which lives at |eta_i - mu| ~ sqrt(eps_sigma) in eta-space. With member_spread = 0 the
    particles are bitwise identical, var = 0 exactly, and eps_sigma is all that keeps 1/sigma finite.
    """
    rng = np.random.default_rng(seed)
    beta = 0.0 if beta_kind == "zero" else beta
    policy, model, value = random_networks(
        rng, n, m, M, hidden, acts, member_spread=None if spread == "independent" else member_spread
    )
    s0 = rng.standard_normal((B, n))
    kw = {"T": T, "gamma": gamma, "beta": beta, "eps_sigma": eps_sigma}
    out, cache = ucb_rollout(policy, model, value, s0, **kw)
    d_ucb = None if cotangent == "J" else rng.standard_normal(B)
    grads, ds0 = ucb_rollout_backward(policy, model, value, out, cache, d_ucb)
    watch = KinkWatch(rollout_pairs(cache, acts))

    def objective(policy_, s0_):
        out_, cache_ = ucb_rollout(policy_, model, value, s0_, **kw)
        watch.see(rollout_pairs(cache_, acts))
        return out_.J if d_ucb is None else out_.ucb

    dy = 1.0 if d_ucb is None else d_ucb
    numeric = {k: numerical_param_vjp(lambda p: objective(p, s0), policy, k, dy, **FD) for k in trainable_keys(policy)}
    numeric_s0 = numerical_vjp(lambda x: objective(policy, x), s0, dy, **FD)
    assume(not watch.crossed)
    # the scale of f: sum_b |dy_b| * max |eta| (dy_b = 1/B for J) bounds |f| at beta = 0; beyond it ucb may
    # exceed max |eta| (sigma), and the floor is then below FD_RESOLUTION |f|, which is stricter, not looser
    floor = FD_RESOLUTION * (1.0 if d_ucb is None else float(np.abs(d_ucb).sum())) * float(np.abs(out.eta).max())
    assert sorted(grads) == sorted(trainable_keys(policy))
    for key in trainable_keys(policy):
        assert grads[key].shape == policy[key].shape
        assert_grad_close(grads[key], numeric[key], f"rollout dJ/d{key}", scale_floor=floor)
    assert ds0.shape == s0.shape
    assert_grad_close(ds0, numeric_s0, "rollout dJ/ds0", scale_floor=floor)


@given(
    seed=seeds, n=dims, m=dims, hidden=st.tuples(hidden_sizes, hidden_sizes, hidden_sizes),
    acts=st.tuples(activations, activations, activations), M=members, B=batches, T=st.integers(2, 5),
    gamma=st.floats(0.3, 0.999), beta=st.floats(0.0, 5.0), quantile=st.floats(0.1, 0.4),
)
def test_ucb_rollout_gradients_with_predicted_states_clipped(seed, n, m, hidden, acts, M, B, T, gamma, beta, quantile):
    """As test_ucb_rollout_gradients, with every predicted state clipped to a box (Config.clip_rollout_states)
    whose bounds are the `quantile` and 1 - `quantile` quantiles of the unclipped rollout's states per
    dimension (unbounded in one dimension when n > 1), so that some states are clipped and others not.
    T >= 2 and gamma > 0, so that a clipped state reaches J through later steps (at gamma = 0 only r_0 counts,
    and a wrong mask goes unseen).
    The clip is piecewise linear like relu: an example whose stencil moves any state across a bound (its
    inside pattern changes) is rejected."""
    rng = np.random.default_rng(seed)
    policy, model, value = random_networks(rng, n, m, M, hidden, acts)
    s0 = rng.standard_normal((B, n))
    kw = {"T": T, "gamma": gamma, "beta": beta, "eps_sigma": 1e-8}
    s, predicted = np.broadcast_to(s0, (M, B, n)), []
    for _ in range(T):  # the unclipped rollout's states s_1..s_T
        s = model_step(model, s, forward(policy, s)[0])[0]
        predicted.append(s.reshape(-1, n))
    flat = np.concatenate(predicted)
    low, high = np.quantile(flat, quantile, axis=0), np.quantile(flat, 1 - quantile, axis=0)
    if n > 1:
        low[0], high[0] = -np.inf, np.inf
    kw["state_box"] = (low, high)
    out, cache = ucb_rollout(policy, model, value, s0, **kw)
    d_ucb = rng.standard_normal(B)
    grads, ds0 = ucb_rollout_backward(policy, model, value, out, cache, d_ucb)
    base_inside = np.concatenate([x.ravel() for x in cache.inside])
    crossed, watch = [], KinkWatch(rollout_pairs(cache, acts))

    def objective(policy_, s0_):
        out_, cache_ = ucb_rollout(policy_, model, value, s0_, **kw)
        watch.see(rollout_pairs(cache_, acts))
        crossed.append(not np.array_equal(np.concatenate([x.ravel() for x in cache_.inside]), base_inside))
        return out_.ucb

    keys = trainable_keys(policy)
    numeric = {k: numerical_param_vjp(lambda p: objective(p, s0), policy, k, d_ucb, **FD) for k in keys}
    numeric_s0 = numerical_vjp(lambda x: objective(policy, x), s0, d_ucb, **FD)
    assume(not any(crossed) and not watch.crossed)
    assume(not base_inside.all())  # something was clipped
    floor = FD_RESOLUTION * float(np.abs(d_ucb).sum()) * float(np.abs(out.eta).max())
    for key in keys:
        assert_grad_close(grads[key], numeric[key], f"clipped rollout dJ/d{key}", scale_floor=floor)
    assert_grad_close(ds0, numeric_s0, "clipped rollout dJ/ds0", scale_floor=floor)


@given(seed=seeds, T=horizons)
def test_a_state_exactly_on_a_bound_is_inside_the_box_and_keeps_its_gradient(seed, T):
    """The clip's derivative is 1 on a bound (rollout.py: bounds included). A box whose lower bound is exactly
    the unclipped rollout's smallest state per dimension, and upper bound its largest, clips nothing: every
    state is inside, and the gradients are those of the rollout without a box, bit for bit. A random box puts
    no state on a bound, so the property test above cannot tell `<=` from `<`."""
    rng = np.random.default_rng(seed)
    n, m, M, B = 2, 1, 3, 4
    policy, model, value = random_networks(rng, n, m, M, (8,), ("tanh", "swish", "tanh"))
    s0 = rng.standard_normal((B, n))
    kw = {"T": T, "gamma": 0.9, "beta": 1.0, "eps_sigma": 1e-8}
    s, predicted = np.broadcast_to(s0, (M, B, n)), []
    for _ in range(T):
        s = model_step(model, s, forward(policy, s)[0])[0]
        predicted.append(s.reshape(-1, n))
    flat = np.concatenate(predicted)
    boxed, cache = ucb_rollout(policy, model, value, s0, **kw, state_box=(flat.min(axis=0), flat.max(axis=0)))
    assert all(inside.all() for inside in cache.inside)
    d_ucb = rng.standard_normal(B)
    plain, plain_cache = ucb_rollout(policy, model, value, s0, **kw)
    grads, ds0 = ucb_rollout_backward(policy, model, value, boxed, cache, d_ucb)
    plain_grads, plain_ds0 = ucb_rollout_backward(policy, model, value, plain, plain_cache, d_ucb)
    assert np.array_equal(boxed.ucb, plain.ucb) and np.array_equal(ds0, plain_ds0)
    assert all(np.array_equal(grads[key], plain_grads[key]) for key in grads)


@given(seed=seeds, acts=st.tuples(*(st.sampled_from(["tanh", "swish", "softplus"]),) * 3), beta=st.floats(0.0, 3.0))
def test_ucb_rollout_directional_derivative_all_keys_at_once(seed, acts, beta):
    """A bigger rollout (M = 5, 32 initial states, T = 10, widths 16): <grad, v> for a random direction v
    in (every policy key, s0) jointly, against the five-point stencil along v."""
    rng = np.random.default_rng(seed)
    n, m, M, B, T = 4, 2, 5, 32, 10
    policy, model, value = random_networks(rng, n, m, M, (16, 16), acts)
    # state steps s' - s of scale 0.2, as a learned model of a smooth system predicts: with O(1) steps the
    # 10-step random dynamics run away (|eta| ~ 5e3) and curve on a scale finer than any usable stencil
    model["out_std"] = model["out_std"] * np.append(np.full(n, 0.2), 1.0)
    s0 = rng.standard_normal((B, n))
    kw = {"T": T, "gamma": 0.95, "beta": beta, "eps_sigma": 1e-8}
    out, cache = ucb_rollout(policy, model, value, s0, **kw)
    d_ucb = rng.standard_normal(B)
    grads, ds0 = ucb_rollout_backward(policy, model, value, out, cache, d_ucb)

    def f(p):
        policy_ = {k: v for k, v in p.items() if k != "s0"}
        return float(np.sum(ucb_rollout(policy_, model, value, p["s0"], **kw)[0].ucb * d_ucb))

    # v ~ N(0, I) over ~500 entries has norm ~20: along v the function curves on a scale ~20 times
    # shorter than along one entry, so the step is h = 1e-5 (still the five-point stencil).
    err = directional_check(f, {**policy, "s0": s0}, {**grads, "s0": ds0}, rng, h=1e-5, order=4)
    assert err <= RTOL, f"directional derivative: relative error {err:.3e}"
