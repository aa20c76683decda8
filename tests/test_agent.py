"""`DOVE`: reproducibility, the motionless initial policy, bad input, and runs that diverge."""

from __future__ import annotations

import copy
import dataclasses
import importlib

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces

from dove_ref import DOVE, Config, DivergenceError
from dove_ref import agent as agent_module
from dove_ref.adam import adam_init, adam_step
from dove_ref.checkpoint import agent_state
from dove_ref.checks import EnvDataError
from dove_ref.iteration import policy_value_step
from dove_ref.memory import initial_states
from dove_ref.mlp import predict, trainable_keys
from dove_ref.networks import squash_penalty
from dove_ref.rollout import ucb_returns, ucb_rollout, ucb_rollout_backward
from dove_ref.value import explained_variance, value_loss
from tests.builders import TINY_AGENT as TINY
from tests.builders import ready_agent

HOPPER_OBS = spaces.Box(-np.inf, np.inf, (11,), np.float64)  # like MuJoCo Hopper: unbounded 11-d observations
HOPPER_ACT = spaces.Box(-1.0, 1.0, (3,), np.float32)
OFF_CENTRE_ACT = spaces.Box(np.array([0.0, 2.0]), np.array([1.0, 6.0]), dtype=np.float64)  # centre [0.5, 4]
HALF_INFINITE_ACT = spaces.Box(np.array([-1.0, 0.0]), np.array([1.0, np.inf]), dtype=np.float64)


def pendulum() -> gym.Env:
    return gym.make("Pendulum-v1")


class RewardOverride(gym.Wrapper):
    """Pendulum with every reward replaced by a constant (1e308, NaN, ...)."""

    def __init__(self, env: gym.Env, reward: float):
        super().__init__(env)
        self.reward = reward

    def step(self, action):
        obs, _, terminated, truncated, info = self.env.step(action)
        return obs, self.reward, terminated, truncated, info


class Drift(gym.Env):
    """A 2-d point pushed by a 1-d action, no time limit of its own (no spec, no max_episode_steps)."""

    observation_space = spaces.Box(-10.0, 10.0, (2,), np.float64)
    action_space = spaces.Box(-1.0, 1.0, (1,), np.float64)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.s = self.np_random.uniform(-1, 1, 2)
        return self.s.copy(), {}

    def step(self, action):
        self.s = np.clip(self.s + 0.1 * np.array([action[0], -self.s[0]]), -10, 10)
        return self.s.copy(), float(-self.s @ self.s), False, False, {}


def trained(seed: int) -> tuple[DOVE, list[dict]]:
    env = pendulum()
    agent = DOVE(env.observation_space, env.action_space, dataclasses.replace(TINY, seed=seed))
    return agent, agent.train(env)


def state_arrays(agent: DOVE) -> dict[str, np.ndarray]:
    """Every array of the agent's state (networks, Adam moments, memory, RNG streams), as checkpointed."""
    return agent_state(agent)


# --- reproducibility -----------------------------------------------------------------------------------------


def test_same_seed_gives_bit_identical_parameters_and_memory():
    (a, rec_a), (b, rec_b) = trained(3), trained(3)
    assert a.episode == b.episode == 2 and len(a.memory) == 2 * TINY.N
    arrays_a, arrays_b = state_arrays(a), state_arrays(b)
    assert arrays_a.keys() == arrays_b.keys()
    for key in arrays_a:
        assert np.array_equal(arrays_a[key], arrays_b[key]), key
    for ra, rb in zip(rec_a, rec_b):
        assert {k: v for k, v in ra.items() if k != "seconds"} == {k: v for k, v in rb.items() if k != "seconds"}


def test_different_seed_gives_different_parameters():
    (a, _), (b, _) = trained(3), trained(4)
    arrays_a, arrays_b = state_arrays(a), state_arrays(b)
    for key in ("policy/W0", "value/W0", "model/W0", "model/W1", "memory/s", "memory/a"):
        assert not np.array_equal(arrays_a[key], arrays_b[key]), key


