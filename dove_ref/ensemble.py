"""The model ensemble: M particles g_i = {f_i, r_i}, learned by eq. (1), stepped in rollouts.

Each particle is one MLP (ensemble-stacked on axis 0) mapping [s_t, a_t] to [s_{t+1} - s_t, r_t]:
eq. (1)'s joint g_omega, so f_i and r_i share hidden layers (ours; section 5.1's phi_i, psi_i could be
two networks). Its output scaling (out_mean, out_std) is the target normalisation, and the loss is
eq. (1)'s squared error on normalised targets,

    L_model = 1/M sum_i 1/b sum_k || (tau_k - g_i(s_k, a_k)) / out_std ||^2,   tau = [s' - s, r],

which weights each dimension j of tau by 1 / out_std_j^2 (ours: eq. (1) is unweighted), so that the
reward and every state dimension are fitted on one scale whatever their units.

Particles differ by their initial weights and by their minibatch order: each draws its batches from
its own RNG stream (section 5.1). Training warm-starts from the previous episode's weights; the
normalisation statistics are recomputed from the whole memory each episode, with floors.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from dove_ref.adam import AdamState, adam_step
from dove_ref.checks import DivergenceError, as_f64, check_gradients, check_int, check_loss, check_rng
from dove_ref.memory import Memory
from dove_ref.mlp import MLPCache, Params, backward, forward, input_backward, param_backward, predict
from dove_ref.normalizer import ScaleOverflowError, fit_normalizer


class ModelStepCache(NamedTuple):
    """Cache of one ensemble step: the MLP cache and the state dimension n."""

    mlp: MLPCache
    n: int


def model_step(model: Params, s: np.ndarray, a: np.ndarray) -> tuple[np.ndarray, np.ndarray, ModelStepCache]:
    """One step of every particle: s (M, B, n), a (M, B, m) -> s_next (M, B, n), r (M, B)."""
    y, cache = forward(model, _model_input(model, s, a))
    n = s.shape[-1]
    return s + y[..., :n], y[..., n], ModelStepCache(cache, n)


def model_predict(model: Params, s: np.ndarray, a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """`model_step` without its cache (see `mlp.predict`): s_next (M, B, n), r (M, B)."""
    y = predict(model, _model_input(model, s, a))
    n = s.shape[-1]
    return s + y[..., :n], y[..., n]


def _model_input(model: Params, s: np.ndarray, a: np.ndarray) -> np.ndarray:
    """[s, a] (M, B, n + m), after the checks that `forward` cannot make: matching batches, n + 1 outputs."""
    if s.shape[:-1] != a.shape[:-1]:
        raise ValueError(f"model step: expected s (M, B, n) and a (M, B, m) of one batch, got {s.shape}, {a.shape}")
    if model["out_mean"].shape != (s.shape[-1] + 1,):
        raise ValueError(f"model step: expected a model of {s.shape[-1] + 1} outputs [s' - s, r] for states of "
                         f"size {s.shape[-1]}, got {model['out_mean'].shape[0]}")
    return np.concatenate([s, a], axis=-1)


def model_step_backward(
    model: Params, cache: ModelStepCache, ds_next: np.ndarray, dr: np.ndarray
) -> tuple[Params, np.ndarray, np.ndarray]:
    """VJP of `model_step`: (ds_next (M, B, n), dr (M, B)) -> (model grads, ds (M, B, n), da (M, B, m))."""
    dy = np.concatenate([ds_next, dr[..., None]], axis=-1)
    grads, dx = backward(model, cache.mlp, dy)
    return grads, ds_next + dx[..., : cache.n], dx[..., cache.n :]


def model_step_input_backward(
    model: Params, cache: ModelStepCache, ds_next: np.ndarray, dr: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """`model_step_backward` without the model gradients (a rollout does not train the models): (ds, da)."""
    dx = input_backward(model, cache.mlp, np.concatenate([ds_next, dr[..., None]], axis=-1))
    return ds_next + dx[..., : cache.n], dx[..., cache.n :]


def model_loss(
    model: Params, s: np.ndarray, a: np.ndarray, s_next: np.ndarray, r: np.ndarray
) -> tuple[float, Params]:
    """Eq. (1) and its gradient. Per-particle batches: s (M, b, n), a (M, b, m), s_next (M, b, n), r (M, b)."""
    s = as_f64(s, "model_loss s", (None, None, None))
    M, b, n = s.shape
    if b == 0:  # a mean over no transitions is NaN
        raise ValueError(f"model_loss s: expected a batch (M, b, n) of b >= 1 transitions per particle, got {s.shape}")
    s_next = as_f64(s_next, "model_loss s_next", (M, b, n))
    a, r = as_f64(a, "model_loss a", (M, b, None)), as_f64(r, "model_loss r", (M, b))
    x = np.concatenate([s, a], axis=-1)
    target = np.concatenate([s_next - s, r[..., None]], axis=-1)
    y, cache = forward(model, x)
    out_std = model["out_std"]
    resid = (y - target) / out_std
    count = resid.shape[0] * resid.shape[1]
    loss = float(np.sum(resid * resid) / count)
    grads = param_backward(model, cache, 2.0 * resid / out_std / count)
    return loss, grads


def refit_normalizers(model: Params, memory: Memory, input_floor: np.ndarray, target_floor: np.ndarray) -> Params:
    """The model with in/out normalisation recomputed from all of memory, stds floored at input_floor (n + m,)
    and target_floor (n + 1,)."""
    in_mean, in_std = fit_normalizer(np.concatenate([memory.s, memory.a], axis=1), input_floor)
    targets = np.concatenate([memory.s_next - memory.s, memory.r[:, None]], axis=1)
    out_mean, out_std = fit_normalizer(targets, target_floor)
    return {**model, "in_mean": in_mean, "in_std": in_std, "out_mean": out_mean, "out_std": out_std}


def minibatch_indices(rng: np.random.Generator, size: int, steps: int, batch: int) -> np.ndarray:
    """(steps, batch) indices into a dataset of `size`: consecutive epochs, each a fresh permutation."""
    check_rng(rng, "minibatch_indices rng")
    for name, value in (("size", size), ("steps", steps), ("batch", batch)):
        check_int(value, f"minibatch_indices {name}", 1)
    epochs = -(-steps * batch // size)
    order = np.concatenate([rng.permutation(size) for _ in range(epochs)])
    return order[: steps * batch].reshape(steps, batch)


def fit_model(
    model: Params,
    opt: AdamState,
    memory: Memory,
    member_rngs: list[np.random.Generator],
    *,
    steps: int,
    batch_size: int,
    lr: float,
    input_floor: np.ndarray,
    target_floor: np.ndarray,
    adam: dict[str, float],
) -> tuple[Params, AdamState, np.ndarray]:
    """Train every particle on eq. (1) for `steps` minibatch Adam steps. Returns (model, opt, losses (steps,))."""
    if len(member_rngs) != model["W0"].shape[0]:  # one stream per particle
        raise ValueError(f"fit_model: expected {model['W0'].shape[0]} member_rngs, got {len(member_rngs)}")
    try:
        model = refit_normalizers(model, memory, input_floor, target_floor)
    except ScaleOverflowError as err:  # finite data (rewards of 1e308) whose squares overflow: no loss is finite
        raise DivergenceError(f"model loss (eq. 1): the normalisation of its data overflows before model step 0 "
                              f"({err}); stopping the run") from err
    batch = min(batch_size, len(memory))
    # each particle its own batch order, from its own stream (section 5.1)
    idx = np.stack([minibatch_indices(rng, len(memory), steps, batch) for rng in member_rngs], axis=1)
    losses = np.empty(steps)
    for step in range(steps):
        i = idx[step]  # (M, batch)
        loss, grads = model_loss(model, memory.s[i], memory.a[i], memory.s_next[i], memory.r[i])
        losses[step] = check_loss(loss, "model loss (eq. 1)", f"at model step {step}")
        check_gradients(grads, "model loss (eq. 1)", f"at model step {step}")
        model, opt = adam_step(model, grads, opt, lr=lr, **adam)
    return model, opt, losses
