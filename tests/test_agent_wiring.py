"""How `DOVE` wires Algorithm 1 together: which RNG stream is used for what, how often each step of an
episode runs, what carries over from one episode to the next, and the numbers a seed maps to.

Each test here was written against a change that the rest of the suite let through (a mutation test of
the agent): one batch of initial conditions for all B iterations, V rescaled at every iteration, the slow
copy V' restarted each episode, one RNG stream shared by the particles, a reordered initialisation."""

from __future__ import annotations

import copy
import dataclasses

import gymnasium as gym
import numpy as np
import pytest

from dove_ref import DOVE, Config
from dove_ref import agent as agent_module
from dove_ref.agent import FIXED_AT_INIT
from dove_ref.checkpoint import agent_state
from dove_ref.ensemble import refit_normalizers
from dove_ref.mlp import ACTIVATIONS
from tests.agent_envs import pendulum
from tests.builders import TINY_AGENT as TINY
from tests.builders import ready_agent


# --- one episode's offline phase ---------------------------------------------------------------------------
def test_improve_draws_fresh_initial_conditions_for_each_of_its_b_iterations_and_no_more(monkeypatch):
    """Algorithm 1 samples and perturbs initial conditions in every b; the closing diagnostics reuse the last
    batch, so the start stream moves by exactly B draws an episode."""
    agent, _ = ready_agent(dataclasses.replace(TINY, B=4))
    twin = copy.deepcopy(agent)
    draws, given = [], []
    real_draw, real_step = agent.initial_states, agent_module.policy_value_step

    def draw():
        draws.append(real_draw())
        return draws[-1]

    def step(policy, value, model, policy_opt, value_opt, s0, *args, **kwargs):
        given.append(s0)
        return real_step(policy, value, model, policy_opt, value_opt, s0, *args, **kwargs)

    monkeypatch.setattr(agent, "initial_states", draw)
    monkeypatch.setattr(agent_module, "policy_value_step", step)
    agent.improve()
    assert len(draws) == len(given) == 4 and all(s0 is drawn for s0, drawn in zip(given, draws))
    assert not any(np.array_equal(draws[0], d) for d in draws[1:])
    for _ in range(4):
        twin.initial_states()
    assert agent.start_rng.bit_generator.state == twin.start_rng.bit_generator.state


@pytest.mark.parametrize(("tau", "calls"), [(1.0, 1), (0.25, 2)])
def test_v_is_rescaled_once_an_episode_with_its_slow_copy_beside_it(monkeypatch, tau, calls):
    agent, _ = ready_agent(dataclasses.replace(TINY, B=3, value_target_tau=tau))
    seen = []
    real = agent_module.rescale_value_output

    def rescale(value, mean, std):
        seen.append((mean, std))
        return real(value, mean, std)

    monkeypatch.setattr(agent_module, "rescale_value_output", rescale)
    agent.improve()
    assert len(seen) == calls and len(set(seen)) == 1  # V and V' to the same scale, before the first step


def test_the_slow_copy_carries_over_from_one_episode_to_the_next():
    """With value_target_tau < 1, V' of the next episode starts from this episode's V', not from V."""
    agent, _ = ready_agent(dataclasses.replace(TINY, B=1, value_target_tau=0.25))
    agent.improve()
    assert agent.value_target is not None
    other = copy.deepcopy(agent)
    other.value_target = {**other.value_target, "W0": other.value_target["W0"] + 0.5}
    agent.improve()
    other.improve()
    assert not np.array_equal(agent.value_target["W0"], other.value_target["W0"])
    assert not np.array_equal(agent.value["W0"], other.value["W0"])  # V's targets bootstrap from V'


