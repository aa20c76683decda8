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

Speed: the matrix products are stacked `np.matmul` calls (BLAS); the bias, the activation and its
derivative are applied in place, on cache-sized blocks (`blocks`, optionally on several threads),
each activation written over its pre-activation; the cache keeps only what the derivative needs
(`activations.Activation.keep`: nothing for tanh, s(z) for swish). This gives the same bits as the
whole-array expressions, which remain the definitions.
"""

from __future__ import annotations

import itertools
from typing import NamedTuple

import numpy as np

from dove_ref.activations import ACTIVATIONS, Activation, Scratch
from dove_ref.blocks import as_lrd, for_blocks
from dove_ref.checks import as_f64, check_int, check_number, check_rng, is_int
from dove_ref.normalizer import normalize_backward, normalize_forward

Params = dict[str, np.ndarray]


class MLPCache(NamedTuple):
    """What backward needs: each layer's input (inputs[0] is the normalised x, inputs[i + 1] layer i's
    activation), what each layer's activation keeps of its pre-activation (`Activation.keep`, None for
    tanh and the identity), and the last layer's activation."""

    inputs: tuple[np.ndarray, ...]
    kept: tuple[np.ndarray | None, ...]
    out: np.ndarray


def layer_number(key: str) -> int | None:
    """i of a layer key W{i} or b{i} (i in ASCII digits, no leading zero), else None."""
    digits = key[1:]
    canonical = digits.isascii() and digits.isdigit() and (digits == "0" or digits[0] != "0")
    return int(digits) if key[:1] in ("W", "b") and canonical else None


def n_layers(params: Params) -> int:
    """Number of affine layers (k + 1 for weights W0..Wk)."""
    return sum(1 for key in params if key[:1] == "W" and layer_number(key) is not None)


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
    check_rng(rng, "init_mlp rng")
    if members is not None:
        check_int(members, "init_mlp members", 1)
    check_number(last_layer_scale, "init_mlp last_layer_scale", 0.0, np.inf, open_high=True)
    for name in (hidden_activation, output_activation):
        if name not in ACTIVATIONS:
            raise ValueError(f"unknown activation {name!r}; expected one of {sorted(ACTIVATIONS)}")
    if len(sizes) < 2 or not all(is_int(s) and s >= 1 for s in sizes):
        raise ValueError(f"sizes: expected (d_in, ..., d_out) with every size >= 1, got {sizes}")
    lead = () if members is None else (members,)
    params: Params = {}
    for i, (d_in, d_out) in enumerate(itertools.pairwise(sizes)):
        bound = 1.0 / np.sqrt(d_in)
        W = rng.uniform(-bound, bound, size=(*lead, d_in, d_out))
        params[f"W{i}"] = W * last_layer_scale if i == len(sizes) - 2 else W
        params[f"b{i}"] = np.zeros((*lead, 1, d_out) if members is not None else (d_out,))
    d_in, d_out = sizes[0], sizes[-1]
    params["in_mean"] = _scaling(in_mean, 0.0, d_in, "in_mean")
    params["in_std"] = _scaling(in_std, 1.0, d_in, "in_std", positive=True)
    params["out_mean"] = _scaling(out_mean, 0.0, d_out, "out_mean")
    params["out_std"] = _scaling(out_std, 1.0, d_out, "out_std", positive=True)
    params["hidden_activation"] = np.array(hidden_activation)
    params["output_activation"] = np.array(output_activation)
    return params


def _scaling(x: np.ndarray | None, default: float, size: int, name: str, *, positive: bool = False) -> np.ndarray:
    arr = np.full(size, default) if x is None else as_f64(x, f"init_mlp {name}", (size,))
    if positive and not np.all(arr > 0):  # u = (x - mean) / std
        raise ValueError(f"init_mlp {name}: expected entries > 0, got {arr}")
    return arr


def _check_f64(x: np.ndarray, name: str) -> None:
    if not isinstance(x, np.ndarray) or x.dtype != np.float64:  # float64 inside; as_f64 casts at the boundary
        raise ValueError(f"{name}: expected a float64 NumPy array, got {type(x).__name__} {getattr(x, 'dtype', '')}")


def _check_input(params: Params, x: np.ndarray) -> None:
    _check_f64(x, "mlp input")
    W0 = params["W0"]
    if x.shape[-1:] != W0.shape[-2:-1]:
        raise ValueError(f"mlp input: expected last axis of size {W0.shape[-2]}, got shape {x.shape}")
    if W0.ndim == 3 and (x.ndim != 3 or x.shape[0] != W0.shape[0]):
        raise ValueError(f"ensemble input: expected shape ({W0.shape[0]}, B, {W0.shape[1]}), got {x.shape}")


def forward(params: Params, x: np.ndarray) -> tuple[np.ndarray, MLPCache]:
    """y = out_mean + out_std * g_out(...), see the module docstring. x (..., d_in) -> y (..., d_out)."""
    return _forward(params, x, keep_cache=True)


def predict(params: Params, x: np.ndarray) -> np.ndarray:
    """The y of `forward`, for an output that is not differentiated: no cache is kept, so each layer's
    array is freed once the next layer has used it (forward keeps them all, and for swish, softplus and
    relu what their derivative needs)."""
    return _forward(params, x, keep_cache=False)[0]


