"""Spaces, envs and a trained agent shared by the `DOVE` test files (test_agent_*.py): the pendulum, a 2-d
`Drift` with no time limit of its own, a reward override and a trained agent."""

from __future__ import annotations

import dataclasses

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from dove_ref import DOVE
from tests.builders import TINY_AGENT as TINY

HOPPER_OBS = spaces.Box(-np.inf, np.inf, (11,), np.float64)  # like MuJoCo Hopper: unbounded 11-d observations
HOPPER_ACT = spaces.Box(-1.0, 1.0, (3,), np.float32)
OFF_CENTRE_ACT = spaces.Box(np.array([0.0, 2.0]), np.array([1.0, 6.0]), dtype=np.float64)  # centre [0.5, 4]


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