def test_each_episode_collects_then_fits_the_models_then_improves(monkeypatch):
    """Algorithm 1's order; the model fit at model_lr, its normalisers refitted to all of memory every time."""
    env = pendulum()
    cfg = dataclasses.replace(TINY, K=2, model_lr=2e-3, policy_lr=1e-3, value_lr=4e-3)
    agent = DOVE(env.observation_space, env.action_space, cfg)
    calls = []
    real_collect, real_improve, real_fit = agent.collect, agent.improve, agent_module.fit_model

    def fit(model, opt, memory, member_rngs, **kwargs):
        calls.append(("fit", len(memory), kwargs["lr"]))
        fitted = real_fit(model, opt, memory, member_rngs, **kwargs)
        expected = refit_normalizers(model, memory, kwargs["input_floor"], kwargs["target_floor"])
        for key in ("in_mean", "in_std", "out_mean", "out_std"):
            np.testing.assert_array_equal(fitted[0][key], expected[key])
        return fitted

    monkeypatch.setattr(agent, "collect", lambda *a, **k: calls.append(("collect",)) or real_collect(*a, **k))
    monkeypatch.setattr(agent, "improve", lambda *a, **k: calls.append(("improve",)) or real_improve(*a, **k))
    monkeypatch.setattr(agent_module, "fit_model", fit)
    agent.train(env)
    n = cfg.N  # steps an episode
    assert calls == [("collect",), ("fit", n, 2e-3), ("improve",), ("collect",), ("fit", 2 * n, 2e-3), ("improve",)]


def test_each_episode_resets_the_env_with_a_seed_from_the_reset_stream():
    class Resets(gym.Wrapper):
        def __init__(self, env: gym.Env):
            super().__init__(env)
            self.seeds: list[int | None] = []

        def reset(self, *, seed=None, options=None):
            self.seeds.append(seed)
            return self.env.reset(seed=seed, options=options)

    env = Resets(pendulum())
    agent = DOVE(env.observation_space, env.action_space, dataclasses.replace(TINY, seed=5))
    reset = copy.deepcopy(agent.reset_rng)
    agent.collect(env)
    agent.collect(env)
    assert env.seeds == [int(reset.integers(2**31)), int(reset.integers(2**31))]


def test_train_without_a_count_runs_k_more_episodes_each_time():
    env = pendulum()
    agent = DOVE(env.observation_space, env.action_space, dataclasses.replace(TINY, K=2))
    assert [r["episode"] for r in agent.train(env)] == [1, 2]
    assert [r["episode"] for r in agent.train(env)] == [3, 4]


def test_memory_holds_the_actions_the_env_was_given():
    """Pendulum-v1's actions are float32: memory holds them as executed, not the policy's float64 output."""

    class Recorder(gym.Wrapper):
        def __init__(self, env: gym.Env):
            super().__init__(env)
            self.actions: list[np.ndarray] = []

        def step(self, action):
            self.actions.append(np.array(action))
            return self.env.step(action)

    env = Recorder(pendulum())
    agent = DOVE(env.observation_space, env.action_space, dataclasses.replace(TINY, policy_init_scale=1.0))
    agent.collect(env)
    executed = np.stack(env.actions)
    assert executed.dtype == np.float32 and agent.memory.a.dtype == np.float64
    np.testing.assert_array_equal(agent.memory.a, executed.astype(np.float64))
    assert not np.array_equal(agent.memory.a, agent.act(agent.memory.s))  # the float32 rounding shows


# --- RNG streams and what a seed maps to -----------------------------------------------------------------------
def test_every_particle_has_its_own_stream_spawned_from_the_seed():
    env = pendulum()
    cfg = dataclasses.replace(TINY, M=4, seed=7)
    agent = DOVE(env.observation_space, env.action_space, cfg)
    streams = [np.random.default_rng(s) for s in np.random.SeedSequence(7).spawn(3 + 4)]
    _, start, reset, *members = streams
    assert len({id(rng) for rng in agent.member_rngs}) == 4
    for mine, expected in zip([agent.start_rng, agent.reset_rng, *agent.member_rngs], [start, reset, *members]):
        assert mine.bit_generator.state == expected.bit_generator.state


PINNED = {  # Config(seed=3) on Pendulum-v1, with TINY's sizes: sum |w| per weight, the streams' first draws
    "policy/W0": 5.296875772235714, "policy/W1": 0.00013988768474037795, "value/W0": 5.786922858399947,
    "value/W1": 0.017380407117954643, "model/W0": 22.205888367438494,
    "first reset seed": 1894986895, "first start draw": 1529200838,
}


def test_a_seed_maps_to_the_same_networks_and_streams_as_before():
    """Pins the order in which the seed's streams are spawned and used to initialise the networks: any change
    to it changes every run, and the README's per-seed results with it. A deliberate change updates PINNED."""
    env = pendulum()
    agent = DOVE(env.observation_space, env.action_space, dataclasses.replace(TINY, seed=3))
    state = agent_state(agent)
    got = {key: float(np.abs(state[key]).sum()) for key in PINNED if "/" in key}  # no cancellation: no rounding
    got["first reset seed"] = int(agent.reset_rng.integers(2**31))
    got["first start draw"] = int(agent.start_rng.integers(2**31))
    for key, value in PINNED.items():
        assert got[key] == pytest.approx(value, rel=1e-12), key


