"""One network definition for every network of DOVE: the model ensemble, the policy and the value.

An MLP is a record of arrays (a flat dict, so it saves as `.npz` and maps 1:1 onto the oracle's keys):

    W0..Wk       weights, (d_in, d_out) single or (M, d_in, d_out) ensemble-stacked, applied as x @ W
    b0..bk       biases, (d_out,) single or (M, 1, d_out) ensemble-stacked
    in_mean, in_std      input normalisation, (d_in,)
    out_mean, out_std    output scaling, (d_out,)
    hidden_activation, output_activation   0-d string arrays naming entries of ACTIVATIONS

    y = out_mean + out_std * g_out(f(... f(u @ W0 + b0) ...) @ Wk + bk),    u = (x - in_mean) / in_std

The policy uses g_out = tanh with out_mean, out_std = centre and half-range of the action box, so its
actions lie in the box by construction; the models and the value function use the identity.
A single network accepts x of shape (..., d_in); an ensemble takes x of shape (M, B, d_in).
"""

from __future__ import annotations

import itertools
from collections.abc import Callable
from typing import NamedTuple

import numpy as np

from dove_ref.normalizer import normalize_backward, normalize_forward

Params = dict[str, np.ndarray]


def _sigmoid(z: np.ndarray) -> np.ndarray:
    # accurate in both tails; exp(-z) overflowing to inf for z < -709 correctly gives 0
    with np.errstate(over="ignore"):
        return 1.0 / (1.0 + np.exp(-z))


class Activation(NamedTuple):
    """An elementwise function and its derivative, written in terms of its input z and output y."""

    f: Callable[[np.ndarray], np.ndarray]
    df: Callable[[np.ndarray, np.ndarray], np.ndarray]


ACTIVATIONS: dict[str, Activation] = {
    "tanh": Activation(np.tanh, lambda z, y: 1.0 - y * y),
    # swish / SiLU: y = z s(z), y' = s + y (1 - s)
    "swish": Activation(lambda z: z * _sigmoid(z), lambda z, y: (s := _sigmoid(z)) + y * (1.0 - s)),
    "softplus": Activation(lambda z: np.logaddexp(0.0, z), lambda z, y: _sigmoid(z)),
    "relu": Activation(lambda z: np.maximum(z, 0.0), lambda z, y: (z > 0.0).astype(np.float64)),
    "identity": Activation(lambda z: z, lambda z, y: np.ones_like(z)),
}


class MLPCache(NamedTuple):
    """What backward needs: each layer's input (inputs[0] is the normalised x), pre-activation, output."""

    inputs: tuple[np.ndarray, ...]
    pre: tuple[np.ndarray, ...]
    out: np.ndarray


def n_layers(params: Params) -> int:
    """Number of affine layers (k + 1 for weights W0..Wk)."""
    return sum(1 for key in params if key[0] == "W" and key[1:].isdigit())


def trainable_keys(params: Params) -> list[str]:
    """['W0', 'b0', 'W1', 'b1', ...]: the keys that backward returns gradients for."""
    return [f"{p}{i}" for i in range(n_layers(params)) for p in "Wb"]


def activation_names(params: Params) -> tuple[str, str]:
    """(hidden, output) activation names."""
    return str(params["hidden_activation"]), str(params["output_activation"])


