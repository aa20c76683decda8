"""Input validation and the one float64 boundary of the package.

Everything that enters `dove_ref` from outside (environment observations, actions, rewards, user
arrays) passes through `as_f64`, which casts to float64 and rejects NaN/inf with a message that says
what was wrong. Bad input raises `ValueError` (`EnvDataError` if an env gives it mid-episode); a diverging
computation raises `DivergenceError`.
"""

from __future__ import annotations

import numpy as np
from gymnasium import spaces


class DivergenceError(FloatingPointError):
    """A training loss, objective or gradient became non-finite, or J grew past its bound; the run stops
    instead of logging NaNs or numbers of no meaning."""


class EnvDataError(ValueError):
    """An env gave what DOVE cannot learn from (a NaN reward, an observation of the wrong shape, a missing info
    entry), in the middle of an episode: the run stops with this message and keeps the episodes before it."""


def as_f64(x: object, name: str, shape: tuple[int | None, ...] | None = None) -> np.ndarray:
    """Cast `x` to a float64 array, checking finiteness and (optionally) the shape.

    `shape` may contain None for "any size" on that axis. This is the package's float64 boundary:
    env observations are float32, everything inside `dove_ref` is float64.
    """
    try:  # iscomplexobj converts too: a ragged list fails there
        complex_or_none = x is None or np.iscomplexobj(x)  # NumPy would make None a NaN and drop imaginary parts
        arr = None if complex_or_none else np.asarray(x, dtype=np.float64)
    except (TypeError, ValueError, OverflowError) as err:
        raise ValueError(f"{name}: expected a numeric array, got {type(x).__name__}") from err
    if arr is None:
        raise ValueError(f"{name}: expected a real numeric array, got {type(x).__name__} {x!r:.80}")
    if shape is not None:
        ok = arr.ndim == len(shape) and all(s is None or s == d for s, d in zip(shape, arr.shape))
        if not ok:
            want = "(" + ", ".join("*" if s is None else str(s) for s in shape) + ("," if len(shape) == 1 else "") + ")"
            raise ValueError(f"{name}: expected shape {want}, got {arr.shape}")
    check_finite(arr, name)
    return arr


_F64_MAX = float(np.finfo(np.float64).max)


def env_observation(obs: object, n: int, where: str) -> np.ndarray:
    """An observation from env.reset or env.step as float64 of shape (n,), or EnvDataError saying `where`."""
    try:
        return as_f64(obs, "observation", (n,))
    except ValueError as err:
        raise EnvDataError(f"{where}: {err}") from None


def env_step_values(obs: object, reward: object, info: object, n: int, info_keys: tuple[str, ...],
                    where: str) -> tuple[np.ndarray, np.ndarray, bool, list[float]]:
    """One env.step's observation (as float64, shape (n,)), reward, info["in_goal"] (False if absent) and the
    `info_keys` entries, or EnvDataError saying `where` (episode and step) and what was wrong."""
    try:
        s_next, r = as_f64(obs, "env.step: observation", (n,)), as_f64(reward, "env.step: reward", ())
        if not isinstance(info, dict):
            raise ValueError(f"env.step: info: expected a dict, got {type(info).__name__}")
        in_goal = info.get("in_goal", False)
        if not (isinstance(in_goal, (bool, np.bool_)) or (is_int(in_goal) and in_goal in (0, 1))):
            raise ValueError(f"env.step: info['in_goal']: expected a bool, got {in_goal!r:.40}")
        missing = [key for key in info_keys if key not in info]
        if missing:
            raise ValueError(f"env.step: info: expected the task's info entries {missing}, got keys "
                             f"{sorted(info, key=str)}")
        values = [float(as_f64(info[key], f"env.step: info[{key!r}]", ())) for key in info_keys]
    except ValueError as err:
        raise EnvDataError(f"{where}: {err}") from None
    return s_next, r, bool(in_goal), values


def beyond_float64(value: object) -> bool:
    """True for an integer that float() cannot convert (OverflowError): |value| above float64's largest."""
    return is_int(value) and abs(value) > _F64_MAX


def is_real(value: object) -> bool:
    """True for a real number: a Python or NumPy int or float, not a bool."""
    return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, (bool, np.bool_))


def is_int(value: object) -> bool:
    """True for a Python or NumPy integer, not a bool."""
    return isinstance(value, (int, np.integer)) and not isinstance(value, (bool, np.bool_))


def check_int(value: object, name: str, low: int) -> int:
    """`value` as an int if it is an integer >= low, else ValueError naming it."""
    if not (is_int(value) and value >= low):
        raise ValueError(f"{name}: expected an integer >= {low}, got {value!r}")
    return int(value)


def check_number(
    value: object, name: str, low: float = -np.inf, high: float = np.inf, *, open_low: bool = False,
    open_high: bool = False,
) -> float:
    """`value` as a float if it is a real number in the interval from low to high (each end closed
    unless open_*), else ValueError naming it and the interval. NaN is never in an interval, nor is an
    integer beyond float64's range."""
    ok = is_real(value) and not beyond_float64(value) and (low < value if open_low else low <= value) and (
        value < high if open_high else value <= high)
    if not ok:
        interval = f"{'(' if open_low else '['}{low:g}, {high:g}{')' if open_high else ']'}"
        raise ValueError(f"{name}: expected a number in {interval}, got {value!r}")
    return float(value)