def test_training_changes_every_network():
    env = pendulum()
    agent = DOVE(env.observation_space, env.action_space, TINY)
    before = {k: v.copy() for k, v in state_arrays(agent).items()}
    agent.train(env, episodes=1)
    for key in ("policy/W0", "policy/W1", "value/W0", "model/W0", "model/W2"):
        assert not np.array_equal(before[key], state_arrays(agent)[key]), key


# --- the initial policy -----------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("obs_space", "act_space"),
    [
        (pendulum().observation_space, pendulum().action_space),
        (HOPPER_OBS, HOPPER_ACT),
        (spaces.Box(-5.0, 5.0, (4,), np.float32), OFF_CENTRE_ACT),
    ],
)
def test_initial_policy_produces_no_visible_motion(obs_space, act_space):
    cfg = Config()
    agent = DOVE(obs_space, act_space, cfg)
    rng = np.random.default_rng(0)
    n = obs_space.shape[0]
    low = np.where(np.isfinite(obs_space.low), obs_space.low, -100.0)
    high = np.where(np.isfinite(obs_space.high), obs_space.high, 100.0)
    obs = rng.uniform(low, high, (2000, n))
    obs[:500] = rng.standard_normal((500, n))  # near the origin as well as over the whole box
    centre = (act_space.high.astype(np.float64) + act_space.low.astype(np.float64)) / 2.0
    half = (act_space.high.astype(np.float64) - act_space.low.astype(np.float64)) / 2.0
    # the pre-tanh output z = h @ (policy_init_scale W) with |h| <= 1 (tanh) and |W| <= 1/sqrt(d), d the last hidden
    # width: |a - centre| <= half |tanh z| <= half policy_init_scale sqrt(d), a bound that scales with the init
    bound = half * cfg.policy_init_scale * np.sqrt(cfg.policy_hidden[-1])
    actions = agent.act(obs)
    assert actions.shape == (2000, act_space.shape[0]) and actions.dtype == np.float64
    assert np.all(np.abs(actions - centre) <= bound) and np.abs(actions - centre).max() <= 1e-3  # Config's claim
    assert np.abs(actions - centre).max() > bound.min() / 100  # the bound is not vacuous: the policy does act
    for x in obs[:50]:  # one observation at a time, too
        a = agent.act(x)
        assert a.shape == act_space.shape and np.all(np.abs(a - centre) <= bound)


def test_the_networks_read_states_in_units_of_the_observation_scale_and_the_policy_spans_its_box():
    """Policy and V see s / obs_scale (the car's velocity is 0.07 wide, its position 1.8), and a saturated
    policy reaches either bound of an off-centre action box."""
    obs_space = spaces.Box(np.array([-1.2, -0.07]), np.array([0.6, 0.07]), dtype=np.float64)
    agent = DOVE(obs_space, OFF_CENTRE_ACT, Config())
    np.testing.assert_allclose(agent.obs_scale, [0.9, 0.07], rtol=1e-15)  # the Box's half-ranges
    for net in (agent.policy, agent.value):
        np.testing.assert_array_equal(net["in_std"], agent.obs_scale)
    last = f"b{len(Config().policy_hidden)}"
    for sign, bound in ((1.0, OFF_CENTRE_ACT.high), (-1.0, OFF_CENTRE_ACT.low)):
        agent.policy = {**agent.policy, last: np.full(2, sign * 40.0)}  # tanh(+-40) = +-1 in float64
        np.testing.assert_array_equal(agent.act(np.zeros(2)), bound)


