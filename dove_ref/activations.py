"""Activations: each an elementwise function y = f(z) with its derivative, as `mlp` applies them.

    tanh       y = tanh z,       y' = 1 - y^2          (the cache keeps nothing of z)
    swish      y = z s(z),       y' = s + y (1 - s)    (s = 1 / (1 + e^-z), kept by the cache)
    softplus   y = log(1 + e^z), y' = s(z)
    relu       y = max(z, 0),    y' = 1[z > 0]
    identity   y = z,            y' = 1

`f` and `df` are the definitions. The in-place versions (tanh, swish, identity) do the same arithmetic
on the blocks of `mlp`'s elementwise work without temporaries, so they give the same bits
(tests/test_mlp_fast_path.py checks this against the definitions).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import numpy as np


def _sigmoid(z: np.ndarray) -> np.ndarray:
    # accurate in both tails; exp(-z) overflowing to inf for z < -709 correctly gives 0
    with np.errstate(over="ignore"):
        return 1.0 / (1.0 + np.exp(-z))


def _sigmoid_into(z: np.ndarray, out: np.ndarray) -> np.ndarray:
    """`_sigmoid(z)` with the same arithmetic, written into `out` (which may be z)."""
    with np.errstate(over="ignore"):
        np.negative(z, out=out)
        np.exp(out, out=out)
        out += 1.0
        return np.divide(1.0, out, out=out)


Scratch = tuple[np.ndarray, np.ndarray]
"""Two arrays shaped like a block, for the in-place functions' intermediate results."""


def _keep_z(z: np.ndarray) -> np.ndarray:
    return z


def _keep_nothing(z: np.ndarray) -> None:
    return None


class Activation(NamedTuple):
    """An elementwise function y = f(z) and its derivative df(z, y): these two define the activation.

    Backward needs df, but not always z: tanh's derivative is a function of y alone, swish's of y and
    s(z). `keep(z)` is what the cache keeps of z besides y (None: nothing; by default z itself). The
    optional in-place versions work on the blocks of `mlp.forward` and `mlp.backward` (see "elementwise
    work" there), with df's arithmetic: f_into(z, kept, tmp) writes y = f(z) over z and fills `kept` (if
    not None) with keep(z); vjp_into(kept, y, dh, tmp) sets dh *= df(z, y) from what was kept; tmp is
    scratch. Without vjp_into, backward calls df(kept, y), so `keep` must then be z itself.
    """

    f: Callable[[np.ndarray], np.ndarray]
    df: Callable[[np.ndarray, np.ndarray], np.ndarray]
    keep: Callable[[np.ndarray], np.ndarray | None] = _keep_z
    f_into: Callable[[np.ndarray, np.ndarray | None, Scratch], None] | None = None
    vjp_into: Callable[[np.ndarray | None, np.ndarray, np.ndarray, Scratch], None] | None = None

    def keeps(self) -> bool:
        """Whether the cache keeps an array of z's shape besides y."""
        return self.keep is not _keep_nothing


def _tanh_into(z: np.ndarray, kept: None, tmp: Scratch) -> None:
    np.tanh(z, out=z)


def _tanh_vjp_into(kept: None, y: np.ndarray, dh: np.ndarray, tmp: Scratch) -> None:
    d = np.multiply(y, y, out=tmp[0])
    np.subtract(1.0, d, out=d)  # 1 - y y
    dh *= d


def _swish_into(z: np.ndarray, kept: np.ndarray | None, tmp: Scratch) -> None:
    s = _sigmoid_into(z, out=tmp[0] if kept is None else kept)
    z *= s  # z s(z)


def _swish_vjp_into(s: np.ndarray, y: np.ndarray, dh: np.ndarray, tmp: Scratch) -> None:
    d = np.subtract(1.0, s, out=tmp[0])
    d *= y
    d += s  # s + y (1 - s)
    dh *= d


def _identity_into(z: np.ndarray, kept: None, tmp: Scratch) -> None:
    pass


def _identity_vjp_into(kept: None, y: np.ndarray, dh: np.ndarray, tmp: Scratch) -> None:
    pass


ACTIVATIONS: dict[str, Activation] = {
    "tanh": Activation(np.tanh, lambda z, y: 1.0 - y * y, _keep_nothing, _tanh_into, _tanh_vjp_into),
    # swish / SiLU: y = z s(z), y' = s + y (1 - s); the cache keeps s, so backward does not recompute it
    "swish": Activation(lambda z: z * _sigmoid(z), lambda z, y: (s := _sigmoid(z)) + y * (1.0 - s), _sigmoid,
                        _swish_into, _swish_vjp_into),
    "softplus": Activation(lambda z: np.logaddexp(0.0, z), lambda z, y: _sigmoid(z)),
    "relu": Activation(lambda z: np.maximum(z, 0.0), lambda z, y: (z > 0.0).astype(np.float64)),
    "identity": Activation(lambda z: z, lambda z, y: np.ones_like(z), _keep_nothing, _identity_into,
                           _identity_vjp_into),
}
