"""The tasks of the paper, each a `Task`: an env id and the Config defaults we chose for it (Appendix A is
not public: every value here is ours, and was picked on the task named).

    sparse_pendulum      dove_envs/SparsePendulum-v0      section 7.1, Figure 1
    sparse_mountain_car  dove_envs/SparseMountainCar-v0   Appendix B
    hopper               dove_envs/Hopper-v0              section 7.2 (pymunk stand-in for MuJoCo's Hopper)
    hopper_mbbl          dove_envs/Hopper-v0              the same with MBBL's Hopper reward, the paper's benchmark
    reacher_mujoco, hopper_mujoco, half_cheetah_mujoco    MuJoCo's v5 envs (the `mujoco` extra)

`get_task` also makes a Task of any gymnasium env id with Box spaces ("Pendulum-v1"), with the Config defaults.
"""

from __future__ import annotations

import dataclasses
import importlib
import re
from collections.abc import Callable
from dataclasses import dataclass

import gymnasium
import numpy as np
from dove_envs import hopper, sparse_pendulum  # importing dove_envs registers its ids
from dove_envs import sparse_mountain_car as car
from gymnasium.envs import registration

from dove_ref.checks import action_box, box_space
from dove_ref.config import Config
from dove_ref.maps import Plane


@dataclass(frozen=True)
class Task:
    """An environment and the Config defaults we chose for it."""

    name: str
    env_id: str
    config: Config
    env_kwargs: tuple[tuple[str, object], ...] = ()
    plane: Plane | None = None
    """A 2-d state plane for the Figure 1 maps, or None."""
    info_keys: tuple[str, ...] = ()
    """Numeric `info` entries whose episode mean goes into each record (as mean_<key>)."""
    project_states: Callable[[np.ndarray], np.ndarray] | None = None
    """Maps initial conditions onto valid observations (DOVE's `project_states`), or None."""
    goal: bool = True
    """Whether the env has a goal region (info["in_goal"]): only then do a run's closing line and the sweep's
    lines and tables give the episode in which the reward was first found (and a run's, the goal steps)."""

    def make_env(self) -> gymnasium.Env:
        """The task's env, made with its env_kwargs."""
        return gymnasium.make(self.env_id, **dict(self.env_kwargs))

    def check_available(self) -> None:
        """ValueError if the env cannot be made here for want of a package (MuJoCo's: the `mujoco` extra).
        It imports the env's module, which is where gymnasium checks its packages, without making the env."""
        entry_point = gymnasium.spec(self.env_id).entry_point
        try:
            if isinstance(entry_point, str):
                registration.load_env_creator(entry_point)
        except gymnasium.error.DependencyNotInstalled as err:
            text = str(err)
            if "mujoco" in text.lower():  # one command to give: the project's extra, not gymnasium's beside it
                text = re.sub(r",? run `pip install [^`]*`", "", text)
                text += "; for MuJoCo's envs: pip install -e \".[mujoco]\""
            raise ValueError(f"{self.env_id} needs a package that is not installed: {text}") from err

    def check_env(self, cfg: Config) -> None:
        """ValueError unless DOVE can run `cfg` on the env (before a run writes anything): its package is
        installed (`check_available`), its spaces are 1-d Boxes, the action Box is finite, and an episode is
        bounded, by cfg.N or by the env's time limit."""
        self.check_available()
        env = self.make_env()
        try:
            box_space(env.observation_space, f"{self.env_id}: observation_space")
            action_box(env.action_space, f"{self.env_id}: action_space")
            if cfg.N is None and env.spec.max_episode_steps is None:
                raise ValueError(f"{self.env_id} has no time limit (spec.max_episode_steps is None); expected "
                                 "Config.N to bound an episode (a run's --N, a sweep's --set N=...)")
        finally:
            env.close()

    @property
    def dir_name(self) -> str:
        """The name as a run directory's: an env id's "/" and ":" (namespace, module) become "-"."""
        return re.sub(r"[^\w.-]+", "-", self.name)


def pendulum_obs(th: np.ndarray, thdot: np.ndarray) -> np.ndarray:
    """(angle, angular velocity) -> the pendulum's observation [cos th, sin th, thdot]."""
    return sparse_pendulum.observation(np.stack([th, thdot], axis=-1))


def mountain_car_obs(x: np.ndarray, v: np.ndarray) -> np.ndarray:
    """(position, velocity) -> the mountain car's observation [x, v]."""
    return np.stack([x, v], axis=-1)


# Ours. beta 1, not the default 2: at beta 2 V's targets feed on V's own spread over the particles
# (value.value_loop_gain near 1) and two of five seeds stop on the divergence bound before episode 30; at
# beta 1 none does (README, "Pymunk hopper").
HOPPER = Task(name="hopper", env_id="dove_envs/Hopper-v0",
              config=Config(K=30, T=15, B=100, batch_size=256, beta=1.0, model_hidden=(200, 200),
                            policy_hidden=(200, 200), value_hidden=(200, 200), model_steps=500),
              info_keys=("x_velocity", "healthy"), goal=False)