def _forward(params: Params, x: np.ndarray, *, keep_cache: bool) -> tuple[np.ndarray, MLPCache | None]:
    _check_input(params, x)
    hidden_name, output_name = activation_names(params)
    k = n_layers(params) - 1
    h = normalize_forward(x, params["in_mean"], params["in_std"])
    inputs, kept = [], []
    for i in range(k + 1):
        act = ACTIVATIONS[output_name if i == k else hidden_name]
        if keep_cache:
            inputs.append(h)
        z = np.matmul(h, params[f"W{i}"])  # + b: added block by block, with the activation
        kept_i = np.empty_like(z) if keep_cache and act.keeps() else None
        h = _bias_activation(z, params[f"b{i}"], act, kept_i)  # h is z's array, overwritten
        kept.append(kept_i)
    y = params["out_mean"] + params["out_std"] * h
    return y, MLPCache(inputs=tuple(inputs), kept=tuple(kept), out=h) if keep_cache else None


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
    return _backward(params, cache, dy, param_grads=True, input_grad=True)


def param_backward(params: Params, cache: MLPCache, dy: np.ndarray) -> Params:
    """The parameter gradients of `backward` alone, for a loss (its dx is not computed)."""
    return _backward(params, cache, dy, param_grads=True, input_grad=False)[0]


def input_backward(params: Params, cache: MLPCache, dy: np.ndarray) -> np.ndarray:
    """The dx (..., d_in) of `backward` alone, for a network that is not being trained."""
    return _backward(params, cache, dy, param_grads=False, input_grad=True)[1]


def _backward(
    params: Params, cache: MLPCache, dy: np.ndarray, *, param_grads: bool, input_grad: bool
) -> tuple[Params, np.ndarray | None]:
    if getattr(dy, "shape", None) != cache.out.shape:  # a broadcasting dy would give wrong gradients silently
        raise ValueError(f"mlp backward: expected dy of the output's shape {cache.out.shape}, got "
                         f"{getattr(dy, 'shape', type(dy).__name__)}")
    _check_f64(dy, "mlp backward dy")  # as forward's x: a complex dy would give complex gradients silently
    hidden_name, output_name = activation_names(params)
    k = n_layers(params) - 1
    grads: Params = {}
    dh = np.multiply(dy, params["out_std"], order="C")  # the in-place vjp needs C order: a transposed dy gave a copy
    for i in range(k, -1, -1):
        act = ACTIVATIONS[output_name if i == k else hidden_name]
        y_i = cache.out if i == k else cache.inputs[i + 1]
        dz = _activation_vjp(cache.kept[i], y_i, dh, act)  # in place: dh is this function's own array
        W = params[f"W{i}"]
        if param_grads:
            grads[f"W{i}"] = _weight_grad(cache.inputs[i], dz, W)
            grads[f"b{i}"] = _bias_grad(dz, params[f"b{i}"])
        if i > 0 or input_grad:
            dh = dz @ np.swapaxes(W, -1, -2)
    dx = normalize_backward(dh, params["in_std"]) if input_grad else None
    return {key: grads[key] for key in trainable_keys(params)} if param_grads else {}, dx


# --- elementwise work: in place, block by block (see `blocks`) ----------------------------------------


def _bias_activation(z: np.ndarray, b: np.ndarray, act: Activation, kept: np.ndarray | None) -> np.ndarray:
    """z += b in place (so that z = x @ W + b), then y = g(z) written over z, and `kept` (z's shape, or
    None) filled with act.keep(z). Returns y (z's array). z is C-contiguous."""
    L = b.shape[0] if b.ndim == 3 else 1  # ensemble: one bias (1, d) per member
    z3, b3 = as_lrd(z, L), b.reshape(L, 1, -1)
    k3 = None if kept is None else as_lrd(kept, L)

    def block(l: int, rows: slice, tmp: Scratch) -> None:
        zb, kb = z3[l, rows], None if k3 is None else k3[l, rows]
        zb += b3[l]
        if act.f_into is not None:
            act.f_into(zb, kb, tmp)
        else:
            if kb is not None:
                kb[...] = act.keep(zb)
            zb[...] = act.f(zb)

    for_blocks(block, z3.shape)
    return z


def _activation_vjp(kept: np.ndarray | None, y: np.ndarray, dh: np.ndarray, act: Activation) -> np.ndarray:
    """dh *= g'(z) in place, from what the cache kept (so that dh = dz = dh * df(z, y)), and return it.
    dh is C-contiguous."""
    y3, dh3 = as_lrd(y, 1), as_lrd(dh, 1)
    k3 = None if kept is None else as_lrd(kept, 1)

    def block(l: int, rows: slice, tmp: Scratch) -> None:
        yb, db, kb = y3[l, rows], dh3[l, rows], None if k3 is None else k3[l, rows]
        if act.vjp_into is not None:
            act.vjp_into(kb, yb, db, tmp)
        else:
            db *= act.df(kb, yb)  # kb is z (Activation: keep is z itself without vjp_into)

    for_blocks(block, dh3.shape)
    return dh
