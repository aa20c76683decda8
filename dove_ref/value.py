"""The optimistic value function, eq. (6): fitted value iteration on the UCB return.

    L_value = 1/B sum_b (V(s0_b) - ucb_b)^2,

with ucb (eq. 5) computed by a rollout under the *updated* policy and held fixed (no gradient flows
into the target). Because the target is the UCB return, and not the mean, V is optimistic: it is
biased towards the best particle and carries uncertainty beyond the horizon T (section 5.2).
"""

from __future__ import annotations

import numpy as np

from dove_ref.mlp import Params, backward, forward


def value_loss(value: Params, s0: np.ndarray, target: np.ndarray) -> tuple[float, Params]:
    """Eq. (6), value part: s0 (B, n), target ucb (B,) -> (L_value, dL_value/d value params)."""
    if target.shape != s0.shape[:1]:
        raise ValueError(f"value_loss: expected target of shape ({s0.shape[0]},), got {target.shape}")
    v, cache = forward(value, s0)
    resid = v[:, 0] - target
    B = s0.shape[0]
    grads, _ = backward(value, cache, (2.0 * resid / B)[:, None])
    return float(np.mean(resid * resid)), grads
