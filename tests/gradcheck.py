"""Central finite differences and the relative-error metric used by every gradient test.

The cs231n pattern: a vector-Jacobian product is checked by perturbing each input entry by +-h and
contracting the output change with a random cotangent dy (never all-ones, which hides transposes
and scale errors).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

RTOL = 1e-6
"""Largest accepted relative error between an analytic gradient and central differences. With
h = 1e-6 in float64, central differences are accurate to about 1e-9 relative on smooth functions of
unit scale (truncation h^2 ~ 1e-12, rounding 1e-16 / h ~ 1e-10), so 1e-6 leaves room for curvature
while any wrong term, sign or transpose shows as an error of order 1."""

H = 1e-6
"""Default step of the central differences."""


def rel_error(analytic: np.ndarray, numeric: np.ndarray) -> float:
    """max |a - n| / max(max |a|, max |n|): the worst entry's error relative to the gradient's scale.

    Scale-relative rather than entry-wise, so that entries that are exactly zero analytically and
    1e-11 numerically do not count as 100% wrong.
    """
    analytic, numeric = np.asarray(analytic, np.float64), np.asarray(numeric, np.float64)
    if analytic.shape != numeric.shape:
        raise AssertionError(f"shape mismatch: analytic {analytic.shape}, numeric {numeric.shape}")
    scale = max(np.abs(analytic).max(initial=0.0), np.abs(numeric).max(initial=0.0), 1e-300)
    return float(np.abs(analytic - numeric).max(initial=0.0) / scale)


def numerical_vjp(f: Callable[[np.ndarray], np.ndarray], x: np.ndarray, dy: np.ndarray, h: float = H) -> np.ndarray:
    """d/dx of sum(f(x) * dy) by central differences, entry by entry. x is not modified."""
    x = np.array(x, dtype=np.float64)
    grad = np.empty_like(x)
    for i in np.ndindex(x.shape):
        orig = x[i]
        x[i] = orig + h
        plus = np.sum(np.asarray(f(x)) * dy)
        x[i] = orig - h
        minus = np.sum(np.asarray(f(x)) * dy)
        x[i] = orig
        grad[i] = (plus - minus) / (2.0 * h)
    return grad


def numerical_param_vjp(
    f: Callable[[dict[str, np.ndarray]], np.ndarray],
    params: dict[str, np.ndarray],
    key: str,
    dy: np.ndarray,
    h: float = H,
) -> np.ndarray:
    """Central differences of sum(f(params) * dy) with respect to params[key]."""

    def with_key(value: np.ndarray) -> np.ndarray:
        return f({**params, key: value})

    return numerical_vjp(with_key, params[key], dy, h)


def directional_check(
    f: Callable[[dict[str, np.ndarray]], float],
    params: dict[str, np.ndarray],
    grads: dict[str, np.ndarray],
    rng: np.random.Generator,
    h: float = H,
) -> float:
    """Relative error of <grad, v> against (f(p + h v) - f(p - h v)) / 2h for a random direction v.

    A cheap whole-gradient check for large parameter sets (every key at once)."""
    v = {k: rng.standard_normal(g.shape) for k, g in grads.items()}
    plus = f({**params, **{k: params[k] + h * v[k] for k in v}})
    minus = f({**params, **{k: params[k] - h * v[k] for k in v}})
    numeric = (plus - minus) / (2.0 * h)
    analytic = sum(float(np.sum(grads[k] * v[k])) for k in v)
    return abs(analytic - numeric) / max(abs(analytic), abs(numeric), 1e-300)
