"""The one network definition (`mlp`) and the normaliser: forward formula, gradients, input errors.

Gradients are checked against central differences with random cotangents, w.r.t. every trainable key
and the input, for every hidden activation and both output activations, for single networks (x with
0, 1 or 2 leading axes and 2-d weights, as the policy and value are applied inside rollouts) and for
ensemble-stacked networks (x (M, B, d_in), 3-d weights).
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import assume, given
from hypothesis import strategies as st

from dove_ref import mlp
from dove_ref.normalizer import fit_normalizer, normalize_backward, normalize_forward
from tests.builders import HIDDEN_ACTIVATIONS, OUTPUT_ACTIVATIONS, KinkWatch, dims, hidden_sizes, random_mlp, seeds
from tests.gradcheck import FD, assert_grad_close, fd_scale_floor, numerical_param_vjp, numerical_vjp


def check_mlp_gradients(params: mlp.Params, x: np.ndarray, rng: np.random.Generator) -> None:
    """backward's VJP w.r.t. every trainable key and x equals central differences, random dy.

    relu: examples whose stencil crosses a kink (any hidden pre-activation changes sign) are rejected.
    The three-point stencil with h = 1e-6 is not enough: a width-1 hidden layer can leave W0 a gradient
    of 1e-4 next to outputs of O(1), and rounding then shows at the 1e-6 relative level. Gradients are
    compared at a scale of at least FD_RESOLUTION * sum |dy y| (see tests/gradcheck.py)."""
    act = str(params["hidden_activation"])
    y, cache = mlp.forward(params, x)
    dy = rng.standard_normal(y.shape)
    grads, dx = mlp.backward(params, cache, dy)
    watch = KinkWatch([(cache, act)])

    def f(p, x_):
        y_, cache_ = mlp.forward(p, x_)
        watch.see([(cache_, act)])
        return y_

    numeric = {k: numerical_param_vjp(lambda p: f(p, x), params, k, dy, **FD) for k in mlp.trainable_keys(params)}
    numeric_x = numerical_vjp(lambda z: f(params, z), x, dy, **FD)
    assume(not watch.crossed)
    floor = fd_scale_floor(dy, y)  # only matters for a saturated width-1 layer's ~1e-6 gradients
    assert sorted(grads) == sorted(mlp.trainable_keys(params))
    for key in mlp.trainable_keys(params):
        assert grads[key].shape == params[key].shape, key
        assert_grad_close(grads[key], numeric[key], f"d/d{key}", scale_floor=floor)
    assert dx.shape == x.shape
    assert_grad_close(dx, numeric_x, "d/dx", scale_floor=floor)
    # the one-sided variants (for losses and for untrained networks) compute the same numbers
    only_params = mlp.param_backward(params, cache, dy)
    assert sorted(only_params) == sorted(grads)
    for key in grads:
        np.testing.assert_array_equal(only_params[key], grads[key])
    np.testing.assert_array_equal(mlp.input_backward(params, cache, dy), dx)


@pytest.mark.parametrize("output_activation", OUTPUT_ACTIVATIONS)
@pytest.mark.parametrize("hidden_activation", HIDDEN_ACTIVATIONS)
@given(
    seed=seeds,
    d_in=dims,
    d_out=dims,
    hidden=hidden_sizes,
    lead=st.lists(st.integers(1, 3), max_size=2).map(tuple),
)
def test_single_network_gradients(hidden_activation, output_activation, seed, d_in, d_out, hidden, lead):
    rng = np.random.default_rng(seed)
    params = random_mlp(rng, (d_in, *hidden, d_out), hidden_activation, output_activation)
    x = rng.standard_normal((*lead, d_in))
    check_mlp_gradients(params, x, rng)


@pytest.mark.parametrize("output_activation", OUTPUT_ACTIVATIONS)
@pytest.mark.parametrize("hidden_activation", HIDDEN_ACTIVATIONS)
@given(seed=seeds, d_in=dims, d_out=dims, hidden=hidden_sizes, M=st.integers(1, 5), B=st.integers(1, 6))
def test_ensemble_network_gradients(hidden_activation, output_activation, seed, d_in, d_out, hidden, M, B):
    rng = np.random.default_rng(seed)
    params = random_mlp(rng, (d_in, *hidden, d_out), hidden_activation, output_activation, members=M)
    assert params["W0"].shape == (M, d_in, hidden[0]) and params["b0"].shape == (M, 1, hidden[0])
    x = rng.standard_normal((M, B, d_in))
    check_mlp_gradients(params, x, rng)


@pytest.mark.parametrize("output_activation", OUTPUT_ACTIVATIONS)
@given(seed=seeds, d_in=dims, d_out=dims, M=st.integers(1, 5), B=st.integers(1, 6), ensemble=st.booleans())
def test_a_network_without_hidden_layers_has_exact_gradients(output_activation, seed, d_in, d_out, M, B, ensemble):
    """Config(policy_hidden=()) is accepted: x @ W0 + b0 goes straight to the output activation, and the
    backward loop runs once, through it alone."""
    rng = np.random.default_rng(seed)
    params = random_mlp(rng, (d_in, d_out), "tanh", output_activation, members=M if ensemble else None)
    assert mlp.n_layers(params) == 1
    check_mlp_gradients(params, rng.standard_normal((M, B, d_in) if ensemble else (B, d_in)), rng)


@given(seed=seeds, d_in=dims, d_out=dims, hidden=hidden_sizes)
def test_forward_matches_the_documented_formula(seed, d_in, d_out, hidden):
    """y = out_mean + out_std * tanh(... swish(u @ W0 + b0) ...), u = (x - in_mean) / in_std, written out."""
    rng = np.random.default_rng(seed)
    params = random_mlp(rng, (d_in, *hidden, d_out), "swish", "tanh")
    x = rng.standard_normal((3, d_in))
    h = (x - params["in_mean"]) / params["in_std"]
    k = len(hidden)
    for i in range(k + 1):
        z = h @ params[f"W{i}"] + params[f"b{i}"]
        h = np.tanh(z) if i == k else z / (1.0 + np.exp(-z))
    expected = params["out_mean"] + params["out_std"] * h
    np.testing.assert_allclose(mlp.forward(params, x)[0], expected, rtol=1e-12, atol=1e-14)


FORMULAS = {  # each activation and its derivative, written out otherwise than in activations.py
    "tanh": (np.tanh, lambda z: 1.0 / np.cosh(z) ** 2),
    "swish": (lambda z: z / (1.0 + np.exp(-z)),
              lambda z: (1.0 + np.exp(-z) + z * np.exp(-z)) / (1.0 + np.exp(-z)) ** 2),
    "softplus": (lambda z: np.log1p(np.exp(z)), lambda z: 1.0 / (1.0 + np.exp(-z))),
    "relu": (lambda z: np.where(z > 0.0, z, 0.0), lambda z: np.where(z > 0.0, 1.0, 0.0)),  # relu'(0) = 0, as PyTorch
    "identity": (lambda z: z, np.ones_like),
}


def test_every_activation_and_derivative_matches_its_formula():
    """A consistent change of f and f' (a leaky relu, softplus - log 2) passes every finite-difference test; this
    holds each to its formula, the kinks included: relu'(0) = 0."""
    assert sorted(FORMULAS) == HIDDEN_ACTIVATIONS
    z = np.concatenate([np.linspace(-20.0, 20.0, 401), [0.0, -0.0, 1e-300, -1e-300]])
    for name, (f, df) in FORMULAS.items():
        act = mlp.ACTIVATIONS[name]
        y = act.f(z.copy())
        np.testing.assert_allclose(y, f(z), rtol=1e-13, atol=1e-300, err_msg=name)
        # atol: 1 - y y, tanh's derivative from its output, is 0 where y rounds to +-1 (|z| > 19)
        np.testing.assert_allclose(act.df(z.copy(), y), df(z), rtol=1e-12, atol=4e-16, err_msg=name)


