"""The three networks of DOVE, built from `Config` and the environment's spaces.

    model  g_i(s, a) -> [s' - s, r]   M particles, ensemble-stacked          eq. (1), section 5.1
    policy pi(s) -> a                 tanh into the action box, deterministic   section 4.2
    value  V(s) -> scalar             optimistic value                          eq. (6)

All three are `mlp` records. The policy and value divide their input by the observation scale (half
the Box range, 1 where unbounded; not centred: in_mean = 0), which is fixed; the model's normalisers are
refitted from memory every episode (see `ensemble.refit_normalizers`). `squash_penalty` is the one term of
the policy step that is ours, not the paper's: a penalty on the policy's pre-tanh output
(Config.squash_penalty).
"""

from __future__ import annotations

import numpy as np

from dove_ref.checks import as_f64, check_number, check_rows
from dove_ref.config import Config
from dove_ref.mlp import Params, forward, init_mlp, param_backward


def init_model(rng: np.random.Generator, n: int, m: int, cfg: Config) -> Params:
    """M particles mapping [s, a] (n + m) to [s' - s, r] (n + 1); each its own initial weights."""
    return init_mlp(rng, (n + m, *cfg.model_hidden, n + 1), hidden_activation=cfg.model_activation, members=cfg.M)


def init_policy(
    rng: np.random.Generator, obs_scale: np.ndarray, centre: np.ndarray, half_range: np.ndarray, cfg: Config
) -> Params:
    """pi(s) = centre + half_range * tanh(...): with a tiny last layer it starts at the box centre.
    obs_scale (n,), centre and half_range (m,)."""
    obs_scale = as_f64(obs_scale, "init_policy obs_scale", (None,))
    centre = as_f64(centre, "init_policy centre", (None,))
    n, m = obs_scale.shape[0], centre.shape[0]
    return init_mlp(
        rng,
        (n, *cfg.policy_hidden, m),
        hidden_activation=cfg.policy_activation,
        output_activation="tanh",
        last_layer_scale=cfg.policy_init_scale,
        in_std=obs_scale,
        out_mean=centre,
        out_std=half_range,
    )


def init_value(rng: np.random.Generator, obs_scale: np.ndarray, cfg: Config) -> Params:
    """V(s) = network(s / obs_scale), obs_scale (n,), starting near 0 (its output scaling is refitted every
    episode)."""
    obs_scale = as_f64(obs_scale, "init_value obs_scale", (None,))
    return init_mlp(
        rng,
        (obs_scale.shape[0], *cfg.value_hidden, 1),
        hidden_activation=cfg.value_activation,
        last_layer_scale=cfg.value_init_scale,
        in_std=obs_scale,
    )


def squash_penalty(policy: Params, s0: np.ndarray, weight: float) -> tuple[float, Params]:
    """P = weight * mean(z^2) over s0 (B, n), z the policy's pre-tanh output, and dP/dtheta.

    Ours, not the paper's (Config.squash_penalty): the policy step ascends J - P, which keeps z where
    tanh still has a gradient.
    """
    weight = check_number(weight, "squash_penalty weight", 0.0, np.inf, open_high=True)
    s0 = as_f64(s0, "squash_penalty s0")
    check_rows(s0, "squash_penalty s0")
    m = policy["out_mean"].shape[0]
    pre_squash = {**policy, "output_activation": np.array("identity"), "out_mean": np.zeros(m), "out_std": np.ones(m)}
    z, cache = forward(pre_squash, s0)
    return weight * float(np.mean(z * z)), param_backward(pre_squash, cache, 2.0 * weight * z / z.size)
