"""Ensemble rollouts and the UCB objective, eqs. (2)-(5), with their gradient by BPTT.

From initial states s0 (B, n), every particle i rolls out T steps under the deterministic policy:

    s_{i,0} = s0,  a_{i,t} = pi(s_{i,t}),  s_{i,t+1} = s_{i,t} + d_{i,t},  (d_{i,t}, r_{i,t}) = g_i(s_{i,t}, a_{i,t})
    eta_i   = sum_{t<T} gamma^t r_{i,t} + gamma^T V(s_{i,T})                               (3)
    mu      = 1/M sum_i eta_i,   var = 1/M sum_i (eta_i - mu)^2                            (4)
    sigma   = sqrt(var + eps_sigma)       (ours, eq. (5) has sqrt(var): a gradient at zero spread)
    ucb     = mu + beta * sigma                                                            (5)
    J       = 1/B sum_b ucb_b             (the policy objective of eq. (6), batch mean)

`ucb_rollout_backward` returns dJ/dtheta (policy) and dJ/ds0, by backpropagation through time.
Shapes: eta (M, B), mu/sigma/ucb (B,). The ensemble axis is first everywhere.

Ours, not the paper's (Config.clip_rollout_states): with `state_box=(low, high)`, each predicted state
is clipped to the box, s_{i,t+1} = clip(s_{i,t} + d_{i,t}, low, high), as the env clips its own states; its
derivative is 1 inside the box (bounds included) and 0 where a bound was applied.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from dove_ref.checks import as_f64, check_int, check_number, check_rows
from dove_ref.ensemble import ModelStepCache, model_predict, model_step, model_step_input_backward
from dove_ref.mlp import MLPCache, Params, backward, forward, input_backward, predict, trainable_keys
from dove_ref.value import check_one_output


class Rollout(NamedTuple):
    """Outputs of eqs. (3)-(5): eta (M, B), mu (B,), sigma (B,), ucb (B,), J = mean(ucb), and the
    terminal values V(s_{i,T}) (M, B) inside eta (eq. 3)."""

    eta: np.ndarray
    mu: np.ndarray
    sigma: np.ndarray
    ucb: np.ndarray
    J: float
    v_T: np.ndarray


class RolloutCache(NamedTuple):
    """Per-step caches of the policy and the models, the terminal value's cache, and the constants."""

    policy: tuple[MLPCache, ...]
    model: tuple[ModelStepCache, ...]
    value: MLPCache
    gamma: float
    beta: float
    inside: tuple[np.ndarray, ...] = ()
    """Per step, where the predicted state was within `state_box` (M, B, n) bool; () without a box."""


