"""`DOVE`'s offline steps: the policy/value step of eq. (6), V's rescaling, the model fit's floors, the records
of improve and train_model, and the settings (a replaced Config, clip_rollout_states) they run under."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from gymnasium import spaces

from dove_ref import DOVE, Config
from dove_ref import agent as agent_module
from dove_ref.adam import adam_init, adam_step
from dove_ref.iteration import policy_value_step
from dove_ref.mlp import predict, trainable_keys
from dove_ref.networks import squash_penalty
from dove_ref.rollout import ucb_returns, ucb_rollout, ucb_rollout_backward
from dove_ref.value import explained_variance, value_loss
from tests.agent_envs import OFF_CENTRE_ACT, pendulum
from tests.builders import TINY_AGENT as TINY
from tests.builders import ready_agent


def test_the_value_loop_gain_record_discounts_by_gamma_to_the_t(monkeypatch):
    """The record's value_loop_gain is value.value_loop_gain with discount gamma^T, the factor of V(s_T)
    in eq. (3), and the Config's beta."""
    calls, gain = [], agent_module.value_loop_gain

    def spy(v0, v_T, discount, beta):
        calls.append((discount, beta))
        return gain(v0, v_T, discount, beta)

    monkeypatch.setattr(agent_module, "value_loop_gain", spy)
    agent, _ = ready_agent(dataclasses.replace(TINY, T=4, gamma=0.9, beta=0.7))
    agent.improve()
    assert calls == [(0.9**4, 0.7)]


def test_train_model_returns_the_mean_loss_of_the_last_tenth_of_the_steps(monkeypatch):
    agent, _ = ready_agent()
    for losses, expected in ((np.arange(100.0), 94.5), (np.arange(5.0), 4.0)):  # under 10 steps: the last
        monkeypatch.setattr(agent_module, "fit_model", lambda model, opt, *a, losses=losses, **k: (model, opt, losses))
        assert agent.train_model() == expected


def test_the_policy_step_is_adam_ascent_on_j_minus_the_squash_penalty():
    """Its update is Adam's on -(dJ - dP), with dJ from BPTT and dP from `squash_penalty` (each checked
    against finite differences elsewhere); and a small first step from a fresh Adam state raises J - P."""
    agent, s0 = ready_agent()
    cfg = dataclasses.replace(agent.config, squash_penalty=0.5, policy_lr=1e-3, value_lr=3e-2)  # lrs apart
    out, cache = ucb_rollout(agent.policy, agent.model, agent.value, s0, **cfg.rollout_kwargs)
    dJ, _ = ucb_rollout_backward(agent.policy, agent.model, agent.value, out, cache)
    P, dP = squash_penalty(agent.policy, s0, cfg.squash_penalty)
    assert P > 0 and all(np.abs(dP[k]).max() > 0 for k in dP)
    (policy, *_), (J, _, _) = policy_value_step(
        agent.policy, agent.value, agent.model, agent.policy_opt, agent.value_opt, s0, cfg)
    assert J == out.J
    ascent = {k: -(dJ[k] - dP[k]) for k in dJ}
    expected, _ = adam_step(agent.policy, ascent, agent.policy_opt, lr=cfg.policy_lr, **cfg.adam_kwargs)
    for key in expected:
        np.testing.assert_array_equal(policy[key], expected[key])

    def objective(policy_):
        ucb = ucb_returns(policy_, agent.model, agent.value, s0, **cfg.rollout_kwargs)
        return ucb.J - squash_penalty(policy_, s0, cfg.squash_penalty)[0]

    fresh = adam_init(agent.policy, trainable_keys(agent.policy))
    small = dataclasses.replace(cfg, policy_lr=1e-7)
    (stepped, *_), _ = policy_value_step(agent.policy, agent.value, agent.model, fresh, agent.value_opt, s0, small)
    assert objective(stepped) > objective(agent.policy)
    # the default weight acts as well: its step is not the unpenalised one
    args = (agent.policy, agent.value, agent.model, agent.policy_opt, agent.value_opt, s0)
    weights = (0.0, Config().squash_penalty)
    plain, penalised = (policy_value_step(*args, dataclasses.replace(cfg, squash_penalty=w))[0][0] for w in weights)
    assert weights[1] > 0 and any(not np.array_equal(plain[k], penalised[k]) for k in trainable_keys(plain))