def test_act_is_deterministic():
    env = pendulum()
    agent, _ = trained(0)
    obs = np.random.default_rng(1).uniform(env.observation_space.low, env.observation_space.high, (20, 3))
    for x in obs:
        assert np.array_equal(agent.act(x), agent.act(x))
    assert np.array_equal(agent.act(obs), agent.act(obs))
    other = DOVE(env.observation_space, env.action_space, Config(seed=5))
    assert np.array_equal(other.act(obs[0]), DOVE(env.observation_space, env.action_space, Config(seed=5)).act(obs[0]))


# --- bad input --------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("obs_space", "act_space", "match"),
    [
        (spaces.Discrete(3), HOPPER_ACT, r"observation_space: DOVE needs a gymnasium.spaces.Box, got Discrete"),
        (HOPPER_OBS, spaces.Discrete(2), r"action_space: DOVE needs a gymnasium.spaces.Box, got Discrete"),
        (HOPPER_OBS, spaces.MultiBinary(3), r"action_space: DOVE needs a gymnasium.spaces.Box"),
        ("not a space", HOPPER_ACT, r"observation_space: DOVE needs a gymnasium.spaces.Box, got str"),
        (spaces.Box(-1.0, 1.0, (2, 2)), HOPPER_ACT, r"observation_space: expected a 1-d Box of at least one dimension, "
         r"got shape \(2, 2\)"),
        # an empty Box passed these checks and stopped in the networks' sizes check
        (spaces.Box(-1.0, 1.0, (0,)), HOPPER_ACT, r"observation_space: expected a 1-d Box of at least one dimension"),
        (HOPPER_OBS, spaces.Box(-1.0, 1.0, (0,)), r"action_space: expected a 1-d Box of at least one dimension"),
        (HOPPER_OBS, spaces.Box(-np.inf, np.inf, (3,)), r"action_space: expected finite bounds"),
        (HOPPER_OBS, HALF_INFINITE_ACT, r"action_space: expected finite"),
        (HOPPER_OBS, spaces.Box(0.0, 0.0, (1,)), r"action_space: expected finite bounds with high > low"),
    ],
)
def test_non_box_or_unbounded_spaces_are_rejected(obs_space, act_space, match):
    with pytest.raises(ValueError, match=match):
        DOVE(obs_space, act_space, TINY)


@pytest.mark.parametrize(
    ("obs", "match"),
    [
        (np.zeros(4), r"observation: expected shape \(3,\) or \(B, 3\), got \(4,\)"),
        (np.zeros((5, 2)), r"observation: expected shape \(3,\) or \(B, 3\), got \(5, 2\)"),
        (np.zeros((2, 5, 3)), r"observation: expected shape \(3,\) or \(B, 3\), got \(2, 5, 3\)"),
        (np.zeros(()), r"observation: expected shape \(3,\) or \(B, 3\), got \(\)"),
        (np.array([0.0, np.nan, 1.0]), r"observation: expected finite values, found 1 NaN/inf"),
        (np.array([[0.0, 1.0, np.inf]]), r"observation: expected finite values"),
        ("abc", r"observation: expected a numeric array"),
    ],
)
def test_act_rejects_bad_observations(obs, match):
    env = pendulum()
    agent = DOVE(env.observation_space, env.action_space, TINY)
    with pytest.raises(ValueError, match=match):
        agent.act(obs)


def test_train_rejects_an_env_whose_spaces_differ_from_the_agents():
    agent = DOVE(HOPPER_OBS, spaces.Box(-2.0, 2.0, (1,), np.float32), TINY)
    with pytest.raises(ValueError, match=r"env observation_space: expected shape \(11,\) \(the agent's\), got \(3,\)"):
        agent.train(pendulum(), episodes=1)
    agent = DOVE(pendulum().observation_space, HOPPER_ACT, TINY)
    with pytest.raises(ValueError, match=r"env action_space: expected shape \(3,\) \(the agent's\), got \(1,\)"):
        agent.train(pendulum(), episodes=1)
    assert agent.episode == 0 and len(agent.memory) == 0


