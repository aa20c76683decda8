"""Argument checks shared by the environments: actions, constructor arguments, reset options."""

from __future__ import annotations

import math
from collections.abc import Iterable
from typing import Any

import numpy as np

_F32_MAX = float(np.finfo(np.float32).max)


def check_action(action: Any, shape: tuple[int, ...], env_name: str) -> np.ndarray:
    """Return `action` as a new float32 array of `shape`, or raise ValueError.

    Anything with exactly `prod(shape)` numeric elements is accepted (a Python float or a 0-d array
    for a one-dimensional action space, a list, an array of another dtype or shape); NaN and inf are
    rejected. Finite values are rounded to float32, the dtype of every action space here, so the env
    sees exactly what the original Gymnasium env sees when given an `action_space.sample()`; values
    beyond float32's range are first clipped to it (each env clips to its own bounds afterwards).
    """
    try:
        arr = np.asarray(action, dtype=np.float64)
    except (TypeError, ValueError, OverflowError) as err:  # OverflowError: an int beyond float64's range
        raise ValueError(
            f"{env_name}: expected a numeric action of shape {shape}, got {action!r} ({err})"
        ) from err
    if arr.size != math.prod(shape):
        raise ValueError(
            f"{env_name}: expected an action of shape {shape} ({math.prod(shape)} elements), "
            f"got shape {arr.shape}"
        )
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{env_name}: expected a finite action of shape {shape}, got {arr.tolist()}")
    return np.clip(arr.reshape(shape), -_F32_MAX, _F32_MAX).astype(np.float32)


def check_batch(x: Any, size: int, name: str) -> np.ndarray:
    """`x` as a float64 array of shape (..., size) with finite entries, else ValueError: the pure functions
    of the envs (dynamics, reward, projections) take batches and must not turn a NaN into a number."""
    try:
        arr = np.asarray(x, dtype=np.float64)
    except (TypeError, ValueError, OverflowError) as err:
        raise ValueError(f"{name}: expected a numeric array of shape (..., {size}), got {type(x).__name__}") from err
    if arr.shape[-1:] != (size,):
        raise ValueError(f"{name}: expected shape (..., {size}), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}: expected finite values, got {arr.tolist() if arr.size <= 8 else 'NaN/inf'}")
    return arr


def check_bool(name: str, value: Any, env_name: str) -> bool:
    """Return `value` if it is a bool (Python's or NumPy's), else raise ValueError: a string such as
    "False" would otherwise count as true."""
    if not isinstance(value, (bool, np.bool_)):
        raise ValueError(f"{env_name}: {name} must be True or False, got {value!r}")
    return bool(value)


def check_finite(name: str, value: Any, env_name: str, nonnegative: bool = False) -> float:
    """Return `value` as a float if it is a finite number (>= 0 if `nonnegative`), else raise ValueError."""
    expected = "a finite number >= 0" if nonnegative else "a finite number"
    try:
        if isinstance(value, (bool, np.bool_)):
            raise TypeError("a bool is not a number here")
        v = float(value)
    except (TypeError, ValueError, OverflowError) as err:
        raise ValueError(f"{env_name}: {name} must be {expected}, got {value!r}") from err
    if not (math.isfinite(v) and (v >= 0.0 or not nonnegative)):
        raise ValueError(f"{env_name}: {name} must be {expected}, got {value!r}")
    return v


def check_nonnegative(name: str, value: Any, env_name: str) -> float:
    """Return `value` as a float if it is a finite number >= 0, else raise ValueError."""
    return check_finite(name, value, env_name, nonnegative=True)


def check_range(name: str, value: Any, env_name: str) -> tuple[float, float]:
    """Return `value` as a (low, high) pair of floats with low < high (either may be infinite)."""
    try:
        low, high = (float(v) for v in value)
    except (TypeError, ValueError, OverflowError) as err:
        raise ValueError(f"{env_name}: {name} must be a pair (low, high), got {value!r}") from err
    if math.isnan(low) or math.isnan(high) or not low < high:
        raise ValueError(f"{env_name}: {name} must be a pair (low, high) with low < high, got {value!r}")
    return low, high


def check_options(options: dict[str, Any] | None, allowed: Iterable[str], env_name: str) -> dict[str, Any]:
    """Return the reset options as a dict, raising ValueError on keys not in `allowed`."""
    if options is None:
        return {}
    if not isinstance(options, dict):
        raise ValueError(f"{env_name}: reset options must be a dict or None, got {type(options).__name__}")
    allowed = set(allowed)
    unknown = sorted(set(options) - allowed)
    if unknown:
        raise ValueError(
            f"{env_name}: unknown reset option(s) {unknown}; allowed: {sorted(allowed) or 'none'}"
        )
    return options
