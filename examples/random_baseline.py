"""A uniformly random policy on any task, the baseline for its returns (e.g. Reacher-v5's, issue of section 7.2).

    python examples/random_baseline.py reacher_mujoco --episodes 100 --seeds 0 1 2

Prints one `key=value` line per seed: the mean return over the episodes and over the last tenth of
them, as the DOVE runs report theirs. Actions are drawn from the action space, seeded.
"""

from __future__ import annotations

import argparse

import numpy as np

from dove_ref.flags import positive_int
from dove_ref.tasks import TASKS


def random_returns(task_name: str, episodes: int, seed: int) -> list[float]:
    """Returns of `episodes` episodes of uniformly random actions on the task's env."""
    env = TASKS[task_name].make_env()
    env.action_space.seed(seed)
    returns = []
    for episode in range(episodes):
        env.reset(seed=seed * 100_003 + episode)
        total, done = 0.0, False
        while not done:
            _, r, terminated, truncated, _ = env.step(env.action_space.sample())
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
    args = parser.parse_args(argv)
    for seed in args.seeds:
        returns = np.array(random_returns(args.task, args.episodes, seed))
        tail = returns[-max(1, len(returns) // 10):]
        print(f"task={args.task} policy=random seed={seed} episodes={len(returns)} "
              f"mean_return={returns.mean():.3f} mean_return_last_tenth={tail.mean():.3f}", flush=True)


if __name__ == "__main__":
    main()
