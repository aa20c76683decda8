"""The tasks of the DOVE paper as gymnasium environments, registered on import.

>>> import gymnasium, dove_envs
>>> env = gymnasium.make("dove_envs/SparsePendulum-v0")

| ID                               | class                  | max_episode_steps |
|----------------------------------|------------------------|-------------------|
| `dove_envs/SparsePendulum-v0`    | `SparsePendulumEnv`    | 200               |
| `dove_envs/SparseMountainCar-v0` | `SparseMountainCarEnv` | 200               |
| `dove_envs/Hopper-v0`            | `HopperEnv`            | 1000              |

Registering is idempotent: an ID that is already registered (a second import, `importlib.reload`)
is left alone, so no "overriding environment" warning is raised.
"""

from __future__ import annotations

import gymnasium

from . import hopper, sparse_mountain_car, sparse_pendulum
from .hopper import HopperEnv
from .sparse_mountain_car import SparseMountainCarEnv
from .sparse_mountain_car import dynamics as mountain_car_dynamics
from .sparse_mountain_car import goal as mountain_car_goal
from .sparse_mountain_car import reward as mountain_car_reward
from .sparse_pendulum import SparsePendulumEnv, angle_normalize
from .sparse_pendulum import dynamics as pendulum_dynamics
from .sparse_pendulum import goal as pendulum_goal
from .sparse_pendulum import observation as pendulum_observation
from .sparse_pendulum import reward as pendulum_reward

ENV_IDS: dict[str, tuple[str, int]] = {
    "dove_envs/SparsePendulum-v0": (
        "dove_envs.sparse_pendulum:SparsePendulumEnv",
        sparse_pendulum.EPISODE_STEPS,
    ),
    "dove_envs/SparseMountainCar-v0": (
        "dove_envs.sparse_mountain_car:SparseMountainCarEnv",
        sparse_mountain_car.EPISODE_STEPS,
    ),
    "dove_envs/Hopper-v0": ("dove_envs.hopper:HopperEnv", hopper.EPISODE_STEPS),
}
"""Gymnasium ID -> (entry point, max_episode_steps)."""


def register_envs() -> None:
    """Register every env of `ENV_IDS` with gymnasium, skipping IDs that are already registered."""
    for env_id, (entry_point, max_episode_steps) in ENV_IDS.items():
        if env_id not in gymnasium.registry:
            gymnasium.register(id=env_id, entry_point=entry_point, max_episode_steps=max_episode_steps)


register_envs()

__all__ = [
    "ENV_IDS",
    "HopperEnv",
    "SparseMountainCarEnv",
    "SparsePendulumEnv",
    "angle_normalize",
    "mountain_car_dynamics",
    "mountain_car_goal",
    "mountain_car_reward",
    "pendulum_dynamics",
    "pendulum_goal",
    "pendulum_observation",
    "pendulum_reward",
    "register_envs",
]
