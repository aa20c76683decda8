"""Config.value_target_tau: the value targets' bootstrap from a slow copy V' of V (value.polyak_average)."""

import dataclasses

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from dove_ref import Config
from dove_ref.adam import adam_step
from dove_ref.checkpoint import agent_state, restore_agent
from dove_ref.iteration import policy_value_step
from dove_ref.mlp import trainable_keys
from dove_ref.rollout import ucb_returns
from dove_ref.value import polyak_average, value_loss
from tests.builders import TINY_AGENT, random_mlp, ready_agent, seeds


@given(seed=seeds, width=st.integers(1, 6), tau=st.floats(1e-3, 0.999))
def test_polyak_average_moves_each_weight_tau_of_the_way_and_keeps_vs_other_entries(seed, width, tau):
    rng = np.random.default_rng(seed)
    value = random_mlp(rng, (3, width, 1), "tanh")
    slow = {**random_mlp(rng, (3, width, 1), "tanh"), "out_mean": value["out_mean"], "out_std": value["out_std"]}
    mixed = polyak_average(slow, value, tau)
    assert mixed.keys() == value.keys()
    for key in trainable_keys(value):
        np.testing.assert_array_equal(mixed[key], (1.0 - tau) * slow[key] + tau * value[key])
        assert not np.array_equal(mixed[key], value[key])
    for key in set(value) - set(trainable_keys(value)):
        assert mixed[key] is value[key]
    assert polyak_average(slow, value, 1.0) is value


@pytest.mark.parametrize("tau", [0.0, -0.1, 1.5, float("nan")])
def test_a_tau_outside_zero_one_is_refused_by_config_and_by_polyak_average(tau):
    value = random_mlp(np.random.default_rng(0), (3, 4, 1), "tanh")
    with pytest.raises(ValueError, match=r"polyak_average tau: expected a number in \(0, 1\]"):
        polyak_average(value, value, tau)
    with pytest.raises(ValueError, match=r"Config.value_target_tau: expected a value in \(0, 1\]"):
        Config(value_target_tau=tau)


def test_polyak_average_refuses_a_copy_of_another_network():
    rng = np.random.default_rng(0)
    with pytest.raises(ValueError, match="the slow copy to have V's keys and shapes"):
        polyak_average(random_mlp(rng, (3, 5, 1), "tanh"), random_mlp(rng, (3, 4, 1), "tanh"), 0.5)


def test_the_value_step_fits_v_to_targets_whose_bootstrap_is_the_slow_copy():
    """The policy step does not see V' (same policy, J and sigma); the value step descends on the ucb of
    the updated policy with V'(s_T) in place of V(s_T); V' = V gives the step without it, bit for bit."""
    agent, s0 = ready_agent()
    cfg = agent.config
    args = (agent.policy, agent.value, agent.model, agent.policy_opt, agent.value_opt, s0, cfg)
    (policy, value, _, _), stats = policy_value_step(*args)
    (_, same, _, _), same_stats = policy_value_step(*args, value_target=agent.value)
    assert same_stats == stats and all(np.array_equal(same[k], value[k]) for k in value)
    slow = {**agent.value, "W1": 3.0 * agent.value["W1"], "b1": agent.value["b1"] + 1.0}
    (policy_s, value_s, _, _), stats_s = policy_value_step(*args, value_target=slow)
    assert all(np.array_equal(policy_s[k], policy[k]) for k in policy) and stats_s[:2] == stats[:2]
    target = ucb_returns(policy, agent.model, slow, s0, **cfg.rollout_kwargs).ucb
    loss, grads = value_loss(agent.value, s0, target)
    expected, _ = adam_step(agent.value, grads, agent.value_opt, lr=cfg.value_lr, **cfg.adam_kwargs)
    assert stats_s[2] == loss != stats[2]
    for key in value:
        np.testing.assert_array_equal(value_s[key], expected[key])


def test_value_steps_against_a_slow_copy_all_descend_on_its_one_target():
    """V' does not move between the value steps of an iteration, so each of them fits the same targets;
    against V itself each step's targets are recomputed under the V the previous step left."""
    agent, s0 = ready_agent()
    cfg = dataclasses.replace(agent.config, value_steps=3)
    slow = {**agent.value, "W1": 3.0 * agent.value["W1"], "b1": agent.value["b1"] + 1.0}
    args = (agent.policy, agent.value, agent.model, agent.policy_opt, agent.value_opt, s0, cfg)
    (policy, value, _, value_opt), (_, _, first_loss) = policy_value_step(*args, value_target=slow)
    for target_net in (slow, None):
        expected, opt = agent.value, agent.value_opt
        for step in range(3):
            target = ucb_returns(policy, agent.model, target_net or expected, s0, **cfg.rollout_kwargs).ucb
            loss, grads = value_loss(expected, s0, target)
            if step == 0 and target_net is slow:
                assert loss == first_loss
            expected, opt = adam_step(expected, grads, opt, lr=cfg.value_lr, **cfg.adam_kwargs)
        if target_net is slow:
            assert all(np.array_equal(value[k], expected[k]) for k in value)
            assert opt.step == value_opt.step == agent.value_opt.step + 3
        else:  # the reference loop is the one without a slow copy
            (_, plain, _, _), _ = policy_value_step(*args)
            assert all(np.array_equal(plain[k], expected[k]) for k in plain)
            assert not all(np.array_equal(plain[k], value[k]) for k in plain)


def test_the_agent_keeps_no_slow_copy_at_tau_one_and_moves_it_after_each_iteration_below():
    """With B = 1 the iteration's targets are the same for every tau (V' starts as V, rescaled with it),
    so V ends the same, and V' = (1 - tau) R + tau V with one R, V's weights after the rescale."""
    cfg = dataclasses.replace(TINY_AGENT, B=1)
    plain, _ = ready_agent(cfg)
    plain.improve()
    assert plain.value_target is None
    starts = {}
    for tau in (0.25, 0.5):
        agent, _ = ready_agent(dataclasses.replace(cfg, value_target_tau=tau))
        agent.improve()
        slow = agent.value_target
        assert slow.keys() == agent.value.keys()
        np.testing.assert_array_equal(slow["out_std"], agent.value["out_std"])
        for key in trainable_keys(slow):
            np.testing.assert_array_equal(agent.value[key], plain.value[key])
            starts.setdefault(key, []).append((slow[key] - agent.value[key]) / (1.0 - tau))
    for key, (a, b) in starts.items():
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-15)
        assert np.abs(a).max() > 1e-6, key  # R differs from V: the iteration moved V


def test_a_restored_agent_with_a_slow_copy_goes_on_bit_for_bit():
    agent, _ = ready_agent(dataclasses.replace(TINY_AGENT, value_target_tau=0.25))
    env = gym.make("Pendulum-v1")
    agent.improve()
    state = agent_state(agent)
    assert any(k.startswith("value_target/") for k in state)
    twin = restore_agent(state, env.observation_space, env.action_space)
    a, b = agent.train(env, 1)[0], twin.train(env, 1)[0]
    assert {k: v for k, v in a.items() if k != "seconds"} == {k: v for k, v in b.items() if k != "seconds"}
    for key in agent.value_target:
        np.testing.assert_array_equal(agent.value_target[key], twin.value_target[key])
    plain, _ = ready_agent()
    assert not any(k.startswith("value_target/") for k in agent_state(plain))
