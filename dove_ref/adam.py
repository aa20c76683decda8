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

from dove_ref.checks import check_finite, check_int, check_number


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
    ValueError for a gradient that is not float64, holds NaN or inf, or has no parameter and moments of its shape,
    and for a state with a negative step, a NaN or inf first moment, or a negative or NaN second moment."""
    check_number(lr, "adam lr", 0.0, np.inf, open_low=True, open_high=True)
    check_number(beta1, "adam beta1", 0.0, 1.0, open_high=True)
    check_number(beta2, "adam beta2", 0.0, 1.0, open_high=True)
    check_number(eps, "adam eps", 0.0, np.inf, open_low=True, open_high=True)
    check_int(state.step, "adam_step: state.step (steps already taken)", 0)  # t <= 0 divides by 1 - beta^t <= 0
    for k, g in grads.items():  # a broadcasting gradient would silently reshape its parameter
        if k in params and (k not in state.m or k not in state.v):
            raise ValueError(f"adam_step: gradient {k!r} has no Adam moments: {k!r} is not among the state's keys "
                             f"{sorted(state.m)}; expected gradients of the keys given to adam_init only")
        if k not in params or getattr(g, "shape", None) != params[k].shape:
            raise ValueError(f"adam_step: gradient {k!r} of shape {getattr(g, 'shape', None)} does not match a "
                             f"trainable parameter (shape {getattr(params.get(k), 'shape', None)})")
        if getattr(g, "dtype", None) != np.float64:  # complex would make its parameter complex; object fails in NumPy
            raise ValueError(f"adam_step: gradient {k!r}: expected float64, got {getattr(g, 'dtype', None)}")
        for name, moment in (("m", state.m[k]), ("v", state.v[k])):
            if getattr(moment, "shape", None) != g.shape:
                raise ValueError(f"adam_step: state.{name}[{k!r}]: expected the parameter's shape {g.shape}, got "
                                 f"{getattr(moment, 'shape', type(moment).__name__)}")
        check_finite(g, f"adam_step: gradient {k!r}")  # one NaN would turn its parameter and both moments NaN
        check_finite(state.m[k], f"adam_step: state.m[{k!r}]")  # as would one in the first moment
        lowest = np.min(state.v[k], initial=0.0)  # one pass, as check_finite's: sqrt of a negative v_hat is NaN
        if not lowest >= 0.0:
            raise ValueError(f"adam_step: state.v[{k!r}]: expected second moments >= 0 (they average squared "
                             f"gradients), got {float(lowest)!r}")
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
