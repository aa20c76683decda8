"""The tasks as the README's and examples/probes.md's results were run: each task's Config (its differences from
Config()), env, env arguments, goal region and projection of initial conditions, written out, so that a change
to one is seen (and its results run again)."""

from __future__ import annotations

import dataclasses

from dove_envs import sparse_mountain_car, sparse_pendulum

from dove_ref import Config
from dove_ref.tasks import TASKS

TASK_CONFIGS = {
    "sparse_pendulum": {},
    "sparse_mountain_car": {"K": 12, "B": 25, "T": 25, "beta": 4.0, "reward_std_floor": 10.0, "perturb_scale": 4.0,
                            "value_lr": 3e-2, "value_hidden": (128,), "value_steps": 5},
    "hopper": {"K": 30, "T": 15, "batch_size": 256, "beta": 1.0, "model_hidden": (200, 200),
               "policy_hidden": (200, 200), "value_hidden": (200, 200), "model_steps": 500},
    "reacher_mujoco": {"K": 100, "squash_penalty": 1.0, "value_target_tau": 0.01},
    "hopper_mujoco": {"K": 100, "T": 15},
    "half_cheetah_mujoco": {"K": 100},
}
TASK_CONFIGS["hopper_mbbl"] = TASK_CONFIGS["hopper"]


def test_each_tasks_config_is_the_one_its_results_were_run_with():
    """The README's tables and examples/probes.md were run with these: a change to one needs them run again."""
    defaults = dataclasses.asdict(Config())
    changed = {name: {k: v for k, v in dataclasses.asdict(task.config).items() if v != defaults[k]}
               for name, task in TASKS.items()}
    assert changed == TASK_CONFIGS


def test_each_tasks_env_and_its_projection_of_initial_conditions():
    assert {name: (t.env_id, t.env_kwargs, t.goal) for name, t in TASKS.items()} == {
        "sparse_pendulum": ("dove_envs/SparsePendulum-v0", (), True),
        "sparse_mountain_car": ("dove_envs/SparseMountainCar-v0", (), True),
        "hopper": ("dove_envs/Hopper-v0", (), False),
        "hopper_mbbl": ("dove_envs/Hopper-v0", (("healthy_reward", 0.0), ("alive_bonus", 1.0),
                                                ("height_cost_weight", 3.0), ("ctrl_cost_weight", 0.1)), False),
        "reacher_mujoco": ("Reacher-v5", (), False),
        "hopper_mujoco": ("Hopper-v5", (("terminate_when_unhealthy", False),), False),
        "half_cheetah_mujoco": ("HalfCheetah-v5", (), False),
    }
    assert TASKS["sparse_pendulum"].project_states is sparse_pendulum.project_observation
    assert TASKS["sparse_mountain_car"].project_states is sparse_mountain_car.project_observation
    assert all(TASKS[name].project_states is None for name in TASKS if not name.startswith("sparse_"))
