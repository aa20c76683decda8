"""The vectorised ensemble rollout (`rollout.ucb_rollout`) against a naive loop, and mock particles.

The loop is an independent implementation of eqs. (2)-(5): per particle i, per initial state b, per
step t it calls `mlp.forward` on member i's own weights (W[i], b[i]) and on one state at a time, and
aggregates with plain Python sums. The mock particles (mbrl-lib style) have outputs that identify them,
so the ensemble indexing, the mean (1/M) and the population std (1/M, not 1/(M - 1)) of eq. (4) are
checked against closed forms.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import example, given
from hypothesis import strategies as st

from dove_ref.mlp import forward, init_mlp, trainable_keys
from dove_ref.rollout import ucb_returns, ucb_rollout
from tests.builders import HIDDEN_ACTIVATIONS, dims, hidden_sizes, random_networks, seeds


def member(model: dict, i: int) -> dict:
    """Particle i of an ensemble-stacked model as a single network: W[i] (d_in, d_out), b[i, 0] (d_out,)."""
    keys = trainable_keys(model)
    return {k: (v[i, 0] if k[0] == "b" else v[i]) if k in keys else v for k, v in model.items()}


def naive_rollout(policy, model, value, s0, *, T, gamma, beta, eps_sigma, state_box=None):
    """eta (M, B), mu, sigma, ucb (B,) of eqs. (3)-(5) and the terminal values V(s_T) (M, B), one
    particle, one state, one step at a time; each predicted state clipped to state_box = (low, high) if given."""
    M, (B, n) = model["W0"].shape[0], s0.shape
    eta, v_T = np.zeros((M, B)), np.zeros((M, B))
    for i in range(M):
        g_i = member(model, i)
        for b in range(B):
            s, ret = s0[b].copy(), 0.0
            for t in range(T):
                a = forward(policy, s)[0]
                y = forward(g_i, np.concatenate([s, a]))[0]  # [s' - s, r]
                ret += gamma**t * y[n]
                s = s + y[:n]
                if state_box is not None:
                    s = np.array([min(max(x, lo), hi) for x, lo, hi in zip(s, *state_box, strict=True)])
            v_T[i, b] = forward(value, s)[0][0]
            eta[i, b] = ret + gamma**T * v_T[i, b]
    mu, sigma = np.zeros(B), np.zeros(B)
    for b in range(B):
        mu[b] = sum(eta[i, b] for i in range(M)) / M
        sigma[b] = math.sqrt(sum((eta[i, b] - mu[b]) ** 2 for i in range(M)) / M + eps_sigma)
    return eta, mu, sigma, mu + beta * sigma, v_T


def assert_close(actual: np.ndarray | float, desired: np.ndarray | float) -> None:
    """Each entry within 1e-12 of itself or of the array's largest entry (an exact 0 must be 0): an entry that is
    the small remainder of a cancellation carries the rounding of terms larger than itself."""
    scale = float(np.abs(desired).max(initial=0.0))
    np.testing.assert_allclose(actual, desired, rtol=1e-12, atol=1e-12 * scale)


@given(
    seed=seeds, n=dims, m=dims, hidden=hidden_sizes,
    acts=st.tuples(*(st.sampled_from(HIDDEN_ACTIVATIONS),) * 3),
    M=st.integers(1, 5), B=st.integers(1, 6), T=st.integers(1, 5),
    gamma=st.floats(0.0, 0.999), beta=st.one_of(st.just(0.0), st.floats(0.0, 5.0)),
    eps_sigma=st.sampled_from([1e-8, 1e-4]), boxed=st.booleans(),
)
# found by the thorough profile: V(s_T) at [0, 0] is -8.6e-5 in an array whose largest entry is 0.55, and the two
# summation orders differ by 1.1e-16 there, 4.5e-12 of the entry
@example(seed=1529, n=2, m=4, hidden=(4, 4), acts=("tanh", "swish", "tanh"), M=4, B=2, T=2, gamma=0.0, beta=0.0,
         eps_sigma=1e-8, boxed=False)
def test_vectorised_rollout_equals_naive_loop(seed, n, m, hidden, acts, M, B, T, gamma, beta, eps_sigma, boxed):
    """With boxed, predicted states are clipped to a box with bounds at +-0.5 in some dimensions (others
    unbounded, as an observation Box may be)."""
    rng = np.random.default_rng(seed)
    policy, model, value = random_networks(rng, n, m, M, hidden, acts)
    s0 = rng.standard_normal((B, n))
    bounded = rng.random(n) < 0.7
    box = (np.where(bounded, -0.5, -np.inf), np.where(bounded, 0.5, np.inf)) if boxed else None
    kw = {"T": T, "gamma": gamma, "beta": beta, "eps_sigma": eps_sigma, "state_box": box}
    out, _ = ucb_rollout(policy, model, value, s0, **kw)
    eta, mu, sigma, ucb, v_T = naive_rollout(policy, model, value, s0, **kw)
    assert out.eta.shape == out.v_T.shape == (M, B) and out.mu.shape == out.sigma.shape == out.ucb.shape == (B,)
    for actual, desired in ((out.eta, eta), (out.mu, mu), (out.sigma, sigma), (out.ucb, ucb), (out.v_T, v_T)):
        assert_close(actual, desired)
    np.testing.assert_allclose(out.J, sum(ucb) / B, rtol=1e-12, atol=1e-12 * float(np.abs(ucb).max()))
    # the cache-free rollout of the value step's target computes the same numbers, bit for bit
    plain = ucb_returns(policy, model, value, s0, **kw)
    for name in ("eta", "mu", "sigma", "ucb", "v_T"):
        np.testing.assert_array_equal(getattr(plain, name), getattr(out, name), err_msg=name)
    assert plain.J == out.J


def mock_particles(M: int, n: int, m: int, rewards: np.ndarray, deltas: np.ndarray) -> dict:
    """An ensemble whose particle i ignores (s, a) and predicts s' - s = deltas[i], r = rewards[i].

    No hidden layer and zero weights: the output is the bias b0[i] = [deltas[i], rewards[i]]; the
    normalisers are the identity so the bias is the prediction."""
    model = init_mlp(np.random.default_rng(0), (n + m, n + 1), hidden_activation="tanh", members=M)
    model["W0"] = np.zeros_like(model["W0"])
    model["b0"] = np.concatenate([deltas, rewards[:, None]], axis=1)[:, None, :]
    return model


@pytest.mark.parametrize("M", [1, 2, 3, 5])
@pytest.mark.parametrize("T", [1, 3])
def test_mock_particles_identify_indexing_mean_and_population_std(M, T):
    """Particle i: reward i, state moves by 0.5 i per step along dim 0, V(s) = 2 s_0 (linear value).

    eta_i = i (1 - gamma^T) / (1 - gamma) + gamma^T 2 (s0_0 + 0.5 i T) = c0 + c1 i, so
    mu = c0 + c1 (M - 1) / 2 and the population variance (1/M) is c1^2 (M^2 - 1) / 12
    (the 1/(M - 1) estimator would give c1^2 M (M + 1) / 12)."""
    n, m, gamma, beta, eps_sigma = 2, 1, 0.9, 1.5, 1e-8
    idx = np.arange(M, dtype=np.float64)
    deltas = np.zeros((M, n))
    deltas[:, 0] = 0.5 * idx
    model = mock_particles(M, n, m, rewards=idx, deltas=deltas)
    value = init_mlp(np.random.default_rng(1), (n, 1), hidden_activation="tanh")
    value["W0"] = np.array([[2.0], [0.0]])
    policy = init_mlp(np.random.default_rng(2), (n, 3, m), hidden_activation="tanh", output_activation="tanh")
    s0 = np.array([[0.3, -1.0], [-2.0, 4.0]])
    out, _ = ucb_rollout(policy, model, value, s0, T=T, gamma=gamma, beta=beta, eps_sigma=eps_sigma)

    G = (1.0 - gamma**T) / (1.0 - gamma)
    c0 = 2.0 * gamma**T * s0[:, 0]  # (B,)
    c1 = G + gamma**T * 2.0 * 0.5 * T
    np.testing.assert_allclose(out.eta, c0[None, :] + c1 * idx[:, None], rtol=1e-13)  # row i is particle i
    np.testing.assert_allclose(out.mu, c0 + c1 * (M - 1) / 2.0, rtol=1e-13)
    np.testing.assert_allclose(out.sigma, np.sqrt(c1**2 * (M**2 - 1) / 12.0 + eps_sigma), rtol=1e-13)
    np.testing.assert_allclose(out.ucb, out.mu + beta * out.sigma, rtol=1e-15)


def test_mock_two_particles_literal_numbers():
    """M = 2, T = 1, V = 0: rewards 0 and 1 give eta = [0, 1], mu = 0.5 and sigma = sqrt(0.25 + eps_sigma);
    the sample std would be sqrt(0.5)."""
    model = mock_particles(2, 1, 1, rewards=np.array([0.0, 1.0]), deltas=np.zeros((2, 1)))
    value = init_mlp(np.random.default_rng(0), (1, 1), hidden_activation="tanh", last_layer_scale=0.0)
    policy = init_mlp(np.random.default_rng(0), (1, 1), hidden_activation="tanh", output_activation="tanh")
    out, _ = ucb_rollout(policy, model, value, np.array([[0.7]]), T=1, gamma=0.5, beta=2.0, eps_sigma=1e-8)
    np.testing.assert_array_equal(out.eta, [[0.0], [1.0]])
    assert out.mu[0] == 0.5
    assert out.sigma[0] == pytest.approx(math.sqrt(0.25 + 1e-8), rel=1e-15)
    assert out.ucb[0] == pytest.approx(0.5 + 2.0 * math.sqrt(0.25 + 1e-8), rel=1e-15)


def test_every_particle_sees_its_own_state_sequence():
    """Particle i moves its state by i per step (the action is ignored) and rewards the state it is in,
    r_{i,t} = s_{i,t}, so eta_i says which trajectory particle i followed: s_{i,t} = s0 + i t,
    eta_i = sum_t gamma^t (s0 + i t)."""
    M, T, gamma = 4, 3, 0.8
    model = init_mlp(np.random.default_rng(0), (2, 2), hidden_activation="identity", members=M)
    # input [s, a]; outputs [s' - s, r]: s' - s = i (bias), r = s (weight 1 from s)
    model["W0"] = np.zeros((M, 2, 2))
    model["W0"][:, 0, 1] = 1.0
    model["b0"] = np.stack([np.array([[float(i), 0.0]]) for i in range(M)])
    policy = init_mlp(np.random.default_rng(0), (1, 1), hidden_activation="tanh", output_activation="tanh")
    value = init_mlp(np.random.default_rng(0), (1, 1), hidden_activation="tanh", last_layer_scale=0.0)
    s0 = np.array([[0.25], [-1.0], [3.0]])
    out, _ = ucb_rollout(policy, model, value, s0, T=T, gamma=gamma, beta=0.0, eps_sigma=1e-8)
    expected = np.array([[sum(gamma**t * (s0[b, 0] + i * t) for t in range(T)) for b in range(3)] for i in range(M)])
    np.testing.assert_allclose(out.eta, expected, rtol=1e-14)