def test_value_steps_repeat_the_value_step_against_targets_under_the_updated_value():
    """Config.value_steps = 3: the same policy step as with 1, then three value steps, each against the
    ucb recomputed under the V that the previous one left; the reported loss is the first step's."""
    agent, s0 = ready_agent()
    one = dataclasses.replace(agent.config, value_lr=3e-2, policy_lr=1e-3)  # V's own learning rate
    cfg = dataclasses.replace(one, value_steps=3)
    args = (agent.policy, agent.value, agent.model, agent.policy_opt, agent.value_opt, s0)
    (policy1, value1, _, value_opt1), stats1 = policy_value_step(*args, one)
    (policy3, value3, _, value_opt3), stats3 = policy_value_step(*args, cfg)
    for key in policy1:
        np.testing.assert_array_equal(policy3[key], policy1[key])
    assert stats3 == stats1  # J, sigma, and the loss of the first value step: the same step
    value, opt = value1, value_opt1
    for _ in range(2):
        target = ucb_returns(policy1, agent.model, value, s0, **cfg.rollout_kwargs).ucb
        _, grads = value_loss(value, s0, target)
        value, opt = adam_step(value, grads, opt, lr=cfg.value_lr, **cfg.adam_kwargs)
    assert value_opt3.step == opt.step == 3
    for key in value:
        np.testing.assert_array_equal(value3[key], value[key])
    assert any(not np.array_equal(value3[k], value1[k]) for k in trainable_keys(value1))


def test_clip_rollout_states_clips_the_agents_rollouts_to_the_observation_box(monkeypatch):
    """Config.clip_rollout_states: off by default (no box, the paper's rollout); on, the agent's rollouts
    use the observation Box, and its maps' rollouts too (agent.rollout_kwargs)."""
    env = pendulum()
    plain = DOVE(env.observation_space, env.action_space, TINY)
    assert plain.state_box is None and plain.rollout_kwargs["state_box"] is None
    clipped = DOVE(env.observation_space, env.action_space, dataclasses.replace(TINY, clip_rollout_states=True))
    low, high = clipped.rollout_kwargs["state_box"]
    np.testing.assert_array_equal(low, env.observation_space.low.astype(np.float64))
    np.testing.assert_array_equal(high, env.observation_space.high.astype(np.float64))
    boxes = []

    def spy(*args, **kwargs):  # policy_value_step(policy, value, model, policy_opt, value_opt, s0, cfg, state_box)
        boxes.append(args[7])
        return policy_value_step(*args, **kwargs)

    monkeypatch.setattr(agent_module, "policy_value_step", spy)
    records = clipped.train(env, 1)
    assert np.isfinite(records[0]["J"]) and np.isfinite(records[0]["value_loss"])
    assert len(boxes) == TINY.B  # every step of the episode, with the Box
    assert all(box is not None and np.array_equal(box[0], low) and np.array_equal(box[1], high) for box in boxes)


def test_a_replaced_config_takes_effect_everywhere_and_may_not_change_what_built_the_agent():
    """A run continued with other settings (`agent.config = dataclasses.replace(...)`): every setting the
    agent derives from its Config follows the new one (a box computed once at init would be kept stale),
    and a field that built the networks or the RNG streams cannot change."""
    env = pendulum()
    agent = DOVE(env.observation_space, env.action_space, TINY)
    agent.config = dataclasses.replace(TINY, clip_rollout_states=True, reward_std_floor=7.0, perturb_floor=0.5,
                                       input_std_floor=0.3, target_std_floor=0.2)
    low, high = agent.rollout_kwargs["state_box"]
    np.testing.assert_array_equal(low, env.observation_space.low.astype(np.float64))
    np.testing.assert_array_equal(high, env.observation_space.high.astype(np.float64))
    fresh = DOVE(env.observation_space, env.action_space, agent.config)
    for name in ("input_floor", "target_floor", "start_floor"):
        np.testing.assert_array_equal(getattr(agent, name), getattr(fresh, name), err_msg=name)
    assert agent.target_floor[-1] == 7.0
    for field, value in (("M", TINY.M + 1), ("seed", TINY.seed + 1), ("value_hidden", (3,))):
        with pytest.raises(ValueError, match=rf"^DOVE.config: {field} built the agent's networks"):
            agent.config = dataclasses.replace(TINY, **{field: value})
    with pytest.raises(ValueError, match=r"expected a Config, got dict"):
        agent.config = TINY.to_dict()


