"""The memory D of Algorithm 1, and the initial conditions sampled from it.

Memory is an immutable record of transitions (s_t, a_t, s_{t+1}, r_t); `add` returns a new one.
Initial conditions for the policy and value rollouts are "sampled from D and perturbed locally"
(Algorithm 1, section 6):

    s0 = s + std * xi,   s ~ U(D),  xi ~ N(0, I),
    std = min(perturb_scale * max(std(D), floor), cap)          (per dimension)

The paper says only "locally"; the noise's scale is ours: the memory's own per-dimension spread std(D)
times perturb_scale, which is no longer local once D spans the Box (the cap below bounds it). The floor
matters after a first episode spent at rest: D then holds one state, std(D) = 0, and without it every
rollout would start from that one state. The cap (ours, none by default) keeps the noise
within the Box once std(D) spans it, and the first `unperturbed` rows of a batch (ours, 0 by default)
are states of D themselves. Their noise is drawn all the same and set to 0, so every other row gets the
draws it would get without them.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from dove_ref.checks import as_f64, check_int, check_number, check_rng, is_int


class Memory(NamedTuple):
    """Transitions: s (D, n), a (D, m), s_next (D, n), r (D,), all float64."""

    s: np.ndarray
    a: np.ndarray
    s_next: np.ndarray
    r: np.ndarray

    @classmethod
    def empty(cls, n: int, m: int) -> Memory:
        """No transitions yet, for n state and m action dimensions."""
        return cls(np.zeros((0, n)), np.zeros((0, m)), np.zeros((0, n)), np.zeros(0))

    def __len__(self) -> int:  # type: ignore[override]
        return self.r.shape[0]

    @property
    def dims(self) -> tuple[int, int]:
        """(n, m): state and action dimensions."""
        return self.s.shape[1], self.a.shape[1]

    def add(self, s: object, a: object, s_next: object, r: object) -> Memory:
        """A new memory with k more transitions: s (k, n), a (k, m), s_next (k, n), r (k,).

        Raises ValueError on wrong shapes or NaN/inf, so bad data never reaches the models.
        """
        n, m = self.dims
        r = as_f64(r, "memory reward r", (None,))
        k = r.shape[0]
        s = as_f64(s, "memory state s", (k, n))
        a = as_f64(a, "memory action a", (k, m))
        s_next = as_f64(s_next, "memory next state s_next", (k, n))
        return Memory(
            np.concatenate([self.s, s]),
            np.concatenate([self.a, a]),
            np.concatenate([self.s_next, s_next]),
            np.concatenate([self.r, r]),
        )


def initial_states(
    memory: Memory,
    rng: np.random.Generator,
    batch_size: int,
    perturb_scale: float,
    floor: np.ndarray,
    cap: np.ndarray | float = np.inf,
    unperturbed: int = 0,
) -> np.ndarray:
    """Initial conditions s0 (batch_size, n): states of D, perturbed locally (see module docstring).
    floor and cap are per dimension, (n,) or scalars; unperturbed is a number of rows (0..batch_size)."""
    if len(memory) == 0:
        raise ValueError("initial_states: memory is empty; collect an episode first")
    check_rng(rng, "initial_states rng")
    check_int(batch_size, "initial_states batch_size", 1)
    check_number(perturb_scale, "initial_states perturb_scale", 0.0, np.inf, open_high=True)
    n = memory.s.shape[1]
    floor, cap = np.asarray(floor, dtype=np.float64), np.asarray(cap, dtype=np.float64)
    if floor.shape not in ((), (n,)) or cap.shape not in ((), (n,)):
        raise ValueError(f"initial_states: expected floor and cap of shape () or ({n},), got {floor.shape}, "
                         f"{cap.shape}")
    if not (np.all(floor >= 0) and np.all(np.isfinite(floor)) and np.all(cap > 0)):
        raise ValueError(f"initial_states: expected finite floors >= 0 and caps > 0 (inf: none), got {floor}, {cap}")
    if not (is_int(unperturbed) and 0 <= unperturbed <= batch_size):
        raise ValueError(f"initial_states: unperturbed must be in [0, {batch_size}] rows, got {unperturbed}")
    idx = rng.integers(len(memory), size=batch_size)
    std = np.minimum(perturb_scale * np.maximum(memory.s.std(axis=0), floor), cap)
    noise = rng.standard_normal((batch_size, memory.s.shape[1]))
    noise[:unperturbed] = 0.0
    return memory.s[idx] + std * noise
