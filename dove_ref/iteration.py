"""One iteration of Algorithm 1's inner loop ('for b <- 1 to Config.B'): a policy step, then value steps, eq. (6).

On a batch s0 of batch_size initial states s0_k (its B in shapes, (B, n), is Config.batch_size):

    policy step: theta <- Adam ascent on J - P,  J = mean_k ucb_k  (eqs. 2-5, by BPTT through the rollout)
    value step:  nu <- Adam descent on mean_k (V(s0_k) - ucb_k)^2, ucb under the updated policy   (eq. 6)
                 (ucb's bootstrap from a slow copy V' of V if Config.value_target_tau < 1; ours)

P is our squash penalty (`networks.squash_penalty`, Config.squash_penalty; not the paper's). `DOVE.improve`
calls this B times per episode on fresh initial states; the benchmark times it, and the oracle's README
section gives its arithmetic for foreign implementations. (Also importable from `dove_ref.agent`.)
"""

from __future__ import annotations

import numpy as np

from dove_ref.adam import AdamState, adam_step
from dove_ref.checks import check_gradients, check_loss
from dove_ref.config import Config
from dove_ref.mlp import Params
from dove_ref.networks import squash_penalty
from dove_ref.rollout import StateBox, ucb_returns, ucb_rollout, ucb_rollout_backward
from dove_ref.value import value_loss


def policy_value_step(
    policy: Params, value: Params, model: Params, policy_opt: AdamState, value_opt: AdamState,
    s0: np.ndarray, cfg: Config, state_box: StateBox | None = None, value_target: Params | None = None,
) -> tuple[tuple[Params, Params, AdamState, AdamState], tuple[float, float, float]]:
    """One iteration of Algorithm 1's inner loop on initial states s0 (B, n), eq. (6).

    Policy step: ascend J = mean(ucb) by BPTT through the ensemble rollout (eqs. 2-5), minus the squash
    penalty P of `networks.squash_penalty` (ours, Config.squash_penalty; skipped when it is 0).
    Value steps (Config.value_steps of them): roll out again under the updated policy and descend
    mean((V(s0) - ucb)^2), ucb fixed within a step and recomputed under the updated V for the next.
    The value targets' V(s_T) is `value_target` if given (the slow copy of Config.value_target_tau; the
    caller moves it), else V; a slow copy does not move between the steps, so its targets are computed
    once. All rollouts clip their predicted states to `state_box` if given (Config.clip_rollout_states).
    Returns the new (policy, value, policy_opt, value_opt) and (J, mean sigma, the first value step's loss).
    """
    kw = {**cfg.rollout_kwargs, "state_box": state_box}
    adam = cfg.adam_kwargs
    out, cache = ucb_rollout(policy, model, value, s0, **kw)
    J = check_loss(out.J, "policy objective J (eq. 6)", "in a policy step")
    grads, _ = ucb_rollout_backward(policy, model, value, out, cache)
    del cache  # T steps of activations, no longer needed
    if cfg.squash_penalty > 0:
        _, penalty_grads = squash_penalty(policy, s0, cfg.squash_penalty)
        grads = {k: g - penalty_grads[k] for k, g in grads.items()}
    check_gradients(grads, "policy objective J (eq. 6)", "in a policy step")
    ascent = {k: -g for k, g in grads.items()}  # Adam descends; we maximise J (- the squash penalty)
    policy, policy_opt = adam_step(policy, ascent, policy_opt, lr=cfg.policy_lr, **adam)
    losses, target = [], None
    for _ in range(cfg.value_steps):
        if target is None or value_target is None:
            target = ucb_returns(policy, model, value if value_target is None else value_target, s0, **kw).ucb
            check_loss(float(target.sum()), "UCB value target (eq. 5)", "in a value step")
        loss, v_grads = value_loss(value, s0, target)
        losses.append(check_loss(loss, "value loss (eq. 6)", "in a value step"))
        check_gradients(v_grads, "value loss (eq. 6)", "in a value step")
        value, value_opt = adam_step(value, v_grads, value_opt, lr=cfg.value_lr, **adam)
    return (policy, value, policy_opt, value_opt), (J, float(out.sigma.mean()), losses[0])