@given(seed=seeds, d_in=dims, d_out=dims, hidden=hidden_sizes, M=st.integers(1, 5), B=st.integers(1, 6))
def test_ensemble_member_equals_single_network(seed, d_in, d_out, hidden, M, B):
    """Member i of a stacked ensemble is the single network with weights W[i], b[i, 0] (no mixing)."""
    rng = np.random.default_rng(seed)
    params = random_mlp(rng, (d_in, *hidden, d_out), "tanh", members=M)
    x = rng.standard_normal((M, B, d_in))
    y = mlp.forward(params, x)[0]
    for i in range(M):
        single = {k: (v[i, 0] if k[0] == "b" else v[i]) if k in mlp.trainable_keys(params) else v
                  for k, v in params.items()}
        np.testing.assert_allclose(y[i], mlp.forward(single, x[i])[0], rtol=1e-12, atol=1e-14)


@pytest.mark.parametrize("hidden_activation", HIDDEN_ACTIVATIONS)
@given(seed=seeds, d_in=dims, d_out=dims, hidden=hidden_sizes, M=st.integers(1, 5), B=st.integers(1, 6),
       ensemble=st.booleans(), output_activation=st.sampled_from(OUTPUT_ACTIVATIONS))
def test_predict_equals_forward_and_leaves_its_input_alone(
    hidden_activation, seed, d_in, d_out, hidden, M, B, ensemble, output_activation
):
    """`predict` (no cache, activations written over the pre-activations) gives forward's y bit for bit."""
    rng = np.random.default_rng(seed)
    params = random_mlp(rng, (d_in, *hidden, d_out), hidden_activation, output_activation,
                        members=M if ensemble else None)
    x = rng.standard_normal((M, B, d_in))
    x_copy = x.copy()
    np.testing.assert_array_equal(mlp.predict(params, x), mlp.forward(params, x)[0])
    np.testing.assert_array_equal(x, x_copy)
    with pytest.raises(ValueError, match=rf"mlp input: expected last axis of size {d_in}, got shape"):
        mlp.predict(params, np.zeros((M, B, d_in + 1)))