TASKS: dict[str, Task] = {
    "sparse_pendulum": Task(
        name="sparse_pendulum",
        env_id="dove_envs/SparsePendulum-v0",
        config=Config(),  # the Config defaults were chosen on this task
        plane=Plane("angle theta (rad, 0 = upright)", (-np.pi, np.pi), "angular velocity (rad/s)", (-8.0, 8.0),
                    pendulum_obs, goal_x=(-sparse_pendulum.GOAL_ANGLE, sparse_pendulum.GOAL_ANGLE)),
        project_states=sparse_pendulum.project_observation,  # perturbed [cos, sin] back onto the unit circle
    ),
    "sparse_mountain_car": Task(
        name="sparse_mountain_car",
        env_id="dove_envs/SparseMountainCar-v0",
        # Ours, from the probes in examples/probes.md (10 episodes each): a reward prior 10x the goal's reward,
        # wider initial conditions and a longer horizon, so that optimism reaches past what 10 steps of the car can
        # change; V learning 10x faster, so the first episodes' inflated V(s) fades sooner; and V with one tanh
        # layer of 128, since the second of the pendulum's two layers saturated in the first episode and left V flat
        # (explained variance 0; examples/probes.md, "A flat value function"); a quarter of the policy iterations
        # per episode with twice the optimism: at B = 100, beta = 2 four of the five seeds lost the goal after
        # finding it (examples/probes.md, "Fewer iterations per episode"); and five value steps per policy step:
        # with one, V's explained variance had medians of -0.26 to 0.34 per seed and one seed never found the goal;
        # with five, 0.67-0.75, and every seed found it by episode 7 and kept it to episode 12. Continued past K,
        # every seed stops on the divergence check (README, the car's first table).
        config=Config(K=12, B=25, T=25, beta=4.0, reward_std_floor=10.0, perturb_scale=4.0, value_lr=3e-2,
                      value_hidden=(128,), value_steps=5),
        plane=Plane("position x", (car.MIN_POSITION, car.MAX_POSITION), "velocity v", (-car.MAX_SPEED, car.MAX_SPEED),
                    mountain_car_obs, goal_x=(car.GOAL_POSITION, car.MAX_POSITION)),
        project_states=car.project_observation,  # into the Box, never moving left at the left wall
    ),
    "hopper": HOPPER,
    # The same hopper and Config with MBBL's reward (hopper.MBBL_REWARD), the benchmark of section 7.2: an
    # ungated +1 and a height cost -3 (z - 1.3)^2 in place of Hopper-v5's bonus while healthy, which is flat
    # (0) once the hopper has fallen.
    "hopper_mbbl": dataclasses.replace(HOPPER, name="hopper_mbbl", env_kwargs=tuple(hopper.MBBL_REWARD.items())),
    "reacher_mujoco": Task(
        name="reacher_mujoco",
        env_id="Reacher-v5",
        # Ours. With the pendulum's squash penalty (0.01) and V's own targets, seeds 0 and 1 went to full torque
        # within 50 episodes, worse than a random policy. With a penalty 100x larger, some runs still got there:
        # in one (beta 1, seed 1, episode 41) the policy's median |pre-tanh output| grew from 0.08 to 3.8 within
        # one episode's training as V and the policy chased each other (with V frozen, it stayed below 0.25).
        # With value targets from a slow copy of V as well, no seed of five went there, though seed 4's V ran
        # away (README, "Reacher-v5"; examples/probes.md, "Reacher-v5").
        config=Config(K=100, T=10, squash_penalty=1.0, value_target_tau=0.01),
        goal=False,
    ),
    # Without early termination, as the pymunk hopper and MBBL's: DOVE's model rollouts do not model it, and
    # Algorithm 1's episodes are N steps long (Hopper-v5's default ends an episode on the first fall).
    "hopper_mujoco": Task(name="hopper_mujoco", env_id="Hopper-v5", config=Config(K=100, T=15),
                          env_kwargs=(("terminate_when_unhealthy", False),), goal=False),
    "half_cheetah_mujoco": Task(name="half_cheetah_mujoco", env_id="HalfCheetah-v5", config=Config(K=100, T=10),
                                goal=False),
}
"""Every task that the examples and `dove_ref.sweep` know by name."""


def get_task(name: str) -> Task:
    """The task `name` of TASKS; else, if `name` is a gymnasium env id ("Pendulum-v1"; "module:Env-v0" imports
    the module that registers it, as gymnasium.make does), a Task of that env named after it, with the Config
    defaults (ours, chosen on the sparse pendulum, not on that env), no goal region and no map plane. ValueError
    if it is neither; `Task.check_env` then checks the env's spaces."""
    if name in TASKS:
        return TASKS[name]
    module, _, env_id = name.rpartition(":")
    try:
        if module:
            importlib.import_module(module)
        gymnasium.spec(env_id)
    except (gymnasium.error.Error, ImportError) as err:
        raise ValueError(f"{name!r} is neither a task ({', '.join(TASKS)}) nor a registered gymnasium env id "
                         f"({type(err).__name__}: {err})") from None
    return Task(name=name, env_id=env_id, config=Config(), goal=False)
