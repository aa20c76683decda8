"""V's output rescaling (value.rescale_value_output) changes the scaling, never the function; the
explained variance that shows whether V follows its targets at all (value.explained_variance); and the
loop gain of the optimistic value iteration (value.value_loop_gain)."""

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from dove_ref import mlp
from dove_ref.value import explained_variance, rescale_value_output, value_loop_gain


@given(
    seed=st.integers(0, 2**32 - 1),
    hidden=st.lists(st.integers(1, 8), min_size=0, max_size=2),
    activation=st.sampled_from(["tanh", "swish", "softplus"]),
    mean=st.floats(-1e3, 1e3),
    log_std=st.floats(-3, 3),
)
def test_rescaling_preserves_every_value(seed, hidden, activation, mean, log_std):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(1, 5))
    value = mlp.init_mlp(rng, (n, *hidden, 1), hidden_activation=activation,
                         out_mean=rng.normal(size=1) * 10, out_std=rng.uniform(0.1, 10, size=1))
    value = {**value, **{k: v + rng.normal(size=v.shape) for k, v in value.items() if k[0] == "b"}}
    x = rng.normal(size=(20, n))
    before = mlp.forward(value, x)[0]
    rescaled = rescale_value_output(value, mean, 10.0**log_std)
    after = mlp.forward(rescaled, x)[0]
    assert rescaled["out_mean"][0] == mean and rescaled["out_std"][0] == 10.0**log_std
    scale = max(np.abs(before).max(), abs(mean), 1.0)
    assert np.abs(after - before).max() <= 1e-12 * scale


def test_rescaling_rejects_a_bad_scale():
    value = mlp.init_mlp(np.random.default_rng(0), (2, 4, 1), hidden_activation="tanh")
    for mean, std in [(0.0, 0.0), (0.0, -1.0), (np.nan, 1.0), (0.0, np.inf), (np.array([1.0, 2.0]), 1.0), (0.0, "1")]:
        with pytest.raises(ValueError, match="rescale_value_output"):
            rescale_value_output(value, mean, std)


@given(seed=st.integers(0, 2**32 - 1), B=st.integers(2, 50), scale=st.floats(2.0, 1e3))
def test_explained_variance_is_one_for_a_perfect_fit_and_zero_for_a_flat_v(seed, B, scale):
    rng = np.random.default_rng(seed)
    target = scale * rng.normal(size=B)
    target = target / max(target.std(), 1e-300) * scale  # std exactly scale (>= the floor of 1)
    assert explained_variance(target.copy(), target, 1.0) == 1.0
    assert abs(explained_variance(np.full(B, target.mean()), target, 1.0)) < 1e-12
    noise = rng.normal(size=B)
    expected = 1.0 - np.mean((noise - noise.mean()) ** 2) / target.std() ** 2
    assert np.isclose(explained_variance(target + noise, target, 1.0), expected, rtol=1e-12, atol=1e-12)


def test_explained_variance_uses_the_floor_for_constant_targets_and_checks_shapes():
    assert explained_variance(np.array([1.0, 3.0]), np.array([2.0, 2.0]), 2.0) == 1.0 - 1.0 / 4.0
    with pytest.raises(ValueError, match="one shape"):
        explained_variance(np.zeros(3), np.zeros(4), 1.0)


@given(seed=st.integers(0, 2**32 - 1), M=st.integers(1, 6), B=st.integers(1, 10), scale=st.floats(-3.0, 3.0),
       discount=st.floats(0.0, 1.0), beta=st.floats(0.0, 5.0))
def test_the_loop_gain_is_the_least_squares_factor_of_the_optimistic_target(seed, M, B, scale, discount, beta):
    """V(s_T,i) = scale V(s0) + d_i with sum_i d_i = 0 and std_i d = |V(s0)| (particles about the mean):
    the target is discount (scale + beta) V(s0) exactly where V(s0) > 0, and the gain discount (scale +
    beta) when V(s0) > 0 throughout; beta = 0 leaves discount * scale."""
    rng = np.random.default_rng(seed)
    v0 = rng.uniform(0.5, 3.0, B)
    # +1, -1, ... about the mean (odd M: one particle at it), scaled so that std_i d = |v0|; M = 1: d = 0
    signs = np.concatenate([np.zeros(M % 2), np.resize([1.0, -1.0], M - M % 2)])
    if M > 1:
        signs = signs / signs.std()
    v_T = scale * v0 + signs[:, None] * v0
    expected = discount * (scale + (beta if M > 1 else 0.0))
    np.testing.assert_allclose(value_loop_gain(v0, v_T, discount, beta), expected, rtol=1e-12, atol=1e-12)


def test_the_loop_gain_of_a_zero_value_is_nan_and_wrong_shapes_are_rejected():
    assert np.isnan(value_loop_gain(np.zeros(3), np.ones((2, 3)), 0.9, 2.0))
    with pytest.raises(ValueError, match=r"expected v0 \(B,\) and v_T \(M, B\), got \(3,\), \(2, 4\)"):
        value_loop_gain(np.ones(3), np.ones((2, 4)), 0.9, 2.0)