class StopsAtStep3(Drift):
    """Drift that terminates on its third step."""

    def reset(self, *, seed=None, options=None):
        self.t = 0
        return super().reset(seed=seed, options=options)

    def step(self, action):
        self.t += 1
        obs, reward, _, truncated, info = super().step(action)
        return obs, reward, self.t == 3, truncated, info


def test_an_episode_ends_where_the_env_truncates_or_terminates_it_before_config_n():
    for env, steps in ((gym.wrappers.TimeLimit(Drift(), max_episode_steps=5), 5), (StopsAtStep3(), 3)):
        agent = DOVE(env.observation_space, env.action_space, TINY)  # TINY.N = 25
        assert agent.collect(env)["steps"] == steps == len(agent.memory)


def test_an_env_without_an_episode_limit_needs_config_n():
    env = Drift()
    agent = DOVE(env.observation_space, env.action_space, TINY)
    records = agent.train(env, episodes=1)  # TINY.N = 25 bounds the episode
    assert records[0]["steps"] == 25
    agent = DOVE(env.observation_space, env.action_space, dataclasses.replace(TINY, N=None))
    with pytest.raises(ValueError, match="max_episode_steps"):
        agent.train(env, episodes=1)


def test_nan_rewards_from_the_env_are_rejected_before_training():
    env = pendulum()
    agent = DOVE(env.observation_space, env.action_space, TINY)
    before = {k: v.copy() for k, v in state_arrays(agent).items()}
    with pytest.raises(EnvDataError, match=r"episode 1, step 1: env.step: reward: expected finite values, found 1"):
        agent.train(RewardOverride(pendulum(), np.nan), episodes=1)
    assert len(agent.memory) == 0 and agent.episode == 0
    for key, value in state_arrays(agent).items():
        if not key.startswith("rng/"):  # the episode's reset seed was drawn before the bad reward came
            assert np.array_equal(value, before[key]), key


def test_nan_observations_from_the_env_are_rejected():
    class NaNObs(gym.Wrapper):
        def step(self, action):
            obs, r, te, tr, info = self.env.step(action)
            return np.full_like(obs, np.nan), r, te, tr, info

    agent = DOVE(pendulum().observation_space, pendulum().action_space, TINY)
    with pytest.raises(EnvDataError, match=r"episode 1, step 1: env.step: observation: expected finite values"):
        agent.train(NaNObs(pendulum()), episodes=1)
    assert len(agent.memory) == 0


class Altered(gym.Wrapper):
    """The pendulum with one output of its `step_number`-th step (or its reset, step 0) replaced by `change`."""

    def __init__(self, env, step_number, change):
        super().__init__(env)
        self.step_number, self.change, self.steps = step_number, change, 0

    def reset(self, **kwargs):
        self.steps = 0
        obs, info = self.env.reset(**kwargs)
        return (self.change((obs, 0.0, False, False, info))[0] if self.step_number == 0 else obs), info

    def step(self, action):
        self.steps += 1
        out = self.env.step(action)
        return self.change(out) if self.steps == self.step_number else out


