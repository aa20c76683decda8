"""`DOVE` stops a diverging run with a DivergenceError naming what diverged: an overflowing loss, objective or
gradient, or an objective past Config.divergence_factor's bound."""

from __future__ import annotations

import dataclasses
import importlib

import numpy as np
import pytest

from dove_ref import DOVE, DivergenceError
from dove_ref import agent as agent_module
from dove_ref.iteration import policy_value_step
from tests.agent_envs import RewardOverride, pendulum
from tests.builders import TINY_AGENT as TINY
from tests.builders import ready_agent


def test_huge_rewards_stop_the_run_naming_the_model_loss():
    env = RewardOverride(pendulum(), 1e308)  # finite, so memory takes it; eq. (1) overflows
    agent = DOVE(env.observation_space, env.action_space, TINY)
    with np.errstate(over="ignore", invalid="ignore"), pytest.raises(DivergenceError, match=r"^model loss \(eq. 1\)"):
        agent.train(env, episodes=1)


def test_a_finite_but_runaway_objective_stops_the_run_naming_its_bound():
    """Config.divergence_factor: |J| past factor * max(|r|, reward_std_floor) / (1 - gamma) stops the run;
    a tiny factor puts the first policy step past it. The task Configs' default leaves room (README)."""
    env = pendulum()
    agent = DOVE(env.observation_space, env.action_space, dataclasses.replace(TINY, divergence_factor=1e-12))
    with pytest.raises(DivergenceError, match=r"^policy objective J \(eq. 6\) = \S+ in policy step 1 of "
                       r"episode 1 exceeds \S+ = divergence_factor 1e-12 x .*; stopping the run$"):
        agent.train(env, episodes=1)
    assert agent.episode == 0


def test_the_divergence_bound_is_the_configs_to_one_percent_either_side(monkeypatch):
    """Config.divergence_factor's bound, factor * max(|r| in memory, reward_std_floor) / (1 - gamma): a
    policy step's J at 0.99 of it, of either sign, goes on; at 1.01 of it the run stops."""
    agent, _ = ready_agent()
    cfg = agent.config
    bound = cfg.divergence_factor * max(float(np.abs(agent.memory.r).max()), cfg.reward_std_floor) / (1 - cfg.gamma)

    def step_giving(J: float):
        def step(policy, value, model, policy_opt, value_opt, *args, **kwargs):
            return (policy, value, policy_opt, value_opt), np.array([J, 0.0, 0.0])
        return step

    for J in (0.99 * bound, -0.99 * bound):
        monkeypatch.setattr(agent_module, "policy_value_step", step_giving(J))
        assert agent.improve()["J"] == pytest.approx(J, rel=1e-15)  # the mean of B equal steps' J
    for J in (1.01 * bound, -1.01 * bound):
        monkeypatch.setattr(agent_module, "policy_value_step", step_giving(J))
        with pytest.raises(DivergenceError, match=r"^policy objective J \(eq. 6\)"):
            agent.improve()


def test_an_overflowing_ucb_stops_the_run_naming_the_policy_objective():
    """A value of scale 1e200: the particles' returns differ by ~1e198, their variance overflows to inf."""
    agent, s0 = ready_agent()
    value = {**agent.value, "out_std": np.array([1e200])}
    with np.errstate(over="ignore", invalid="ignore"), pytest.raises(DivergenceError, match=r"^policy objective"):
        policy_value_step(agent.policy, value, agent.model, agent.policy_opt, agent.value_opt, s0, agent.config)


def test_an_overflowing_value_fit_stops_the_run_naming_the_value_loss():
    """V = 1e200 + O(1) everywhere: eta_i = ... + gamma^T 1e200 is finite with an O(1) spread, so J is finite,
    but (V(s0) - ucb)^2 ~ ((1 - gamma^T) 1e200)^2 overflows."""
    agent, s0 = ready_agent()
    value = {**agent.value, "out_mean": np.array([1e200])}
    with np.errstate(over="ignore", invalid="ignore"), pytest.raises(DivergenceError, match=r"^value loss \(eq. 6\)"):
        policy_value_step(agent.policy, value, agent.model, agent.policy_opt, agent.value_opt, s0, agent.config)


@pytest.mark.parametrize("module, name, message", [
    ("dove_ref.iteration", "ucb_rollout_backward", r"^the gradient of policy objective J \(eq. 6\) with respect to "
     r"'W0' became non-finite in a policy step; stopping the run$"),
    ("dove_ref.iteration", "value_loss", r"^the gradient of value loss \(eq. 6\) with respect to 'W0' became "
     r"non-finite in a value step; stopping the run$"),
    ("dove_ref.ensemble", "model_loss", r"^the gradient of model loss \(eq. 1\) with respect to 'W0' became "
     r"non-finite at model step 0; stopping the run$"),
])
def test_a_finite_loss_with_a_non_finite_gradient_stops_the_run_naming_the_parameter(monkeypatch, module, name,
                                                                                       message):
    """An overflow inside a backward pass, under a finite loss, is a divergence (DivergenceError), not the
    ValueError that adam_step gives bad input."""
    target = importlib.import_module(module)
    real = getattr(target, name)

    def inf_in_w0(*args, **kwargs):  # (grads, dx) from the rollout's backward; (loss, grads) from the losses
        first, second = real(*args, **kwargs)
        grads = first if name == "ucb_rollout_backward" else second
        grads = {**grads, "W0": np.full_like(grads["W0"], np.inf)}
        return (grads, second) if name == "ucb_rollout_backward" else (first, grads)

    monkeypatch.setattr(target, name, inf_in_w0)
    env = pendulum()
    agent = DOVE(env.observation_space, env.action_space, TINY)
    with pytest.raises(DivergenceError, match=message):
        agent.train(env, episodes=1)
    assert agent.episode == 0


def test_a_non_finite_value_target_stops_the_run_naming_the_target(monkeypatch):
    """A NaN UCB target is a divergence (DivergenceError), where value_loss's input check would call it bad input
    (ValueError)."""
    from dove_ref import iteration

    real = iteration.ucb_returns
    monkeypatch.setattr(iteration, "ucb_returns", lambda *args, **kwargs: real(*args, **kwargs)._replace(
        ucb=np.full(len(args[3]), np.nan)))  # args: policy, model, value, s0
    agent, s0 = ready_agent()
    with pytest.raises(DivergenceError, match=r"^UCB value target \(eq. 5\) became non-finite \(nan\) in a value step"):
        policy_value_step(agent.policy, agent.value, agent.model, agent.policy_opt, agent.value_opt, s0, agent.config)


def test_the_bound_itself_passes_and_the_next_float_above_it_stops_the_run():
    from dove_ref.checks import check_bounded

    assert check_bounded(-1e5, 1e5, "J", "here", "the bound") == -1e5
    with pytest.raises(DivergenceError, match=r"^J = 1e\+05 here exceeds 1e\+05 = the bound; stopping the run$"):
        check_bounded(np.nextafter(1e5, np.inf), 1e5, "J", "here", "the bound")
