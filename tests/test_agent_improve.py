"""What `DOVE.improve` records and checks in each episode: J, sigma and the value loss as means over the B
iterations, the divergence check of every iteration's J, V's rescaling to V's own targets (also with a slow copy
V'), and the explained variance and loop gain of V (not V') under the rollouts' state box. Each test was written
for a mutation of agent.py that the suite did not catch."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from dove_ref import DivergenceError
from dove_ref import agent as agent_module
from dove_ref.mlp import predict
from dove_ref.rollout import ucb_returns
from dove_ref.value import explained_variance, value_loop_gain
from tests.builders import TINY_AGENT as TINY
from tests.builders import ready_agent


def _steps_giving(stats):
    """A policy_value_step that returns stats[b] (J, sigma, value loss) in its b-th call, networks unchanged."""
    calls = iter(stats)

    def step(policy, value, model, policy_opt, value_opt, *args, **kwargs):
        return (policy, value, policy_opt, value_opt), np.array(next(calls), dtype=float)
    return step


# the record is the mean over the B iterations (a record of the last one passed the tests before this one)
def test_the_records_j_sigma_and_value_loss_are_means_over_the_b_iterations(monkeypatch):
    agent, _ = ready_agent(dataclasses.replace(TINY, B=3))
    monkeypatch.setattr(agent_module, "policy_value_step",
                        _steps_giving([(1.0, 10.0, 0.5), (2.0, 20.0, 1.0), (6.0, 60.0, 3.0)]))
    record = agent.improve()
    assert (record["J"], record["sigma"], record["value_loss"]) == (3.0, 30.0, 1.5)


# every iteration's J is checked, not only the first's, which is all that the divergence tests trip
def test_a_j_past_the_bound_in_a_later_iteration_stops_the_run_there(monkeypatch):
    agent, _ = ready_agent(dataclasses.replace(TINY, B=3))
    cfg = agent.config
    bound = cfg.divergence_factor * max(float(np.abs(agent.memory.r).max()), cfg.reward_std_floor) / (1 - cfg.gamma)
    monkeypatch.setattr(agent_module, "policy_value_step",
                        _steps_giving([(0.5 * bound, 0.0, 0.0), (-2.0 * bound, 0.0, 0.0), (0.0, 0.0, 0.0)]))
    with pytest.raises(DivergenceError, match=r"^policy objective J \(eq. 6\) = \S+ in policy step 2 of episode 1 "):
        agent.improve()


# V and V' are scaled to the UCB targets bootstrapped from V itself (what the record's explained_variance
# measures V against), not to those from V'
def test_v_and_its_slow_copy_are_rescaled_to_the_targets_of_v_not_of_the_slow_copy(monkeypatch):
    agent, _ = ready_agent(dataclasses.replace(TINY, B=3, value_target_tau=0.25))
    agent.improve()  # V' now lags V
    assert agent.value_target is not None
    draws, seen = [], []
    real_draw, real_rescale = agent.initial_states, agent_module.rescale_value_output
    monkeypatch.setattr(agent, "initial_states", lambda: draws.append(real_draw()) or draws[-1])
    monkeypatch.setattr(agent_module, "rescale_value_output",
                        lambda value, mean, std: seen.append((value, mean, std)) or real_rescale(value, mean, std))
    policy, value, slow = agent.policy, agent.value, agent.value_target
    agent.improve()
    (v_arg, mean, std), (slow_arg, *_) = seen
    assert v_arg is value and slow_arg is slow
    mine = ucb_returns(policy, agent.model, value, draws[0], **agent.rollout_kwargs).ucb
    theirs = ucb_returns(policy, agent.model, slow, draws[0], **agent.rollout_kwargs).ucb
    assert mine.mean() != theirs.mean()  # the two choices differ here
    assert (mean, std) == (float(mine.mean()), max(float(mine.std()), agent.config.value_std_floor))


# explained_variance is V's, also at tau < 1 (the record's docstring says so)
def test_the_records_explained_variance_is_of_v_not_of_its_slow_copy(monkeypatch):
    agent, _ = ready_agent(dataclasses.replace(TINY, B=3, value_target_tau=0.25, value_std_floor=1e-3))
    agent.improve()
    batches, real = [], agent.initial_states
    monkeypatch.setattr(agent, "initial_states", lambda: batches.append(real()) or batches[-1])
    record = agent.improve()
    s0 = batches[-1]
    fresh = ucb_returns(agent.policy, agent.model, agent.value, s0, **agent.rollout_kwargs)
    v0, v0_slow = predict(agent.value, s0)[:, 0], predict(agent.value_target, s0)[:, 0]
    assert explained_variance(v0, fresh.ucb, 1e-3) != explained_variance(v0_slow, fresh.ucb, 1e-3)
    assert record["explained_variance"] == explained_variance(v0, fresh.ucb, 1e-3)
    cfg = agent.config
    assert record["value_loop_gain"] == value_loop_gain(v0, fresh.v_T, cfg.gamma**cfg.T, cfg.beta)


# the record's fresh rollout runs as the policy step's, in the state box of clip_rollout_states
def test_the_records_explained_variance_and_loop_gain_use_the_state_box_of_clip_rollout_states():
    cfg = dataclasses.replace(TINY, clip_rollout_states=True, value_std_floor=1e-3)
    agent, _ = ready_agent(cfg)
    batches, real = [], agent.initial_states
    agent.initial_states = lambda: batches.append(real()) or batches[-1]
    record = agent.improve()
    s0, v0 = batches[-1], predict(agent.value, batches[-1])[:, 0]
    boxed = ucb_returns(agent.policy, agent.model, agent.value, s0, **agent.rollout_kwargs)
    free = ucb_returns(agent.policy, agent.model, agent.value, s0, **cfg.rollout_kwargs)  # no box
    ev_boxed, ev_free = explained_variance(v0, boxed.ucb, 1e-3), explained_variance(v0, free.ucb, 1e-3)
    gain_boxed = value_loop_gain(v0, boxed.v_T, cfg.gamma**cfg.T, cfg.beta)
    gain_free = value_loop_gain(v0, free.v_T, cfg.gamma**cfg.T, cfg.beta)
    assert ev_boxed != ev_free and gain_boxed != gain_free  # the box matters here: T = 3 steps reach its bounds
    assert record["explained_variance"] == ev_boxed
    assert record["value_loop_gain"] == gain_boxed