def init_mlp(
    rng: np.random.Generator,
    sizes: tuple[int, ...],
    *,
    hidden_activation: str,
    output_activation: str = "identity",
    members: int | None = None,
    last_layer_scale: float = 1.0,
    in_mean: np.ndarray | None = None,
    in_std: np.ndarray | None = None,
    out_mean: np.ndarray | None = None,
    out_std: np.ndarray | None = None,
) -> Params:
    """A new MLP with layer sizes `sizes` = (d_in, h1, ..., d_out).

    Weights ~ U(-1/sqrt(d_in), 1/sqrt(d_in)) (PyTorch's nn.Linear bound), biases 0; the last layer's
    weights are multiplied by `last_layer_scale` (a small value makes the initial output nearly
    constant). `members=M` stacks M independently drawn networks on axis 0.
    """
    for name in (hidden_activation, output_activation):
        if name not in ACTIVATIONS:
            raise ValueError(f"unknown activation {name!r}; expected one of {sorted(ACTIVATIONS)}")
    if len(sizes) < 2 or any(int(s) < 1 for s in sizes):
        raise ValueError(f"sizes: expected (d_in, ..., d_out) with every size >= 1, got {sizes}")
    lead = () if members is None else (members,)
    params: Params = {}
    for i, (d_in, d_out) in enumerate(itertools.pairwise(sizes)):
        bound = 1.0 / np.sqrt(d_in)
        W = rng.uniform(-bound, bound, size=(*lead, d_in, d_out))
        params[f"W{i}"] = W * last_layer_scale if i == len(sizes) - 2 else W
        params[f"b{i}"] = np.zeros((*lead, 1, d_out) if members is not None else (d_out,))
    d_in, d_out = sizes[0], sizes[-1]
    params["in_mean"] = np.zeros(d_in) if in_mean is None else np.asarray(in_mean, np.float64)
    params["in_std"] = np.ones(d_in) if in_std is None else np.asarray(in_std, np.float64)
    params["out_mean"] = np.zeros(d_out) if out_mean is None else np.asarray(out_mean, np.float64)
    params["out_std"] = np.ones(d_out) if out_std is None else np.asarray(out_std, np.float64)
    params["hidden_activation"] = np.array(hidden_activation)
    params["output_activation"] = np.array(output_activation)
    return params


def _check_input(params: Params, x: np.ndarray) -> None:
    W0 = params["W0"]
    if x.shape[-1:] != W0.shape[-2:-1]:
        raise ValueError(f"mlp input: expected last axis of size {W0.shape[-2]}, got shape {x.shape}")
    if W0.ndim == 3 and (x.ndim != 3 or x.shape[0] != W0.shape[0]):
        raise ValueError(f"ensemble input: expected shape ({W0.shape[0]}, B, {W0.shape[1]}), got {x.shape}")


def forward(params: Params, x: np.ndarray) -> tuple[np.ndarray, MLPCache]:
    """y = out_mean + out_std * g_out(...), see the module docstring. x (..., d_in) -> y (..., d_out)."""
    _check_input(params, x)
    hidden_name, output_name = activation_names(params)
    k = n_layers(params) - 1
    h = normalize_forward(x, params["in_mean"], params["in_std"])
    inputs, pre = [], []
    for i in range(k + 1):
        inputs.append(h)
        z = h @ params[f"W{i}"] + params[f"b{i}"]
        pre.append(z)
        h = ACTIVATIONS[output_name if i == k else hidden_name].f(z)
    y = params["out_mean"] + params["out_std"] * h
    return y, MLPCache(inputs=tuple(inputs), pre=tuple(pre), out=h)


def _weight_grad(x: np.ndarray, dz: np.ndarray, W: np.ndarray) -> np.ndarray:
    if W.ndim == 3:  # ensemble: one (d_in, d_out) gradient per member
        return np.swapaxes(x, -1, -2) @ dz
    return x.reshape(-1, x.shape[-1]).T @ dz.reshape(-1, dz.shape[-1])


def _bias_grad(dz: np.ndarray, b: np.ndarray) -> np.ndarray:
    if b.ndim == 3:
        return dz.sum(axis=-2, keepdims=True)
    return dz.reshape(-1, dz.shape[-1]).sum(axis=0)


def backward(params: Params, cache: MLPCache, dy: np.ndarray) -> tuple[Params, np.ndarray]:
    """Vector-Jacobian product: dy (..., d_out) -> ({'W0': dW0, 'b0': db0, ...}, dx (..., d_in))."""
    hidden_name, output_name = activation_names(params)
    k = n_layers(params) - 1
    grads: Params = {}
    dh = dy * params["out_std"]
    for i in range(k, -1, -1):
        act = ACTIVATIONS[output_name if i == k else hidden_name]
        y_i = cache.out if i == k else cache.inputs[i + 1]
        dz = dh * act.df(cache.pre[i], y_i)
        W = params[f"W{i}"]
        grads[f"W{i}"] = _weight_grad(cache.inputs[i], dz, W)
        grads[f"b{i}"] = _bias_grad(dz, params[f"b{i}"])
        dh = dz @ np.swapaxes(W, -1, -2)
    dx = normalize_backward(dh, params["in_std"])
    return {key: grads[key] for key in trainable_keys(params)}, dx
