"""`DOVE` given bad spaces, observations or env output raises an error naming what was wrong (and the episode
and step); an episode ends where the env or Config.N ends it, and collect counts its goal steps."""

from __future__ import annotations

import dataclasses

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces

from dove_ref import DOVE
from dove_ref.checkpoint import agent_state
from dove_ref.checks import EnvDataError
from tests.agent_envs import HOPPER_ACT, HOPPER_OBS, Drift, RewardOverride, pendulum
from tests.builders import TINY_AGENT as TINY

HALF_INFINITE_ACT = spaces.Box(np.array([-1.0, 0.0]), np.array([1.0, np.inf]), dtype=np.float64)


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
    before = {k: v.copy() for k, v in agent_state(agent).items()}
    with pytest.raises(EnvDataError, match=r"episode 1, step 1: env.step: reward: expected finite values, found 1"):
        agent.train(RewardOverride(pendulum(), np.nan), episodes=1)
    assert len(agent.memory) == 0 and agent.episode == 0
    for key, value in agent_state(agent).items():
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