LAYOUTS = {  # the same values in other memory orders: what a caller's transpose or slice hands over
    "fortran": np.asfortranarray,
    "transposed view": lambda a: np.ascontiguousarray(np.swapaxes(a, 0, -1)).swapaxes(0, -1),
    "strided slice": lambda a: np.repeat(a, 2, axis=-2)[..., ::2, :],
}


@pytest.mark.parametrize("layout", LAYOUTS)
@given(seed=seeds, d_in=dims, d_out=dims, hidden=hidden_sizes, M=st.integers(1, 4), B=st.integers(1, 5),
       ensemble=st.booleans(), hidden_activation=st.sampled_from(HIDDEN_ACTIVATIONS),
       output_activation=st.sampled_from(OUTPUT_ACTIVATIONS))
def test_memory_order_of_x_and_dy_does_not_change_a_bit(
    layout, seed, d_in, d_out, hidden, M, B, ensemble, hidden_activation, output_activation
):
    """forward and backward give the same bits whatever the memory order of x and dy (backward's
    activation VJP works in place: a non-C-ordered dy once left the output activation's g' out)."""
    rng = np.random.default_rng(seed)
    params = random_mlp(rng, (d_in, *hidden, d_out), hidden_activation, output_activation,
                        members=M if ensemble else None)
    x = rng.standard_normal((M, B, d_in))
    y, cache = mlp.forward(params, x)
    dy = rng.standard_normal(y.shape)
    grads, dx = mlp.backward(params, cache, dy)
    y_other, cache_other = mlp.forward(params, LAYOUTS[layout](x))
    np.testing.assert_array_equal(y_other, y)
    for grads_other, dx_other in [mlp.backward(params, cache_other, LAYOUTS[layout](dy)),
                                  mlp.backward(params, cache, LAYOUTS[layout](dy))]:
        np.testing.assert_array_equal(dx_other, dx)
        for key in grads:
            np.testing.assert_array_equal(grads_other[key], grads[key], err_msg=key)


def test_activation_derivatives_at_extreme_inputs_are_finite():
    """Both paths: f and df, and the in-place f_into and vjp_into that mlp.forward and backward use where
    an activation has them, which must give the same numbers."""
    z = np.array([-1000.0, -50.0, -1.0, 0.0, 1.0, 50.0, 1000.0])
    for name, act in mlp.ACTIVATIONS.items():
        with np.errstate(invalid="raise", divide="raise"):  # no inf/inf or 0/0 on the way
            y = act.f(z)
            d = act.df(z, y)
            if act.f_into is not None:
                y_in_place, kept, tmp = z.copy(), np.empty_like(z) if act.keeps() else None, (z * 0, z * 0)
                act.f_into(y_in_place, kept, tmp)
                dh = np.ones_like(z)
                act.vjp_into(kept, y_in_place, dh, tmp)
                np.testing.assert_array_equal(y_in_place, y, err_msg=name)
                np.testing.assert_array_equal(dh, d, err_msg=name)
        assert np.all(np.isfinite(y)) and np.all(np.isfinite(d)), name


# --- the normaliser ------------------------------------------------------------------------------------


