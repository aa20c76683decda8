"""Input and output normalisation: statistics from memory, with a floor on the standard deviation.

    u = (x - mean) / std,          std = max(std(D), floor)

The floor is what keeps a constant dimension (every state of a first episode spent at rest, a reward
that has always been 0) from dividing by zero or producing NaN (mbrl-lib #110). Floors are given per
dimension, in the units of the data.
"""

from __future__ import annotations

import numpy as np

from dove_ref.checks import as_f64


def fit_normalizer(data: np.ndarray, floor: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
    """Mean and floored population std over the leading axis of `data` (D, d) -> ((d,), (d,))."""
    data = as_f64(data, "fit_normalizer data")
    if data.ndim != 2 or data.shape[0] == 0:
        raise ValueError(f"fit_normalizer: expected a non-empty (D, d) array, got shape {data.shape}")
    floor = np.asarray(floor, dtype=np.float64)
    if floor.shape not in ((), data.shape[1:]):
        raise ValueError(f"fit_normalizer: expected a floor of shape () or {data.shape[1:]}, got {floor.shape}")
    floor = np.broadcast_to(floor, data.shape[1:])
    if not np.all((floor > 0) & (floor < np.inf)):  # also rejects NaN
        raise ValueError(f"fit_normalizer: expected finite std floors > 0, got {floor}")
    return data.mean(axis=0), np.maximum(data.std(axis=0), floor)


def normalize_forward(x: np.ndarray, mean: np.ndarray, std: np.ndarray) -> np.ndarray:
    """u = (x - mean) / std, broadcasting over leading axes."""
    return (x - mean) / std


def normalize_backward(du: np.ndarray, std: np.ndarray) -> np.ndarray:
    """dx = du / std (mean and std are statistics, not trained, so they get no gradient)."""
    return du / std