@pytest.mark.parametrize(
    ("step_number", "change", "info_keys", "match"),
    [
        (0, lambda o: (np.zeros(4), *o[1:]), (), r"episode 1, env.reset: observation: expected shape \(3,\), got"),
        (3, lambda o: (o[0][:2], *o[1:]), (), r"episode 1, step 3: env.step: observation: expected shape \(3,\)"),
        (2, lambda o: (o[0], np.array([1.0, 2.0]), *o[2:]), (), r"step 2: env.step: reward: expected shape \(\), got"),
        (2, lambda o: (o[0], None, *o[2:]), (), r"step 2: env.step: reward: expected a real numeric array, got None"),
        (1, lambda o: (*o[:4], {"in_goal": "yes"}), (), r"step 1: env.step: info\['in_goal'\]: expected a bool"),
        (1, lambda o: (*o[:4], {"in_goal": np.nan}), (), r"info\['in_goal'\]: expected a bool, got nan"),
        (1, lambda o: (*o[:4], {"in_goal": 2}), (), r"info\['in_goal'\]: expected a bool, got 2"),  # not 0 or 1
        (1, lambda o: (*o[:4], {"in_goal": np.int64(-1)}), (), r"in_goal'\]: expected a bool, got np\.int64\(-1\)"),
        (4, lambda o: o, ("height",), r"step 1: env.step: info: expected the task's info entries \['height'\]"),
        (1, lambda o: (*o[:4], {"height": "tall"}), ("height",), r"step 1: env.step: info\['height'\]: expected a"),
    ],
)
def test_an_envs_bad_output_stops_the_episode_naming_step_and_value(step_number, change, info_keys, match):
    # a missing info key was a bare KeyError, a non-bool in_goal counted as a goal step, a reward of shape (2,)
    # or an observation of another shape went on to memory's checks, which named neither the step nor the env
    agent = DOVE(pendulum().observation_space, pendulum().action_space, TINY)
    with pytest.raises(EnvDataError, match=match):
        agent.collect(Altered(pendulum(), step_number, change), info_keys=info_keys)
    assert len(agent.memory) == 0


def test_in_goal_may_be_a_python_or_numpy_bool_or_0_or_1():
    for flag in (True, np.bool_(True), 1, np.int64(1)):
        agent = DOVE(pendulum().observation_space, pendulum().action_space, TINY)
        record = agent.collect(Altered(pendulum(), 2, lambda o, flag=flag: (*o[:4], {"in_goal": flag})))
        assert record["goal_steps"] == 1, flag


def test_float32_max_observation_bounds_do_not_blow_up_the_initial_conditions():
    """Many gymnasium envs write an unbounded dimension as +-np.finfo(np.float32).max (CartPole's
    velocities, for one). Such a bound must count as unbounded: with it taken as a finite half-range of
    3.4e38, perturb_floor * scale = 1.7e37, and the initial conditions drawn around ordinary O(1) states
    of memory land at ~1e37, where every rollout overflows."""
    big = np.finfo(np.float32).max
    obs_space = spaces.Box(np.array([-1.0, -big], np.float32), np.array([1.0, big], np.float32))
    agent = DOVE(obs_space, spaces.Box(-1.0, 1.0, (1,), np.float32), TINY)
    rng = np.random.default_rng(0)
    states = rng.uniform(-1.0, 1.0, (20, 2))
    agent.memory = agent.memory.add(states, rng.uniform(-1, 1, (20, 1)), states, rng.standard_normal(20))
    s0 = initial_states(agent.memory, agent.start_rng, 64, agent.config.perturb_scale, agent.start_floor)
    assert np.abs(s0).max() < 100.0, f"initial conditions reach {np.abs(s0).max():.3g}"


def test_initial_conditions_stay_in_the_observation_box_and_are_projected():
    """Perturbed initial conditions are clipped to the bounded observation dimensions, or mapped by
    `project_states` when given: for the pendulum onto the unit circle that every real observation lies
    on (unprojected, perturb_scale = 2 puts most of them off it, where the models never get data)."""
    from dove_envs.sparse_pendulum import project_observation

    env = gym.make("dove_envs/SparsePendulum-v0")
    cfg = dataclasses.replace(TINY, perturb_scale=2.0)
    rng = np.random.default_rng(0)
    th, thdot = rng.uniform(-np.pi, np.pi, 50), rng.uniform(-7.9, 7.9, 50)
    states = np.stack([np.cos(th), np.sin(th), thdot], axis=1)
    for project in (None, project_observation):
        agent = DOVE(env.observation_space, env.action_space, cfg, project_states=project)
        agent.memory = agent.memory.add(states, rng.uniform(-2, 2, (50, 1)), states, np.zeros(50))
        s0 = agent.initial_states()
        assert s0.shape == (cfg.batch_size, 3)
        assert np.all(np.abs(s0[:, :2]) <= 1.0)
        if project is None:  # the Box bounds thdot to +-8; the pendulum's projection leaves it alone
            assert np.all(np.abs(s0[:, 2]) <= 8.0)
        radius = np.hypot(s0[:, 0], s0[:, 1])
        if project is None:
            assert np.abs(radius - 1.0).max() > 0.1  # the test can see an unprojected batch
        else:
            np.testing.assert_allclose(radius, 1.0, rtol=0, atol=1e-15)