def test_policy_value_step_keeps_its_old_import_path() -> None:
    """Moved from agent.py to iteration.py; `from dove_ref.agent import policy_value_step` is documented."""
    assert agent_module.policy_value_step is policy_value_step


def test_the_model_normaliser_floors_are_in_units_of_the_spaces():
    obs = spaces.Box(-10.0, 10.0, (2,), np.float64)
    agent = DOVE(obs, OFF_CENTRE_ACT, TINY)  # action half-ranges [0.5, 2]
    k, s, a = 4, np.tile([1.0, 2.0], (4, 1)), np.tile([0.5, 4.0], (4, 1))
    agent.memory = agent.memory.add(s, a, s, np.zeros(k))  # constant data: every std is its floor
    agent.train_model()
    np.testing.assert_allclose(agent.model["in_std"], TINY.input_std_floor * np.array([10.0, 10.0, 0.5, 2.0]))
    np.testing.assert_allclose(agent.model["out_std"], [0.05 * 10.0, 0.05 * 10.0, TINY.reward_std_floor])


def test_v_is_rescaled_to_the_first_batchs_targets_before_the_first_policy_step(monkeypatch):
    """Once, at b = 1, to the first batch's UCB targets with Config.value_std_floor, leaving V(s) unchanged."""
    for floor in (1e-6, 1e3):  # below the targets' std, and above it
        agent, _ = ready_agent(dataclasses.replace(TINY, B=1, value_std_floor=floor))
        seen, real = [], agent_module.policy_value_step

        def spy(policy, value, model, policy_opt, value_opt, s0, *args, real=real, seen=seen, **kwargs):
            seen.append((policy, value, s0))
            return real(policy, value, model, policy_opt, value_opt, s0, *args, **kwargs)

        monkeypatch.setattr(agent_module, "policy_value_step", spy)
        before = agent.value
        agent.improve()
        policy, value, s0 = seen[0]
        target = ucb_returns(policy, agent.model, before, s0, **agent.rollout_kwargs).ucb
        assert value["out_mean"][0] == target.mean()
        assert value["out_std"][0] == max(target.std(), floor)
        np.testing.assert_allclose(predict(value, s0), predict(before, s0), rtol=1e-10, atol=1e-12)


def test_the_records_explained_variance_is_of_v_against_fresh_targets_of_the_last_batch(monkeypatch):
    agent, _ = ready_agent(dataclasses.replace(TINY, value_std_floor=1e-3))  # below both spreads: the floor hides none
    batches, real = [], agent.initial_states
    monkeypatch.setattr(agent, "initial_states", lambda: batches.append(real()) or batches[-1])
    record = agent.improve()
    s0 = batches[-1]
    fresh = ucb_returns(agent.policy, agent.model, agent.value, s0, **agent.rollout_kwargs).ucb
    v0 = predict(agent.value, s0)[:, 0]
    expected = 1.0 - np.var(fresh - v0) / max(fresh.std(), agent.config.value_std_floor) ** 2
    assert np.isclose(record["explained_variance"], expected, rtol=1e-12, atol=0)
    assert record["explained_variance"] == explained_variance(v0, fresh, agent.config.value_std_floor)


def test_policy_value_step_returns_j_and_the_mean_sigma_of_its_rollout():
    agent, s0 = ready_agent()
    out, _ = ucb_rollout(agent.policy, agent.model, agent.value, s0, **agent.rollout_kwargs)
    _, (J, sigma, _) = policy_value_step(agent.policy, agent.value, agent.model, agent.policy_opt, agent.value_opt,
                                         s0, agent.config)
    assert J == out.J and sigma == out.sigma.mean() and out.sigma.std() > 0
