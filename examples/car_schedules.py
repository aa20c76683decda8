"""Bang-bang schedules on the sparse mountain car, and where each DOVE run's last episode stands among them.

A schedule pushes with one sign for k steps, with the other for j steps, then with the first again to the
end of the 200-step episode. Its goal steps (steps ending at x >= 0.45) are counted with the env's own
`dynamics`, from its start at rest. For a run, the first push of its last episode is the k steps before
its action first has the other sign than its first action (or is 0); the run is then compared with the
best schedule that begins with that push (README, "Why the hold is short").

    python examples/car_schedules.py                                            # the best schedules
    python examples/car_schedules.py runs/sweep-sparse_mountain_car/dove-seed*  # and each run's last episode

Prints one `key=value` line per first push sign, then one per run directory.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from dove_envs import sparse_mountain_car as car

from dove_ref.checkpoint import load_checkpoint
from dove_ref.tasks import TASKS


def schedule_goal_steps(sign: float, k: np.ndarray, j: np.ndarray) -> np.ndarray:
    """Goal steps of the schedules (sign for k steps, -sign for j, then sign), k and j int arrays of one shape."""
    k, j = np.broadcast_arrays(np.asarray(k), np.asarray(j))
    state = np.broadcast_to(np.array([car.START_POSITION, 0.0]), (*k.shape, 2))
    goal_steps = np.zeros(k.shape, dtype=int)
    for t in range(car.EPISODE_STEPS):
        action = np.where((t >= k) & (t < k + j), -sign, sign)[..., None]
        state = car.dynamics(state, action)
        goal_steps += car.goal(state)
    return goal_steps


def best_schedule(sign: float, k: np.ndarray | int, max_j: int = 150) -> tuple[int, int, int]:
    """(goal steps, k, j) of the best schedule with first push `sign` for one of the steps k, j in 0..max_j."""
    kk, jj = np.meshgrid(np.atleast_1d(k), np.arange(max_j + 1), indexing="ij")
    steps = schedule_goal_steps(sign, kk, jj)
    i = np.unravel_index(np.argmax(steps), steps.shape)
    return int(steps[i]), int(kk[i]), int(jj[i])


def first_push(actions: np.ndarray) -> tuple[float, int]:
    """(sign, k) of an episode's actions (steps,): the sign of the first action (+1 for 0) and the steps
    before an action has the other sign or is 0."""
    sign = 1.0 if actions[0] >= 0 else -1.0
    off = np.flatnonzero(actions * sign <= 0)
    return sign, int(off[0]) if off.size else len(actions)


def last_episode(run_dir: Path) -> tuple[np.ndarray, int]:
    """The actions (200,) of a car run's last episode, from its checkpoint, and its goal steps."""
    env = TASKS["sparse_mountain_car"].make_env()
    agent = load_checkpoint(run_dir / "checkpoint.npz", env.observation_space, env.action_space)
    if agent.memory.dims != (2, 1) or len(agent.memory) < car.EPISODE_STEPS:
        raise ValueError(f"{run_dir}: expected a sparse_mountain_car run of at least one episode")
    tail = slice(-car.EPISODE_STEPS, None)
    return agent.memory.a[tail, 0], int(car.goal(agent.memory.s_next[tail]).sum())


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("runs", nargs="*", type=Path, help="run directories of sparse_mountain_car")
    args = parser.parse_args(argv)
    for sign in (-1.0, 1.0):
        goal_steps, k, j = best_schedule(sign, np.arange(1, 121))
        print(f"best first_push={sign:+.0f} k={k} j={j} goal_steps={goal_steps}", flush=True)
    for run_dir in args.runs:
        actions, goal_steps = last_episode(run_dir)
        sign, k = first_push(actions)
        best, _, j = best_schedule(sign, k)
        print(f"run={run_dir} first_push={sign:+.0f} k={k} goal_steps={goal_steps} "
              f"best_with_that_push={best} best_j={j}", flush=True)


if __name__ == "__main__":
    main()
