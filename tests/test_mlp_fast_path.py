"""mlp's fast path (bias and activation in place, on cache-sized blocks; weight or input gradients skipped
where they are not needed) gives bit-for-bit the whole-array expressions that define it, with one thread and
with several (`blocks.set_threads`). The benchmark (tests/test_benchmark.py) times that path."""

from __future__ import annotations

import numpy as np
import pytest

from dove_ref import mlp
from dove_ref.normalizer import normalize_backward
from tests.builders import elementwise_threads, reference_forward


def reference_backward(params, cache, dy):
    hidden, output = mlp.activation_names(params)
    inputs, pre, out = cache
    k = mlp.n_layers(params) - 1
    grads, dh = {}, dy * params["out_std"]
    for i in range(k, -1, -1):
        y_i = out if i == k else inputs[i + 1]
        dz = dh * mlp.ACTIVATIONS[output if i == k else hidden].df(pre[i], y_i)
        W = params[f"W{i}"]
        if W.ndim == 3:
            grads[f"W{i}"] = np.swapaxes(inputs[i], -1, -2) @ dz
            grads[f"b{i}"] = dz.sum(axis=-2, keepdims=True)
        else:
            grads[f"W{i}"] = inputs[i].reshape(-1, inputs[i].shape[-1]).T @ dz.reshape(-1, dz.shape[-1])
            grads[f"b{i}"] = dz.reshape(-1, dz.shape[-1]).sum(axis=0)
        dh = dz @ np.swapaxes(W, -1, -2)
    return grads, normalize_backward(dh, params["in_std"])


@pytest.mark.parametrize("name", sorted(mlp.ACTIVATIONS))
def test_an_activation_without_an_in_place_derivative_keeps_z(name):
    """backward's fallback is df(kept, y), right only if the cache kept z itself."""
    act, z = mlp.ACTIVATIONS[name], np.linspace(-3.0, 3.0, 7)
    assert act.vjp_into is not None or act.keep(z) is z


@pytest.mark.parametrize("hidden", sorted(mlp.ACTIVATIONS))
@pytest.mark.parametrize(
    ("members", "shape", "width"),
    [(None, (5,), 13), (None, (37, 5), 13), (None, (3, 200, 5), 200), (4, (4, 37, 5), 13), (2, (2, 700, 5), 64)],
)
@pytest.mark.parametrize("threads", [1, 3])
def test_fast_forward_and_backward_are_bit_identical_to_the_definitions(hidden, members, shape, width, threads):
    """Includes arrays of several blocks, the last one partial (700 x 64 per member, 600 x 200), done by
    one thread or shared among three (`blocks.set_threads`)."""
    with elementwise_threads(threads):
        check_bit_identical(hidden, members, shape, width)


def check_bit_identical(hidden, members, shape, width):
    rng = np.random.default_rng(7)
    params = mlp.init_mlp(rng, (5, width, width, 3), hidden_activation=hidden, output_activation="tanh",
                          members=members, in_mean=rng.normal(size=5), in_std=rng.uniform(0.5, 2, 5),
                          out_mean=rng.normal(size=3), out_std=rng.uniform(0.5, 2, 3))
    for key in mlp.trainable_keys(params):
        params[key] = rng.normal(size=params[key].shape) / (np.sqrt(params[key].shape[-2]) if key[0] == "W" else 2)
    x = 3.0 * rng.standard_normal(shape)
    x_before = x.copy()
    y, cache = mlp.forward(params, x)
    y_ref, cache_ref = reference_forward(params, x)
    assert np.array_equal(y, y_ref)
    assert all(np.array_equal(a, b) for a, b in zip(cache.inputs, cache_ref[0], strict=True))
    assert np.array_equal(cache.out, cache_ref[2])
    acts = [mlp.ACTIVATIONS[name] for name in [hidden] * (len(cache.kept) - 1) + ["tanh"]]
    for kept, z, act in zip(cache.kept, cache_ref[1], acts, strict=True):  # what backward keeps of z
        assert (kept is None) if not act.keeps() else np.array_equal(kept, act.keep(z))
    dy = rng.standard_normal(y.shape)
    dy_before = dy.copy()
    grads, dx = mlp.backward(params, cache, dy)
    grads_ref, dx_ref = reference_backward(params, cache_ref, dy)
    assert np.array_equal(dx, dx_ref)
    assert list(grads) == mlp.trainable_keys(params)
    assert all(np.array_equal(grads[k], grads_ref[k]) for k in grads)
    assert all(np.array_equal(mlp.param_backward(params, cache, dy)[k], grads_ref[k]) for k in grads)
    assert np.array_equal(mlp.input_backward(params, cache, dy), dx_ref)
    assert np.array_equal(x, x_before) and np.array_equal(dy, dy_before)  # inputs are not modified