def test_the_record_shows_how_many_initial_conditions_sit_on_the_observation_box():
    """s0_at_bounds: 0 for unperturbed states inside the Box, 1 when the perturbation dwarfs the Box
    (the clip then puts every initial condition on a bound)."""
    env = Drift()
    rng = np.random.default_rng(0)
    states = rng.uniform(-5.0, 5.0, (50, 2))
    for scale, expected in ((0.0, 0.0), (1e6, 1.0)):
        agent = DOVE(env.observation_space, env.action_space, dataclasses.replace(TINY, perturb_scale=scale))
        agent.memory = agent.memory.add(states, rng.uniform(-1, 1, (50, 1)), states, np.zeros(50))
        assert agent.improve()["s0_at_bounds"] == expected


def test_the_config_caps_the_perturbation_and_leaves_a_share_of_each_batch_unperturbed():
    """Config.perturb_cap in units of the observation scale (Drift's Box: half-range 10), and
    Config.unperturbed_fraction of batch_size = 8 rows, rounded to the nearest (0.35: 2.8 -> 3 rows)."""
    env = Drift()
    rng = np.random.default_rng(0)
    states = rng.uniform(-5.0, 5.0, (50, 2))
    cfg = dataclasses.replace(TINY, perturb_scale=100.0, perturb_cap=1e-3, unperturbed_fraction=0.35)
    agent = DOVE(env.observation_space, env.action_space, cfg)
    agent.memory = agent.memory.add(states, rng.uniform(-1, 1, (50, 1)), states, np.zeros(50))
    draws = copy.deepcopy(agent.start_rng)  # the draws initial_states will make: rows of memory, then the noise
    s0 = agent.initial_states()
    distance = np.abs(s0[:, None, :] - states[None]).max(axis=2)  # (8, 50): to every memory state
    nearest = distance.min(axis=1)
    assert np.all(nearest[:3] == 0.0) and np.all(nearest[3:] > 0.0)
    rows, noise = draws.integers(50, size=8), draws.standard_normal((8, 2))
    noise[:3] = 0.0
    # perturb_scale 100 x the memory's std is far above the cap: std = 1e-3 x the observation scale 10, not 1e-3
    np.testing.assert_array_equal(s0, states[rows] + 1e-3 * np.full(2, 10.0) * noise)


def test_a_projection_of_the_wrong_shape_is_rejected():
    env = pendulum()
    agent = DOVE(env.observation_space, env.action_space, TINY, project_states=lambda s0: s0[:, :2])
    agent.memory = agent.memory.add(np.zeros((3, 3)), np.zeros((3, 1)), np.zeros((3, 3)), np.zeros(3))
    with pytest.raises(ValueError, match=r"project_states\(s0\): expected shape \(8, 3\)"):
        agent.initial_states()


# --- divergence ---------------------------------------------------------------------------------------------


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


def test_the_perturbation_floor_is_in_units_of_the_observation_scale():
    env = Drift()  # half-range 10
    cfg = dataclasses.replace(TINY, perturb_scale=2.0, perturb_floor=0.05)
    agent = DOVE(env.observation_space, env.action_space, cfg)
    state, k = np.array([1.0, -2.0]), 5
    agent.memory = agent.memory.add(np.tile(state, (k, 1)), np.zeros((k, 1)), np.tile(state, (k, 1)), np.zeros(k))
    draws = copy.deepcopy(agent.start_rng)
    s0 = agent.initial_states()
    draws.integers(k, size=cfg.batch_size)
    noise = draws.standard_normal((cfg.batch_size, 2))
    np.testing.assert_allclose(s0, state + 2.0 * 0.05 * 10.0 * noise, rtol=1e-15)  # std(D) = 0: the floor


