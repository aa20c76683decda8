"""Adam (Kingma & Ba, 2014), written out, as a pure function over a dict of arrays.

    m <- beta1 m + (1 - beta1) g
    v <- beta2 v + (1 - beta2) (g * g)
    p <- p - lr * m_hat / (sqrt(v_hat) + eps),   m_hat = m / (1 - beta1^t),  v_hat = v / (1 - beta2^t)

This is the mathematics of PyTorch's `torch.optim.Adam` with its defaults (eps outside the square root), in
this order of operations; torch's own order rounds differently, by about 2e-16 relative. Only the keys
present in `grads` are updated; other entries of `params` (normalisers, activation names) pass through.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from dove_ref.checks import check_finite, check_number


class AdamState(NamedTuple):
    """First and second moments per parameter key, and the number of steps taken."""

    m: dict[str, np.ndarray]
    v: dict[str, np.ndarray]
    step: int


def adam_init(params: dict[str, np.ndarray], keys: list[str]) -> AdamState:
    """Zero moments for the trainable `keys` of `params`."""
    return AdamState(
        m={k: np.zeros_like(params[k]) for k in keys},
        v={k: np.zeros_like(params[k]) for k in keys},
        step=0,
    )


def adam_step(
    params: dict[str, np.ndarray],
    grads: dict[str, np.ndarray],
    state: AdamState,
    *,
    lr: float,
    beta1: float = 0.9,
    beta2: float = 0.999,
    eps: float = 1e-8,
) -> tuple[dict[str, np.ndarray], AdamState]:
    """One Adam step that descends `grads`. Returns new params and state; the inputs are not changed.
    A gradient of another shape than its parameter, or holding NaN or inf, raises ValueError."""
    check_number(lr, "adam lr", 0.0, np.inf, open_low=True, open_high=True)
    check_number(beta1, "adam beta1", 0.0, 1.0, open_high=True)
    check_number(beta2, "adam beta2", 0.0, 1.0, open_high=True)
    check_number(eps, "adam eps", 0.0, np.inf, open_low=True, open_high=True)
    for k, g in grads.items():  # a broadcasting gradient would silently reshape its parameter
        if k not in state.m or getattr(g, "shape", None) != getattr(params.get(k), "shape", ()):
            raise ValueError(f"adam_step: gradient {k!r} of shape {getattr(g, 'shape', None)} does not match a "
                             f"trainable parameter (shape {getattr(params.get(k), 'shape', None)})")
        check_finite(g, f"adam_step: gradient {k!r}")  # one NaN would turn its parameter and both moments NaN
    t = state.step + 1
    new_params = dict(params)
    m, v = dict(state.m), dict(state.v)
    for k, g in grads.items():
        m[k] = beta1 * state.m[k] + (1.0 - beta1) * g
        v[k] = beta2 * state.v[k] + (1.0 - beta2) * (g * g)
        m_hat = m[k] / (1.0 - beta1**t)
        v_hat = v[k] / (1.0 - beta2**t)
        new_params[k] = params[k] - lr * m_hat / (np.sqrt(v_hat) + eps)
    return new_params, AdamState(m=m, v=v, step=t)
