"""Baseline policies on any task, for its returns beside DOVE's (e.g. Reacher-v5's, section 7.2).

    python examples/random_baseline.py reacher_mujoco --episodes 100 --seeds 0 1 2                  # random
    python examples/random_baseline.py reacher_mujoco --episodes 100 --seeds 0 1 2 --policy still   # no motion

`random` draws every action uniformly from the action space, seeded. `still` takes the centre of the
action Box at every step: on Reacher, zero torque, what DOVE's initial policy does (it starts without
visible motion), so a DOVE run that learns nothing scores about this. Prints one `key=value` line per
seed: the mean return over the episodes and over the last tenth of them, as the DOVE runs report theirs.
"""

from __future__ import annotations

import argparse

import numpy as np

from dove_ref.flags import positive_int
from dove_ref.tasks import TASKS

POLICIES = ("random", "still")


def baseline_returns(task_name: str, episodes: int, seed: int, policy: str = "random") -> list[float]:
    """Returns of `episodes` episodes of the baseline `policy` (one of POLICIES) on the task's env."""
    if policy not in POLICIES:
        raise ValueError(f"policy: expected one of {POLICIES}, got {policy!r}")
    env = TASKS[task_name].make_env()
    env.action_space.seed(seed)
    centre = ((env.action_space.low + env.action_space.high) / 2).astype(env.action_space.dtype)
    returns = []
    for episode in range(episodes):
        env.reset(seed=seed * 100_003 + episode)
        total, done = 0.0, False
        while not done:
            action = env.action_space.sample() if policy == "random" else centre
            _, r, terminated, truncated, _ = env.step(action)
            total += float(r)
            done = terminated or truncated
        returns.append(total)
    env.close()
    return returns


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("task", choices=sorted(TASKS))
    parser.add_argument("--episodes", type=positive_int, default=100, help="episodes per seed, >= 1 (default 100)")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0], help="seeds (default 0)")
    parser.add_argument("--policy", choices=POLICIES, default="random",
                        help="random: uniform actions (default); still: the action Box's centre at every step")
    args = parser.parse_args(argv)
    for seed in args.seeds:
        returns = np.array(baseline_returns(args.task, args.episodes, seed, args.policy))
        tail = returns[-max(1, len(returns) // 10):]
        print(f"task={args.task} policy={args.policy} seed={seed} episodes={len(returns)} "
              f"mean_return={returns.mean():.3f} mean_return_last_tenth={tail.mean():.3f}", flush=True)


if __name__ == "__main__":
    main()
