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

H4 = 1e-4
"""Step of the five-point stencil (order=4): truncation O(H4^4) ~ 1e-16, rounding ~ 1e-16 |f| / H4."""

FD_RESOLUTION = 1e-5
"""Smallest gradient, relative to the function's magnitude |f|, that the five-point stencil with H4
resolves to RTOL: its rounding error was measured at ~1e-12 |f| (1e-16 per operation, amplified
through a T-step rollout), 10x below RTOL * FD_RESOLUTION * |f|. See `assert_grad_close`."""

FD = {"h": H4, "order": 4}
"""The keyword arguments of the five-point stencil, which the gradient tests of networks and rollouts use. Its
truncation error is O(h^4) ~ 1e-16 and its rounding error ~ 1e-16 |f| / h ~ 1e-12 |f|. The plain three-point
stencil with h = 1e-6 has rounding ~ 1e-10 |f|, and a T-step rollout has |ucb| ~ 10 while the gradient of a
saturated or width-1 layer can be 1e-5, which puts that rounding at the 1e-5 relative level, far above RTOL.
Gradients are then compared at a scale of at least FD_RESOLUTION * |f| (`assert_grad_close`'s scale_floor),
which matters only for degenerate examples (a width-1 dead relu model with a small gamma leaves a gradient of
1e-7 next to |ucb| ~ 1); any gradient above 1e-5 |f| is held to RTOL relative to its own scale."""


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


def numerical_vjp(
    f: Callable[[np.ndarray], np.ndarray], x: np.ndarray, dy: np.ndarray, h: float = H, order: int = 2
) -> np.ndarray:
    """d/dx of sum(f(x) * dy) by central differences, entry by entry. x is not modified.

    order=2 (default): (f(x+h) - f(x-h)) / 2h, error O(h^2). order=4: the five-point central stencil
    (8 (f(x+h) - f(x-h)) - (f(x+2h) - f(x-2h))) / 12h, error O(h^4), which allows a larger h (1e-4) and
    so divides the rounding error by 100: used where the function value is much larger than some
    gradient entries (a T-step rollout returns |ucb| ~ 10 while a saturated layer's gradient is 1e-5).
    """
    if order not in (2, 4):
        raise ValueError(f"order: expected 2 or 4, got {order}")
    x = np.array(x, dtype=np.float64)
    grad = np.empty_like(x)

    def at(i: tuple[int, ...], value: float) -> float:
        x[i] = value
        return float(np.sum(np.asarray(f(x)) * dy))

    for i in np.ndindex(x.shape):
        orig = x[i]
        plus, minus = at(i, orig + h), at(i, orig - h)
        if order == 2:
            grad[i] = (plus - minus) / (2.0 * h)
        else:
            plus2, minus2 = at(i, orig + 2.0 * h), at(i, orig - 2.0 * h)
            grad[i] = (8.0 * (plus - minus) - (plus2 - minus2)) / (12.0 * h)
        x[i] = orig
    return grad


def numerical_param_vjp(
    f: Callable[[dict[str, np.ndarray]], np.ndarray],
    params: dict[str, np.ndarray],
    key: str,
    dy: np.ndarray,
    h: float = H,
    order: int = 2,
) -> np.ndarray:
    """Central differences of sum(f(params) * dy) with respect to params[key] (order: see numerical_vjp)."""

    def with_key(value: np.ndarray) -> np.ndarray:
        return f({**params, key: value})

    return numerical_vjp(with_key, params[key], dy, h, order)


def directional_check(
    f: Callable[[dict[str, np.ndarray]], float],
    params: dict[str, np.ndarray],
    grads: dict[str, np.ndarray],
    rng: np.random.Generator,
    h: float = H,
    order: int = 2,
) -> float:
    """Relative error of <grad, v> against (f(p + h v) - f(p - h v)) / 2h for a random direction v.

    A cheap whole-gradient check for large parameter sets (every key at once). order=4 uses the
    five-point stencil (see numerical_vjp)."""
    v = {k: rng.standard_normal(g.shape) for k, g in grads.items()}
    plus = f({**params, **{k: params[k] + h * v[k] for k in v}})
    minus = f({**params, **{k: params[k] - h * v[k] for k in v}})
    numeric = (plus - minus) / (2.0 * h)
    if order == 4:
        plus2 = f({**params, **{k: params[k] + 2.0 * h * v[k] for k in v}})
        minus2 = f({**params, **{k: params[k] - 2.0 * h * v[k] for k in v}})
        numeric = (8.0 * (plus - minus) - (plus2 - minus2)) / (12.0 * h)
    elif order != 2:
        raise ValueError(f"order: expected 2 or 4, got {order}")
    analytic = sum(float(np.sum(grads[k] * v[k])) for k in v)
    return abs(analytic - numeric) / max(abs(analytic), abs(numeric), 1e-300)


def fd_scale_floor(dy: np.ndarray | float, values: np.ndarray | float) -> float:
    """FD_RESOLUTION * sum |dy| |f|: the `assert_grad_close` scale floor for a VJP of sum(f * dy)."""
    return FD_RESOLUTION * float(np.sum(np.abs(dy) * np.abs(values)))


def assert_grad_close(
    analytic: np.ndarray, numeric: np.ndarray, what: str, rtol: float = RTOL, scale_floor: float = 0.0
) -> None:
    """Fail, with the error in the message, unless max |a - n| <= rtol * max(max |a|, max |n|, scale_floor).

    Without `scale_floor` this is `rel_error(a, n) <= rtol`. `scale_floor` is the smallest gradient
    scale that central differences can resolve to rtol: the stencil's rounding error is about
    1e-16 |f| / h, so a gradient far below |f| (a dead relu unit's, one through gamma^T with a small
    gamma) is compared against that floor instead of against its own, noise-sized, scale.
    """
    analytic, numeric = np.asarray(analytic, np.float64), np.asarray(numeric, np.float64)
    if not np.all(np.isfinite(analytic)):
        raise AssertionError(f"{what}: analytic gradient is not finite: {analytic}")
    if analytic.shape != numeric.shape:
        raise AssertionError(f"{what}: shape mismatch: analytic {analytic.shape}, numeric {numeric.shape}")
    scale = max(np.abs(analytic).max(initial=0.0), np.abs(numeric).max(initial=0.0), scale_floor, 1e-300)
    err = float(np.abs(analytic - numeric).max(initial=0.0) / scale)
    if not err <= rtol:
        raise AssertionError(f"{what}: relative error {err:.3e} > {rtol:.0e}\nanalytic {analytic}\nnumeric  {numeric}")
