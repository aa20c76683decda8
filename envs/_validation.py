"""Argument checks shared by the environments: actions, constructor arguments, reset options."""

from __future__ import annotations

import math
from collections.abc import Iterable
from typing import Any

import numpy as np

_F32_MAX = float(np.finfo(np.float32).max)


def _real_array(x: Any) -> np.ndarray:
    """`x` as float64; TypeError for strings, bools and complex numbers, which NumPy would convert (parse,
    count as 0/1, drop the imaginary part) into a number that the caller did not give."""
    arr = np.asarray(x)
    if arr.dtype.kind not in "iufO":
        raise TypeError(f"dtype kind {arr.dtype.kind!r} (strings, bools, complex) is not a real number")
    if not isinstance(x, np.ndarray) or arr.dtype.kind == "O":  # a list's bools become ints, its strings objects
        for item in np.asarray(x, dtype=object).ravel():
            if isinstance(item, (bool, np.bool_, str, bytes, complex, np.complexfloating)):
                raise TypeError(f"{type(item).__name__} {item!r} is not a real number")
    return arr.astype(np.float64, copy=False)


def check_action(action: Any, shape: tuple[int, ...], env_name: str) -> np.ndarray:
    """Return `action` as a new float32 array of `shape`, or raise ValueError.

    Anything with exactly `prod(shape)` real numbers is accepted (a Python float or a 0-d array for a
    one-dimensional action space, a list, an array of another dtype or shape); strings, bools and complex
    numbers, which NumPy would turn into numbers, are rejected, and so are NaN and inf. Finite values are
    rounded to float32, the dtype of every action space here, so the env sees exactly what the original
    Gymnasium env sees when given an `action_space.sample()`; values beyond float32's range are first
    clipped to it (each env clips to its own bounds afterwards).
    """
    try:
        arr = _real_array(action)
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
        arr = _real_array(x)
    except (TypeError, ValueError, OverflowError) as err:
        raise ValueError(f"{name}: expected a numeric array of shape (..., {size}), got {type(x).__name__} "
                         f"({err})") from err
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
        v = _number(value)
    except (TypeError, ValueError, OverflowError) as err:
        raise ValueError(f"{env_name}: {name} must be {expected}, got {value!r}") from err
    if not (math.isfinite(v) and (v >= 0.0 or not nonnegative)):
        raise ValueError(f"{env_name}: {name} must be {expected}, got {value!r}")
    return v


def _number(value: Any) -> float:
    if isinstance(value, (bool, np.bool_, str, bytes)):  # float() would read True as 1 and "0.5" as 0.5
        raise TypeError(f"a {type(value).__name__} is not a number here")
    return float(value)


def check_nonnegative(name: str, value: Any, env_name: str) -> float:
    """Return `value` as a float if it is a finite number >= 0, else raise ValueError."""
    return check_finite(name, value, env_name, nonnegative=True)


def check_range(name: str, value: Any, env_name: str) -> tuple[float, float]:
    """Return `value` as a (low, high) pair of floats with low < high (either may be infinite)."""
    try:
        if isinstance(value, (str, bytes, dict)):
            raise TypeError("not a pair")
        low, high = (_number(v) for v in value)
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
    unknown = sorted(set(options) - allowed, key=repr)  # keys of mixed types do not compare
    if unknown:
        raise ValueError(
            f"{env_name}: unknown reset option(s) {unknown}; allowed: {sorted(allowed) or 'none'}"
        )
    return options


def check_outcome(obs: np.ndarray, reward: float, env_name: str) -> None:
    """ValueError if a step or reset gave NaN or inf: finite but extreme constructor arguments (a huge gear,
    reset noise or cost weight) can overflow the physics or the reward, and the agent must not learn it."""
    if not (np.all(np.isfinite(obs)) and math.isfinite(reward)):
        raise ValueError(f"{env_name}: the step gave a non-finite observation or reward (observation "
                         f"{np.asarray(obs).tolist()}, reward {reward}); expected finite numbers: are the "
                         "constructor's arguments of a sensible size?")