@given(seed=seeds, d=dims, lead=st.lists(st.integers(1, 3), max_size=2).map(tuple))
def test_normalize_gradient(seed, d, lead):
    rng = np.random.default_rng(seed)
    mean, std = rng.standard_normal(d), rng.uniform(0.1, 3.0, d)
    x = rng.standard_normal((*lead, d))
    du = rng.standard_normal(x.shape)
    numeric = numerical_vjp(lambda z: normalize_forward(z, mean, std), x, du)
    assert_grad_close(normalize_backward(du, std), numeric, "normalize d/dx")


@given(seed=seeds, D=st.integers(1, 20), d=dims, value=st.floats(-1e3, 1e3), floor=st.floats(1e-6, 10.0))
def test_fit_normalizer_constant_data_gives_the_floor(seed, D, d, value, floor):
    data = np.full((D, d), value)
    mean, std = fit_normalizer(data, floor)
    assert not np.any(np.isnan(mean)) and not np.any(np.isnan(std))
    np.testing.assert_array_equal(std, np.full(d, floor))
    np.testing.assert_allclose(mean, np.full(d, value), rtol=1e-12)
    u = normalize_forward(data, mean, std)
    assert np.all(np.isfinite(u)) and np.max(np.abs(u)) <= 1e-12 * max(1.0, abs(value)) / floor


@given(seed=seeds, D=st.integers(2, 20), d=dims)
def test_fit_normalizer_is_population_std_above_the_floor_and_per_dimension(seed, D, d):
    rng = np.random.default_rng(seed)
    data = rng.standard_normal((D, d)) * rng.uniform(1.0, 3.0, d)
    data[:, 0] = 7.0  # a constant dimension keeps its own floor
    floor = np.full(d, 1e-3)
    floor[0] = 0.25
    mean, std = fit_normalizer(data, floor)
    np.testing.assert_allclose(mean, data.sum(axis=0) / D, rtol=1e-12, atol=1e-15)
    population = np.sqrt(((data - data.sum(axis=0) / D) ** 2).sum(axis=0) / D)  # 1/D, not 1/(D-1)
    expected = np.maximum(population, floor)
    np.testing.assert_allclose(std, expected, rtol=1e-12)
    assert std[0] == 0.25


@pytest.mark.parametrize("data", [np.zeros((0, 2)), np.zeros(3), np.zeros((2, 2, 2))])
def test_fit_normalizer_rejects_bad_shapes(data):
    with pytest.raises(ValueError, match="non-empty"):
        fit_normalizer(data, 0.1)


@pytest.mark.parametrize("floor", [0.0, -1.0, np.array([0.1, 0.0])])
def test_fit_normalizer_rejects_non_positive_floor(floor):
    with pytest.raises(ValueError, match="floor"):
        fit_normalizer(np.ones((3, 2)), floor)


# --- bad input ------------------------------------------------------------------------------------------


def test_forward_rejects_wrong_input_shapes():
    rng = np.random.default_rng(0)
    single = random_mlp(rng, (3, 4, 2), "tanh")
    for x in [np.zeros(2), np.zeros((5, 4)), np.zeros((2, 5, 1)), np.zeros(())]:
        with pytest.raises(ValueError, match=r"mlp input: expected last axis of size 3"):
            mlp.forward(single, x)
    ensemble = random_mlp(rng, (3, 4, 2), "tanh", members=2)
    for x in [np.zeros((5, 3)), np.zeros((3, 5, 3)), np.zeros((1, 2, 5, 3))]:
        with pytest.raises(ValueError, match=r"ensemble input: expected shape \(2, B, 3\)"):
            mlp.forward(ensemble, x)
    with pytest.raises(ValueError, match="mlp input"):
        mlp.forward(ensemble, np.zeros((2, 5, 4)))


def test_init_mlp_rejects_bad_activation_and_sizes():
    rng = np.random.default_rng(0)
    with pytest.raises(ValueError, match="unknown activation 'gelu'"):
        mlp.init_mlp(rng, (2, 3, 1), hidden_activation="gelu")
    with pytest.raises(ValueError, match="unknown activation 'sigmoid'"):
        mlp.init_mlp(rng, (2, 3, 1), hidden_activation="tanh", output_activation="sigmoid")
    for sizes in [(2,), (2, 0, 1), (0, 3)]:
        with pytest.raises(ValueError, match="sizes"):
            mlp.init_mlp(rng, sizes, hidden_activation="tanh")