def ucb_forward(eta: np.ndarray, beta: float, eps_sigma: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Eqs. (4)-(5): eta (M, B) -> mu, sigma, ucb, each (B,). Population variance (1/M)."""
    return _ucb(as_f64(eta, "ucb_forward eta"), beta, eps_sigma)


def _ucb(eta: np.ndarray, beta: float, eps_sigma: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    # `ucb_forward` for the rollout, whose eta is not user input: a NaN there is a diverging run, which
    # its caller stops with a DivergenceError rather than a ValueError
    check_number(beta, "beta (eq. 5)", 0.0, np.inf, open_high=True)
    check_number(eps_sigma, "eps_sigma", 0.0, np.inf, open_low=True, open_high=True)
    if eta.ndim != 2 or eta.size == 0:
        raise ValueError(f"ucb_forward: expected eta of shape (M, B) with M, B >= 1, got {eta.shape}")
    mu = eta.mean(axis=0)
    var = np.mean((eta - mu) ** 2, axis=0)
    sigma = np.sqrt(var + eps_sigma)
    return mu, sigma, mu + beta * sigma


def ucb_backward(eta: np.ndarray, mu: np.ndarray, sigma: np.ndarray, beta: float, d_ucb: np.ndarray) -> np.ndarray:
    """VJP of eqs. (4)-(5): d_ucb (B,) -> d_eta (M, B).

    d var / d eta_i = 2 (eta_i - mu) / M (the term through mu vanishes since sum_i (eta_i - mu) = 0),
    d sigma / d var = 1 / (2 sigma).
    """
    if getattr(eta, "ndim", 0) != 2 or mu.shape != eta.shape[1:] or sigma.shape != eta.shape[1:]:
        raise ValueError(f"ucb_backward: expected eta (M, B) and mu, sigma (B,), got {getattr(eta, 'shape', eta)}, "
                         f"{getattr(mu, 'shape', mu)}, {getattr(sigma, 'shape', sigma)}")
    check_number(beta, "beta (eq. 5)", 0.0, np.inf, open_high=True)
    if not np.all(sigma > 0):  # sigma = sqrt(var + eps_sigma) > 0; a 0 or NaN would give inf or NaN gradients
        raise ValueError(f"ucb_backward: expected sigma > 0 (eq. 5 with eps_sigma > 0), got {sigma}")
    d_ucb = as_f64(d_ucb, "ucb_backward d_ucb", eta.shape[1:])
    M = eta.shape[0]
    return d_ucb / M + (beta * d_ucb / sigma) * (eta - mu) / M


StateBox = tuple[np.ndarray, np.ndarray]
"""(low, high), each (n,): the box that predicted states are clipped to (entries may be -inf/inf)."""


def ucb_rollout(
    policy: Params,
    model: Params,
    value: Params,
    s0: np.ndarray,
    *,
    T: int,
    gamma: float,
    beta: float,
    eps_sigma: float,
    state_box: StateBox | None = None,
) -> tuple[Rollout, RolloutCache]:
    """Eqs. (2)-(5) for a batch of initial states s0 (B, n), on all M particles of `model`; predicted
    states clipped to `state_box` if given (see the module docstring)."""
    return _rollout(policy, model, value, s0, T, gamma, beta, eps_sigma, state_box, keep_cache=True)


def ucb_returns(
    policy: Params,
    model: Params,
    value: Params,
    s0: np.ndarray,
    *,
    T: int,
    gamma: float,
    beta: float,
    eps_sigma: float,
    state_box: StateBox | None = None,
) -> Rollout:
    """`ucb_rollout`'s numbers without its cache, for a rollout that is not differentiated (the value
    step's target): in the memory of one step instead of T steps (see `mlp.predict`)."""
    return _rollout(policy, model, value, s0, T, gamma, beta, eps_sigma, state_box, keep_cache=False)[0]


def _rollout(
    policy: Params, model: Params, value: Params, s0: np.ndarray, T: int, gamma: float, beta: float,
    eps_sigma: float, state_box: StateBox | None, *, keep_cache: bool,
) -> tuple[Rollout, RolloutCache | None]:
    check_int(T, "rollout horizon T", 1)
    check_number(gamma, "gamma (eq. 3)", 0.0, 1.0, open_high=True)
    s0 = as_f64(s0, "initial states s0", (None, policy["W0"].shape[-2]))
    check_rows(s0, "initial states s0")
    _check_networks(policy, model, value)
    if state_box is not None:
        state_box = _check_box(state_box, s0.shape[1])
    M = model["W0"].shape[0]
    s = np.broadcast_to(s0, (M, *s0.shape))
    eta = np.zeros(s.shape[:2])
    policy_caches, model_caches, inside = [], [], []
    for t in range(T):
        if keep_cache:
            a, p_cache = forward(policy, s)
            s, r, m_cache = model_step(model, s, a)
            policy_caches.append(p_cache)
            model_caches.append(m_cache)
        else:
            s, r = model_predict(model, s, predict(policy, s))
        if state_box is not None:
            if keep_cache:  # where s is inside the box: the clip's derivative, for BPTT
                inside.append((s >= state_box[0]) & (s <= state_box[1]))
            s = np.clip(s, *state_box)
        eta = eta + gamma**t * r
    v, v_cache = forward(value, s) if keep_cache else (predict(value, s), None)
    eta = eta + gamma**T * v[..., 0]
    mu, sigma, ucb = _ucb(eta, beta, eps_sigma)
    cache = None
    if keep_cache:
        cache = RolloutCache(tuple(policy_caches), tuple(model_caches), v_cache, gamma, beta, tuple(inside))
    return Rollout(eta, mu, sigma, ucb, float(ucb.mean()), v[..., 0]), cache


def _check_networks(policy: Params, model: Params, value: Params) -> None:
    # the shapes that `forward` cannot see (the model's output width is model_step's to check): a model that is
    # not stacked would broadcast its d_in axis as M, and a stacked policy or V would run one per particle
    if model["W0"].ndim != 3:
        raise ValueError(f"rollout model: expected M stacked particles, weights (M, d_in, d_out) (init_mlp(..., "
                         f"members=M)), got W0 of shape {model['W0'].shape}")
    for name, net in (("policy", policy), ("value", value)):
        if net["W0"].ndim != 2:
            raise ValueError(f"rollout {name}: expected one network shared by the particles (eq. 3), weights "
                             f"(d_in, d_out), got W0 of shape {net['W0'].shape}")
    check_one_output(value, "rollout value")


def _check_box(state_box: StateBox, n: int) -> StateBox:
    try:
        low, high = (np.asarray(bound, dtype=np.float64) for bound in state_box)
    except (TypeError, ValueError) as err:
        raise ValueError(f"state_box: expected (low, high), two arrays (n,), got {state_box!r:.80}") from err
    if low.shape != (n,) or high.shape != (n,) or not np.all(low <= high):  # also rejects NaN
        raise ValueError(f"state_box: expected low <= high, each of shape ({n},) (entries may be -inf/inf), got "
                         f"{low} and {high}")
    return low, high


def ucb_rollout_backward(
    policy: Params,
    model: Params,
    value: Params,
    out: Rollout,
    cache: RolloutCache,
    d_ucb: np.ndarray | None = None,
) -> tuple[Params, np.ndarray]:
    """BPTT through `ucb_rollout`: returns (dJ/d policy params, dJ/ds0 (B, n)).

    With `d_ucb` (B,) given, returns the VJP of sum_b d_ucb_b * ucb_b instead of J = mean(ucb).
    """
    T = len(cache.model)
    if d_ucb is None:
        d_ucb = np.full(out.ucb.shape, 1.0 / out.ucb.shape[0])
    d_ucb = as_f64(d_ucb, "cotangent d_ucb", out.ucb.shape)
    d_eta = ucb_backward(out.eta, out.mu, out.sigma, cache.beta, d_ucb)
    # the models and V are not trained by J: only their input gradients are computed
    ds = input_backward(value, cache.value, (cache.gamma**T * d_eta)[..., None])
    grads = {key: np.zeros_like(policy[key]) for key in trainable_keys(policy)}
    for t in range(T - 1, -1, -1):
        if cache.inside:
            ds = ds * cache.inside[t]  # through the clip of s_{t+1} (0 where a bound was applied)
        ds, da = model_step_input_backward(model, cache.model[t], ds, cache.gamma**t * d_eta)
        p_grads, ds_policy = backward(policy, cache.policy[t], da)
        ds = ds + ds_policy
        grads = {key: grads[key] + p_grads[key] for key in grads}
    return grads, ds.sum(axis=0)
