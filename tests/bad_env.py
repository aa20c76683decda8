"""A gymnasium env that fails mid-run, for the run script's and the sweep's handling of `EnvDataError`: the
pendulum, whose reward turns NaN at the first step of its second episode. Importing this module registers
it, so `get_task("tests.bad_env:NaNInSecondEpisode-v0")` works in a sweep's spawned workers too."""

import gymnasium as gym
import numpy as np

ENV_ID = "tests.bad_env:NaNInSecondEpisode-v0"


class NaNInSecondEpisode(gym.Wrapper):
    def __init__(self, env: gym.Env):
        super().__init__(env)
        self.episodes = 0

    def reset(self, **kwargs):
        self.episodes += 1
        return self.env.reset(**kwargs)

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        return obs, (np.nan if self.episodes == 2 else reward), terminated, truncated, info


def _make() -> gym.Env:
    return NaNInSecondEpisode(gym.make("Pendulum-v1").unwrapped)


gym.register("NaNInSecondEpisode-v0", entry_point=_make, max_episode_steps=20)