def check_rng(rng: object, name: str) -> np.random.Generator:
    """`rng` if it is an np.random.Generator, else ValueError: never the global np.random, whose state any
    other code may move."""
    if not isinstance(rng, np.random.Generator):
        raise ValueError(f"{name}: expected an np.random.Generator (np.random.default_rng(seed)), got {rng!r:.60}")
    return rng


def check_rows(x: np.ndarray, name: str) -> None:
    """Raise ValueError unless `x` is a batch (B, d) with B >= 1 (a mean over no rows has no value)."""
    if x.ndim != 2 or x.shape[0] == 0:
        raise ValueError(f"{name}: expected a batch of shape (B, d) with B >= 1, got shape {x.shape}")


def check_finite(arr: np.ndarray, name: str) -> None:
    """Raise ValueError if `arr` holds NaN or inf, saying how many and where the first one is."""
    bad = ~np.isfinite(arr)
    if bad.any():
        first = tuple(int(i) for i in np.argwhere(bad)[0])
        raise ValueError(
            f"{name}: expected finite values, found {int(bad.sum())} NaN/inf "
            f"(first at index {first}: {arr[first]})"
        )


def check_loss(value: float, name: str, where: str) -> float:
    """Stop a run whose loss is non-finite, naming the loss."""
    if not np.isfinite(value):
        raise DivergenceError(f"{name} became non-finite ({value}) {where}; stopping the run")
    return float(value)


def check_gradients(grads: dict[str, np.ndarray], name: str, where: str) -> None:
    """Stop a run whose loss is finite but whose gradient is not (an overflow inside the backward pass),
    naming the parameter; before Adam would refuse it with a ValueError meant for bad input."""
    for key, g in grads.items():
        if not np.isfinite(g).all():
            raise DivergenceError(f"the gradient of {name} with respect to {key!r} became non-finite {where}; "
                                  "stopping the run")


def check_bounded(value: float, bound: float, name: str, where: str, why: str) -> float:
    """Stop a run whose objective grew past `bound` while staying finite, naming both (`why`: the bound's
    definition)."""
    if abs(value) > bound:
        raise DivergenceError(f"{name} = {value:.4g} {where} exceeds {bound:.4g} = {why}; stopping the run")
    return float(value)


def box_space(space: object, name: str) -> spaces.Box:
    """Return `space` if it is a 1-d gymnasium Box of at least one dimension, else raise ValueError."""
    if not isinstance(space, spaces.Box):
        raise ValueError(f"{name}: DOVE needs a gymnasium.spaces.Box, got {type(space).__name__}")
    if len(space.shape) != 1 or space.shape[0] == 0:
        raise ValueError(f"{name}: expected a 1-d Box of at least one dimension, got shape {space.shape}")
    return space


def check_same_box(space: object, ours: spaces.Box, name: str) -> None:
    """Raise ValueError unless `space` is a Box with the shape and bounds of `ours` (the agent's): an agent
    built for other bounds would scale its inputs and actions wrongly."""
    theirs = box_space(space, name)
    if theirs.shape != ours.shape:
        raise ValueError(f"{name}: expected shape {ours.shape} (the agent's), got {theirs.shape}")
    if not (np.array_equal(theirs.low, ours.low) and np.array_equal(theirs.high, ours.high)):
        raise ValueError(f"{name}: expected the agent's bounds {ours.low}..{ours.high}, "
                         f"got {theirs.low}..{theirs.high}")


def action_box(space: object, name: str = "action_space") -> tuple[np.ndarray, np.ndarray]:
    """Centre and half-range of a finite 1-d action Box, as float64 arrays of shape (m,); errors name it `name`."""
    box = box_space(space, name)
    if not np.issubdtype(box.dtype, np.floating):  # an integer Box would truncate the policy's actions
        raise ValueError(f"{name}: expected a floating-point Box, got dtype {box.dtype}")
    low, high = box.low.astype(np.float64), box.high.astype(np.float64)
    if not (np.all(np.isfinite(low)) and np.all(np.isfinite(high)) and np.all(high > low)):
        raise ValueError(f"{name}: expected finite bounds with high > low, got {low}..{high}")
    return (high + low) / 2.0, (high - low) / 2.0


UNBOUNDED = 1e6
"""A Box half-range above this counts as unbounded: some envs write float32's max (3.4e38) for 'no bound'."""


def observation_scale(space: object) -> np.ndarray:
    """Per-dimension scale of an observation Box: half-range where bounded, else 1. Shape (n,)."""
    box = box_space(space, "observation_space")
    half = (box.high.astype(np.float64) - box.low.astype(np.float64)) / 2.0
    return np.where(np.isfinite(half) & (half > 0) & (half <= UNBOUNDED), half, 1.0)


def observation_bounds(space: object) -> tuple[np.ndarray, np.ndarray]:
    """(low, high) of an observation Box as float64 (n,) arrays, with bounds beyond UNBOUNDED as -inf/inf."""
    box = box_space(space, "observation_space")
    low, high = box.low.astype(np.float64), box.high.astype(np.float64)
    return np.where(np.abs(low) <= UNBOUNDED, low, -np.inf), np.where(np.abs(high) <= UNBOUNDED, high, np.inf)