def _changed(value: object) -> list[object]:
    """Candidate valid changes of a Config field's value, for the test below."""
    if isinstance(value, bool):
        return [not value]
    if isinstance(value, int):
        return [value + 1]
    if isinstance(value, float):
        return [1.0] if value == np.inf else [value * 2, value / 2] if value else [0.5]
    if isinstance(value, tuple):
        return [tuple(w + 1 for w in value)]
    if isinstance(value, str):
        return [name for name in sorted(ACTIVATIONS) if name != value][:1]
    return [50]  # N = None: a number of steps


def test_fixed_at_init_holds_exactly_the_fields_the_new_agent_is_built_from():
    """A field that changes a new agent's networks or streams must be in FIXED_AT_INIT, or replacing the Config
    of a running agent would accept it and do nothing; and every field there must change them."""
    env = pendulum()
    base = dataclasses.replace(TINY, seed=1)
    reference = agent_state(DOVE(env.observation_space, env.action_space, base))
    builds = set()
    for field in dataclasses.fields(Config):
        for candidate in _changed(getattr(base, field.name)):
            try:
                cfg = dataclasses.replace(base, **{field.name: candidate})
            except ValueError:
                continue
            state = agent_state(DOVE(env.observation_space, env.action_space, cfg))
            if state.keys() != reference.keys() or any(
                    key != "config" and not np.array_equal(state[key], reference[key]) for key in state):
                builds.add(field.name)
            break
        else:
            pytest.fail(f"no valid change of Config.{field.name} tried")
    assert builds == {"seed", "M", "model_hidden", "model_activation", "policy_hidden", "policy_activation",
                      "policy_init_scale", "value_hidden", "value_activation", "value_init_scale"}
    assert builds == set(FIXED_AT_INIT)
    agent = DOVE(env.observation_space, env.action_space, base)
    for name in FIXED_AT_INIT:
        with pytest.raises(ValueError, match=f"DOVE.config: {name} built the agent's networks"):
            agent.config = dataclasses.replace(base, **{name: _changed(getattr(base, name))[0]})


def test_collect_reports_its_progress_every_50_steps():
    env = pendulum()
    agent = DOVE(env.observation_space, env.action_space, dataclasses.replace(TINY, N=100))
    calls = []
    agent.collect(env, on_progress=lambda *call: calls.append(call))
    assert calls == [("collect", 50, 100), ("collect", 100, 100)]


# particle i is trained from stream i: another pairing is as random, but changes every seed's numbers
def test_train_model_gives_particle_i_the_ith_member_stream(monkeypatch):
    agent, _ = ready_agent()
    given = []
    real = agent_module.fit_model
    monkeypatch.setattr(agent_module, "fit_model", lambda model, opt, memory, rngs, **kw:
                        given.append(rngs) or real(model, opt, memory, rngs, **kw))
    agent.train_model()
    assert len(given[0]) == agent.config.M and all(a is b for a, b in zip(given[0], agent.member_rngs))


# train_model hands fit_model the Config's model settings (the rollouts' batch_size, or beta1 for beta2, passed
# every test but the 40 s test_learning)
def test_train_model_fits_with_the_configs_model_settings(monkeypatch):
    cfg = dataclasses.replace(TINY, batch_size=8, model_batch_size=16, model_steps=7, model_lr=2e-3,
                              adam_beta1=0.8, adam_beta2=0.95, adam_eps=1e-7)
    agent, _ = ready_agent(cfg)
    given = []
    real = agent_module.fit_model
    monkeypatch.setattr(agent_module, "fit_model", lambda *args, **kw: given.append(kw) or real(*args, **kw))
    agent.train_model()
    kw = given[0]
    assert (kw["steps"], kw["batch_size"], kw["lr"]) == (7, 16, 2e-3)
    assert kw["adam"] == {"beta1": 0.8, "beta2": 0.95, "eps": 1e-7}
    np.testing.assert_array_equal(kw["input_floor"], agent.input_floor)
    np.testing.assert_array_equal(kw["target_floor"], agent.target_floor)
