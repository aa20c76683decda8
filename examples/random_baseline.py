"""Baseline policies on any task or gymnasium env id, for its returns beside DOVE's (e.g. Reacher-v5's, section 7.2).

    python examples/random_baseline.py reacher_mujoco --episodes 100 --seeds 0 1 2                  # random
    python examples/random_baseline.py reacher_mujoco --episodes 100 --seeds 0 1 2 --policy still   # no motion
    python examples/random_baseline.py hopper --episodes 5 --seeds 0 1 --policy hold                 # stands

`random` draws every action uniformly from the action space, seeded. `still` takes the centre of the
action Box at every step: on Reacher, zero torque, what DOVE's initial policy does (it starts without
visible motion), so a DOVE run that learns nothing scores about this. `hold`, on the hopper tasks only, is
a controller, not learned: joint PD torques that hold the initial pose (`hold_pose`), which keep the hopper
up for a whole episode (what standing is worth, beside a learned gait's return). Prints one `key=value` line per
seed: the mean return over the episodes and over the last tenth of them, as the DOVE runs report theirs.
"""

from __future__ import annotations

import argparse
import dataclasses

import numpy as np

from dove_ref.checks import EnvDataError, env_step_values
from dove_ref.flags import Once, check_unique, parse_optional_int, positive_int, seed_int
from dove_ref.tasks import TASKS, get_task

POLICIES = ("random", "still", "hold")
HOLD_TASKS = ("hopper", "hopper_mbbl", "hopper_mujoco")
"""The tasks whose observation is Hopper-v5's: [z, torso angle, 3 joint angles, 6 velocities, 3 of them the joints']."""


def hold_pose(obs: np.ndarray, kp: float = 8.0, kd: float = 0.2) -> np.ndarray:
    """Hopper joint torques a = clip(-kp q - kd dq/dt, -1, 1) (3,), q the thigh, leg and foot angles obs[2:5]
    and dq/dt their rates obs[8:11]: a PD hold of the initial pose (q = 0). Ours, from a coarse grid (kp 0.5-8, kd
    0.05-1): with kp 8 every kd tried keeps the pymunk hopper healthy for 1000 steps, with kp 0.5 none does."""
    return np.clip(-kp * obs[2:5] - kd * obs[8:11], -1.0, 1.0)


def check_policy(task_name: str, policy: str) -> None:
    """ValueError unless `policy` is one of POLICIES and, if it is hold, the task is one of HOLD_TASKS."""
    if policy not in POLICIES:
        raise ValueError(f"policy: expected one of {POLICIES}, got {policy!r}")
    if policy == "hold" and task_name not in HOLD_TASKS:
        raise ValueError(f"policy hold: expected one of the hopper tasks {HOLD_TASKS}, got {task_name!r}")


def baseline_returns(task_name: str, episodes: int, seed: int, policy: str = "random",
                     N: int | None = None) -> list[float]:
    """Returns of `episodes` episodes of the baseline `policy` (one of POLICIES) on the task's env, each
    ended by the env or after N steps (Config.N's bound; None: the env's own time limit only)."""
    check_policy(task_name, policy)
    env = get_task(task_name).make_env()
    env.action_space.seed(seed)
    centre = ((env.action_space.low + env.action_space.high) / 2).astype(env.action_space.dtype)
    returns = []
    for episode in range(episodes):
        obs, _ = env.reset(seed=seed * 100_003 + episode)
        total, done, steps = 0.0, False, 0
        while not done:
            if policy == "hold":
                action = hold_pose(obs).astype(env.action_space.dtype)
            else:
                action = env.action_space.sample() if policy == "random" else centre
            obs, r, terminated, truncated, info = env.step(action)
            r = env_step_values(obs, r, info, env.observation_space.shape[0], (),  # not a NaN mean: EnvDataError
                                f"seed {seed}, episode {episode + 1}, step {steps + 1}")[1]
            total, steps = total + float(r), steps + 1
            done = terminated or truncated or steps == N
        returns.append(total)
    env.close()
    return returns


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], allow_abbrev=False)
    parser.add_argument("task", help=f"a task ({', '.join(TASKS)}) or a gymnasium env id with Box spaces")
    parser.add_argument("--episodes", type=positive_int, default=100, action=Once,
                        help="episodes per seed, >= 1 (default 100)")
    parser.add_argument("--seeds", type=seed_int, nargs="+", action=Once, default=[0], help="seeds, >= 0 (default 0)")
    parser.add_argument("--policy", choices=POLICIES, default="random", action=Once,
                        help="random: uniform actions (default); still: the action Box's centre at every step; "
                             "hold (hopper tasks): joint PD torques that hold the initial pose")
    parser.add_argument("--N", type=parse_optional_int, default=None, action=Once,
                        help="steps per episode at most, >= 1, as a run's --N (default none: the env's time limit)")
    args = parser.parse_args(argv)
    try:
        check_unique("seeds", args.seeds)
        check_policy(args.task, args.policy)
        task = get_task(args.task)
        task.check_env(dataclasses.replace(task.config, N=args.N))  # MuJoCo's envs need the mujoco extra
    except ValueError as error:
        parser.error(str(error))
    for seed in args.seeds:
        try:
            returns = np.array(baseline_returns(args.task, args.episodes, seed, args.policy, args.N))
        except EnvDataError as err:
            raise SystemExit(f"# failed: {err}") from None
        tail = returns[-max(1, len(returns) // 10):]
        print(f"task={args.task} policy={args.policy} seed={seed} episodes={len(returns)} "
              f"mean_return={returns.mean():.3f} mean_return_last_tenth={tail.mean():.3f}", flush=True)


if __name__ == "__main__":
    main()
