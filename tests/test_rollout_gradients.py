"""Gradients of the T-step UCB objective, eqs. (2)-(5), by BPTT: dJ/dtheta and dJ/ds0 against central finite
differences with random cotangents, with the particles apart or nearly identical, with predicted states clipped
to the Box, and as one directional derivative of every key at once.

An example whose stencil moves a relu unit across its kink (`KinkWatch`), or a state across a bound of the Box, is
rejected. The stencil is `gradcheck.FD`, as in test_gradients.py.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import assume, given
from hypothesis import strategies as st

from dove_ref.ensemble import model_step
from dove_ref.mlp import forward, trainable_keys
from dove_ref.rollout import ucb_rollout, ucb_rollout_backward
from tests.builders import (
    KinkWatch,
    activations,
    batches,
    dims,
    eps_sigmas,
    gammas,
    hidden_sizes,
    horizons,
    members,
    positive_betas,
    random_networks,
    seeds,
)
from tests.gradcheck import (
    FD,
    FD_RESOLUTION,
    RTOL,
    assert_grad_close,
    directional_check,
    numerical_param_vjp,
    numerical_vjp,
)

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
