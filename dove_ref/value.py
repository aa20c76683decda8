"""The optimistic value function, eq. (6): fitted value iteration on the UCB return.

    L_value = 1/B sum_b (V(s0_b) - ucb_b)^2,

with ucb (eq. 5) computed by a rollout under the *updated* policy and held fixed (no gradient flows
into the target). Because the target is the UCB return, and not the mean, V is optimistic: it is
biased towards the best particle and carries uncertainty beyond the horizon T (section 5.2).

The targets' bootstrap V(s_T) may come from a slow copy V' of V instead (`polyak_average`,
Config.value_target_tau; ours, not the paper's): fitted value iteration fits V to targets of the V
before it, and V' holds them still while V moves.
"""

from __future__ import annotations

import numpy as np

from dove_ref.checks import as_f64, check_number, check_rows, is_real
from dove_ref.mlp import Params, activation_names, forward, n_layers, param_backward, trainable_keys


def check_one_output(value: Params, where: str) -> None:
    """ValueError unless V has one output: a wider one would broadcast against its (B,) targets."""
    if value["out_mean"].shape != (1,):
        raise ValueError(f"{where}: expected V with one output, got {value['out_mean'].shape[0]}")


def value_loss(value: Params, s0: np.ndarray, target: np.ndarray) -> tuple[float, Params]:
    """Eq. (6), value part: s0 (B, n), target ucb (B,) -> (L_value, dL_value/d value params)."""
    s0 = as_f64(s0, "value_loss s0")
    check_rows(s0, "value_loss s0")
    target = as_f64(target, "value_loss target", s0.shape[:1])
    check_one_output(value, "value_loss")
    v, cache = forward(value, s0)
    resid = v[:, 0] - target
    B = s0.shape[0]
    grads = param_backward(value, cache, (2.0 * resid / B)[:, None])
    return float(np.mean(resid * resid)), grads


def rescale_value_output(value: Params, mean: float, std: float) -> Params:
    """V with output scaling out_mean = mean, out_std = std (1-vectors), and the same function. Ours, not the
    paper's: DOVE.improve refits V's scale to its UCB targets each episode (Config.value_std_floor).

    V = out_mean + out_std * (h @ Wk + bk); the last layer absorbs the change of scaling:
    Wk' = Wk * s / std,  bk' = (bk * s + m - mean) / std,  with m, s the previous out_mean, out_std.
    """
    if not (is_real(mean) and is_real(std) and np.isfinite(mean) and np.isfinite(std) and std > 0.0):
        raise ValueError(f"rescale_value_output: expected a finite mean and a finite std > 0, got {mean!r}, {std!r}")
    if activation_names(value)[1] != "identity":
        raise ValueError("rescale_value_output: expected a value network with an identity output")
    k = n_layers(value) - 1
    m, s = value["out_mean"], value["out_std"]
    new_mean, new_std = np.full_like(m, mean), np.full_like(s, std)
    return {
        **value,
        f"W{k}": value[f"W{k}"] * (s / new_std),
        f"b{k}": (value[f"b{k}"] * s + (m - new_mean)) / new_std,
        "out_mean": new_mean,
        "out_std": new_std,
    }


def explained_variance(v: np.ndarray, target: np.ndarray, std_floor: float) -> float:
    """How much of the targets' spread V explains: 1 - var(target - v) / std^2, v and target (B,).

    std = max(std(target), std_floor), the scale `rescale_value_output` is given, so a constant target
    gives a finite number. 1: V tracks its targets; about 0 (or below), when the targets spread more than
    std_floor: V is flat over the states, e.g. with every tanh unit of a hidden layer saturated, and carries
    nothing past the horizon T. Targets that spread less than std_floor give even a flat V about
    1 - (std(target) / std_floor)^2, near 1 when they spread much less: read it with the targets' spread.
    Ours, as CleanRL's PPO logs it for its critic.
    """
    v, target = as_f64(v, "explained_variance v"), as_f64(target, "explained_variance target")
    if v.shape != target.shape or v.ndim != 1 or v.size == 0:  # no targets have no variance: NaN
        raise ValueError(f"explained_variance: expected v and target of one shape (B,) with B >= 1, got {v.shape}, "
                         f"{target.shape}")
    std = max(float(target.std()), check_number(std_floor, "explained_variance std_floor", 0.0, open_low=True))
    return 1.0 - float(np.var(target - v)) / std**2


def value_loop_gain(v0: np.ndarray, v_T: np.ndarray, discount: float, beta: float) -> float:
    """The factor by which refitting V to its targets (one iteration of fitted value iteration, not one Adam
    value step) would multiply V if every reward were 0: the least-squares G
    with G V(s0_b) ~ discount * (mean_i V(s_T,i) + beta std_i V(s_T,i)), v0 (B,), v_T (M, B) from the
    rollout, discount = gamma^T; nan if V(s0) is 0 on the whole batch.

    The UCB target of eq. (6) holds beta times the particles' spread of gamma^T V(s_T) (eqs. 3-5): V's
    own spread raises its targets. Below 1 the value iteration contracts (beta = 0: G is gamma^T times
    the ratio of V at the rollouts' ends to V at their starts); above 1 the optimism feeds on itself and
    V grows geometrically, until the run diverges. A diagnostic of ours, not the paper's.
    """
    v0, v_T = np.asarray(v0, dtype=np.float64), np.asarray(v_T, dtype=np.float64)  # no finiteness check: a
    if v0.ndim != 1 or v_T.ndim != 2 or v_T.shape[1] != v0.shape[0]:  # diagnostic of a diverging run too
        raise ValueError(f"value_loop_gain: expected v0 (B,) and v_T (M, B), got {v0.shape}, {v_T.shape}")
    norm = float(v0 @ v0)
    if not norm > 0.0:
        return float("nan")
    return discount * float(v0 @ (v_T.mean(axis=0) + beta * v_T.std(axis=0))) / norm


def polyak_average(target: Params, value: Params, tau: float) -> Params:
    """The slow copy V' <- (1 - tau) V' + tau V of the trainable weights, tau in (0, 1]; every other
    entry (normalisers, activations) is V's. tau = 1 returns V itself. Config.value_target_tau."""
    check_number(tau, "polyak_average tau", 0.0, 1.0, open_low=True)
    if target.keys() != value.keys() or any(target[k].shape != value[k].shape for k in value):
        raise ValueError("polyak_average: expected the slow copy to have V's keys and shapes")
    if tau == 1.0:
        return value
    return {**value, **{k: (1.0 - tau) * target[k] + tau * value[k] for k in trainable_keys(value)}}
