"""Input and output normalisation: statistics from memory, with a floor on the standard deviation.

    u = (x - mean) / std,          std = max(std(D), floor)

The floor is what keeps a constant dimension (every state of a first episode spent at rest, a reward
that has always been 0) from dividing by zero or producing NaN (mbrl-lib #110). Floors are given per
dimension, in the units of the data.
"""

from __future__ import annotations

import numpy as np

from dove_ref.checks import as_f64


class ScaleOverflowError(ValueError):
    """Finite data whose mean or std overflows float64 (deviations beyond ~1e154): `ensemble.fit_model` stops
    a run on it as a divergence, since no loss over that data can be finite."""


def fit_normalizer(data: np.ndarray, floor: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
    """Mean and floored population std over the leading axis of `data` (D, d) -> ((d,), (d,)); ScaleOverflowError
    (a ValueError) if float64 cannot hold them."""
    data = as_f64(data, "fit_normalizer data")
    if data.ndim != 2 or data.shape[0] == 0:
        raise ValueError(f"fit_normalizer: expected a non-empty (D, d) array, got shape {data.shape}")
    floors = as_f64(floor, "fit_normalizer floor")  # a number, or one per dimension; finite
    if floors.shape not in ((), data.shape[1:]):
        raise ValueError(f"fit_normalizer: expected a floor of shape () or {data.shape[1:]}, got {floors.shape}")
    floors = np.broadcast_to(floors, data.shape[1:])
    if not np.all(floors > 0):
        raise ValueError(f"fit_normalizer: expected finite std floors > 0, got {floors}")
    with np.errstate(over="ignore", invalid="ignore"):  # an overflow is refused below, naming its dimension
        mean, std = data.mean(axis=0), data.std(axis=0)
    bad = ~(np.isfinite(mean) & np.isfinite(std))
    if bad.any():
        j = int(np.argmax(bad))
        raise ScaleOverflowError(f"fit_normalizer data: the scale of dimension {j} overflows float64 (mean {mean[j]}, "
                                 f"std {std[j]}); expected data whose mean and std float64 holds (|x| below ~1e308, "
                                 "|x - mean| below ~1e154)")
    return mean, np.maximum(std, floors)


def normalize_forward(x: np.ndarray, mean: np.ndarray, std: np.ndarray) -> np.ndarray:
    """u = (x - mean) / std: x (..., d), mean and std (d,), broadcasting over leading axes. u is C-ordered
    whatever x's memory order, so that the matmuls after it round the same for a transposed or sliced x."""
    return np.subtract(x, mean, order="C") / std


def normalize_backward(du: np.ndarray, std: np.ndarray) -> np.ndarray:
    """dx = du / std, du (..., d), std (d,) (mean and std are statistics, not trained: no gradient)."""
    return du / std