def test_the_model_normaliser_floors_are_in_units_of_the_spaces():
    obs = spaces.Box(-10.0, 10.0, (2,), np.float64)
    agent = DOVE(obs, OFF_CENTRE_ACT, TINY)  # action half-ranges [0.5, 2]
    k, s, a = 4, np.tile([1.0, 2.0], (4, 1)), np.tile([0.5, 4.0], (4, 1))
    agent.memory = agent.memory.add(s, a, s, np.zeros(k))  # constant data: every std is its floor
    agent.train_model()
    np.testing.assert_allclose(agent.model["in_std"], TINY.input_std_floor * np.array([10.0, 10.0, 0.5, 2.0]))
    np.testing.assert_allclose(agent.model["out_std"], [0.05 * 10.0, 0.05 * 10.0, TINY.reward_std_floor])


def test_a_projection_is_applied_to_the_unclipped_draws():
    """A task's projection replaces the clip to the Box: the pendulum's perturbed thdot may lie beyond +-8."""
    from dove_envs.sparse_pendulum import project_observation

    env = gym.make("dove_envs/SparsePendulum-v0")
    cfg = dataclasses.replace(TINY, perturb_scale=2.0, batch_size=64)
    agent = DOVE(env.observation_space, env.action_space, cfg, project_states=project_observation)
    rng = np.random.default_rng(0)
    th, thdot = rng.uniform(-np.pi, np.pi, 50), rng.uniform(-7.9, 7.9, 50)
    states = np.stack([np.cos(th), np.sin(th), thdot], axis=1)
    agent.memory = agent.memory.add(states, np.zeros((50, 1)), states, np.zeros(50))
    draws = copy.deepcopy(agent.start_rng)
    s0 = agent.initial_states()
    raw = initial_states(agent.memory, draws, cfg.batch_size, cfg.perturb_scale, agent.start_floor)
    np.testing.assert_array_equal(s0, project_observation(raw))
    assert np.abs(s0[:, 2]).max() > 8.0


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


class Short(gym.Env):
    """Terminates after 5 steps; in the goal on steps 1-3; info x = 1 on every step."""

    observation_space = spaces.Box(-10.0, 10.0, (2,), np.float64)
    action_space = spaces.Box(-1.0, 1.0, (1,), np.float64)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.t = 0
        return np.zeros(2), {}

    def step(self, action):
        self.t += 1
        return np.zeros(2), 0.0, self.t == 5, False, {"in_goal": self.t <= 3, "x": 1.0}


def test_collect_counts_every_goal_step_and_averages_info_over_the_episodes_steps():
    env = Short()
    agent = DOVE(env.observation_space, env.action_space, dataclasses.replace(TINY, N=20))
    record = agent.collect(env, info_keys=("x",))
    assert record["steps"] == 5 and record["goal_steps"] == 3 and record["mean_x"] == 1.0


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


def test_s0_at_bounds_counts_a_state_with_one_coordinate_on_a_bound():
    env = Drift()  # Box +-10; floor 0.05 x 10, x 2: noise std 1 in each coordinate
    agent = DOVE(env.observation_space, env.action_space, dataclasses.replace(TINY, batch_size=64))
    k, state = 5, np.array([9.999, 0.0])  # x next to its bound, y far from both
    agent.memory = agent.memory.add(np.tile(state, (k, 1)), np.zeros((k, 1)), np.tile(state, (k, 1)), np.zeros(k))
    at_bounds = agent.improve()["s0_at_bounds"]
    assert 0.3 < at_bounds < 0.7  # about half the draws push x past 10; y never reaches +-10
