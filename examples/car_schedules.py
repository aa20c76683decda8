"""Bang-bang schedules on the sparse mountain car, and where each DOVE run's last episode stands among them.

A schedule pushes with one sign for k steps, with the other for j steps, then with the first again to the
end of the 200-step episode. Its goal steps (steps ending at x >= 0.45) are counted with the env's own
`dynamics`, from its start at rest. For a run, the first push of its last episode is the k steps before
its action first has the other sign than its first action (or is 0); the run is then compared with the
best schedule that begins with that push, over as many steps as the run's episodes have (200, or its
Config.N if fewer; examples/probes.md, "Why the hold is short").

With --value, each run's V is also set against what its policy really gets: at the distinct states that the
schedules (k, j = 0, 2, ..., 60) reach in the rollout's T steps (`states` of them), V(s) and the policy's discounted
return in the env from s (to gamma^t < 1e-3). It prints their correlation and means, and the real T-step value (schedule
rewards + gamma^T return) of the schedule that V ranks first (reward sums + gamma^T V) and of the best. For a
push of all T steps to the left and one to the right, it prints both: how V ranks them (`push_left_value`,
`push_right_value`) and what they are worth (`push_left_real`, `push_right_real`).

A run's line also gives the episode's `first_goal_step`, the step (from 1) that first ends in the goal (0 if
none), and `goal_exits`, how often the car leaves the goal after it: with none, the car stays from that step to
the end of the episode. With --every-episode, each run gets one such line per episode instead of one for its last.

    python examples/car_schedules.py                                            # the best schedules
    python examples/car_schedules.py runs/sweep-sparse_mountain_car/dove-seed*  # and each run's last episode
    python examples/car_schedules.py --every-episode runs/sweep-sparse_mountain_car/dove-seed*
    python examples/car_schedules.py --value runs/sweep-sparse_mountain_car/dove-seed*

Prints one `key=value` line per first push sign, then one per run directory (one per episode with
--every-episode; one more with --value). A sign's line also gives `stops_after`, the steps of that push from
rest after which the car first moves the other way, and `longest_push_over_half`, the longest first push
whose best schedule has more than half of the episode's steps in the goal.
"""

from __future__ import annotations

import argparse
from collections.abc import Iterator
from pathlib import Path

import numpy as np
from dove_envs import sparse_mountain_car as car

from dove_ref.agent import DOVE
from dove_ref.checkpoint import checkpoint_header, load_checkpoint
from dove_ref.mlp import predict
from dove_ref.run_files import read_records
from dove_ref.tasks import TASKS


def schedule_steps(sign: float, k: np.ndarray, j: np.ndarray, steps: int) -> Iterator[tuple[np.ndarray, ...]]:
    """(state, action, next state) at each of the first `steps` steps of the schedules (sign for k steps,
    -sign for j, then sign) from the start, k and j int arrays of one shape; states (..., 2), actions (..., 1)."""
    k, j = np.broadcast_arrays(np.asarray(k), np.asarray(j))
    state = np.broadcast_to(np.array([car.START_POSITION, 0.0]), (*k.shape, 2))
    for t in range(steps):
        action = np.where((t >= k) & (t < k + j), -sign, sign)[..., None]
        next_state = car.dynamics(state, action)
        yield state, action, next_state
        state = next_state


def schedule_goal_steps(sign: float, k: np.ndarray, j: np.ndarray, steps: int = car.EPISODE_STEPS) -> np.ndarray:
    """Goal steps of the schedules (see `schedule_steps`) over an episode of `steps` steps."""
    return sum(car.goal(s_next).astype(int) for _, _, s_next in schedule_steps(sign, k, j, steps))


def best_per_push(sign: float, k: np.ndarray | int, max_j: int = 150,
                  episode_steps: int = car.EPISODE_STEPS) -> tuple[np.ndarray, np.ndarray]:
    """Goal steps (len(k),) of the best schedule with first push `sign` for each of the steps k, over j in
    0..max_j and an episode of `episode_steps` steps, and that schedule's j (len(k),)."""
    kk, jj = np.meshgrid(np.atleast_1d(k), np.arange(max_j + 1), indexing="ij")
    steps = schedule_goal_steps(sign, kk, jj, episode_steps)
    return steps.max(axis=1), steps.argmax(axis=1)


def best_schedule(sign: float, k: np.ndarray | int, max_j: int = 150,
                  episode_steps: int = car.EPISODE_STEPS) -> tuple[int, int, int]:
    """(goal steps, k, j) of the best schedule with first push `sign` for one of the steps k, j in 0..max_j,
    over an episode of `episode_steps` steps."""
    steps, j = best_per_push(sign, k, max_j, episode_steps)
    i = int(np.argmax(steps))
    return int(steps[i]), int(np.atleast_1d(k)[i]), int(j[i])


def stops_after(sign: float) -> int:
    """The steps of a push with `sign` from rest after which the car's velocity first has the other sign."""
    state = np.array([car.START_POSITION, 0.0])
    for t in range(1, car.EPISODE_STEPS + 1):
        state = car.dynamics(state, np.array([sign]))
        if state[1] * sign < 0:
            return t
    raise ValueError(f"a push of {sign:+.0f} from rest never turns the car back")


def longest_push_over_half(best_steps: np.ndarray, episode_steps: int = car.EPISODE_STEPS) -> int:
    """The longest first push k whose best schedule has more than half of the `episode_steps` in the goal (0 if
    none has), from `best_steps` (K,), `best_per_push`'s goal steps for k = 1, ..., K."""
    over = np.flatnonzero(best_steps > episode_steps / 2)
    return int(over[-1]) + 1 if over.size else 0


def first_push(actions: np.ndarray) -> tuple[float, int]:
    """(sign, k) of an episode's actions (steps,): the sign of the first action (+1 for 0) and the steps
    before an action has the other sign or is 0."""
    sign = 1.0 if actions[0] >= 0 else -1.0
    off = np.flatnonzero(actions * sign <= 0)
    return sign, int(off[0]) if off.size else len(actions)


def load_car_run(run_dir: Path) -> tuple[DOVE, list[int]]:
    """The agent of a car run's checkpoint (after its last episode) and the steps of each of its episodes
    (their records', in metrics.jsonl). ValueError if run_dir is not a car run of at least one episode."""
    path = run_dir / "checkpoint.npz"
    if not path.exists():
        raise ValueError(f"{run_dir}: no checkpoint.npz; expected the directory of a sparse_mountain_car run")
    not_a_car_run = f"{run_dir}: expected a sparse_mountain_car run of at least one episode"
    task, _, _ = checkpoint_header(path)
    if task not in (None, "sparse_mountain_car"):  # None: an older checkpoint, checked by its arrays' shapes
        raise ValueError(not_a_car_run)
    car_task = TASKS["sparse_mountain_car"]
    env = car_task.make_env()
    # with the task's projection of initial conditions, so that an agent trained further trains as the run did
    agent = load_checkpoint(path, env.observation_space, env.action_space, car_task.project_states)
    records = read_records(run_dir)[: agent.episode]
    if not records:
        raise ValueError(not_a_car_run)
    steps = [record.get("steps") for record in records]
    # the episodes are cut out of memory by these counts: a wrong one would give another episode's steps
    if not all(isinstance(n, int) and n >= 1 for n in steps) or sum(steps) != len(agent.memory):
        raise ValueError(f"{run_dir}: metrics.jsonl's steps per episode {steps} do not add up to the checkpoint's "
                         f"{len(agent.memory)} transitions; expected the records of that run")
    return agent, steps


def episodes(agent: DOVE, steps: list[int]) -> Iterator[tuple[np.ndarray, np.ndarray]]:
    """The actions (steps[e],) of each episode e of a car run and whether each of its steps ends in the goal
    (steps[e],), from its memory, which holds the episodes in turn."""
    ends = np.cumsum(steps)
    for start, end in zip(ends - steps, ends):
        yield agent.memory.a[start:end, 0], car.goal(agent.memory.s_next[start:end])


def goal_stretch(in_goal: np.ndarray) -> tuple[int, int]:
    """The step (from 1) that first ends in the goal, 0 if none, and how often the car leaves the goal after it."""
    first = int(np.argmax(in_goal)) + 1 if in_goal.any() else 0
    return first, int(np.sum(in_goal[:-1] & ~in_goal[1:]))


def policy_returns(agent: DOVE, states: np.ndarray, tol: float = 1e-3) -> np.ndarray:
    """The agent's policy's discounted return in the env (N,) from each of `states` (N, 2), to gamma^t < tol."""
    gamma, ret = agent.config.gamma, np.zeros(len(states))
    horizon = 1 if gamma == 0 else max(1, int(np.ceil(np.log(tol) / np.log(gamma))))  # gamma 0: the first reward
    for t in range(horizon):
        action = agent.act(states)
        ret += gamma**t * car.reward(states, action)
        states = car.dynamics(states, action)
    return ret


def value_check(agent: DOVE, max_push: int = 60, every: int = 2) -> dict[str, float | int]:
    """V against the policy's real return at the states the schedules (k, j = 0, every, ..., max_push)
    reach in T steps (module docstring)."""
    gamma, T = agent.config.gamma, agent.config.T
    pushes = np.arange(0, max_push + 1, every)
    k, j = (a.ravel() for a in np.meshgrid(pushes, pushes, indexing="ij"))
    ends, reward_sums = [], []
    for sign in (-1.0, 1.0):
        steps = list(schedule_steps(sign, k, j, T))
        ends.append(steps[-1][2])
        reward_sums.append(sum(gamma**t * car.reward(s, a) for t, (s, a, _) in enumerate(steps)))
    s_T, r = np.concatenate(ends), np.concatenate(reward_sums)
    # many schedules end in one state (every k >= T, say): the correlation and means weigh each state once
    states, which = np.unique(s_T, axis=0, return_inverse=True)
    v_states, ret_states = predict(agent.value, states)[:, 0], policy_returns(agent, states)
    v, ret = v_states[which.ravel()], ret_states[which.ravel()]
    real, seen = r + gamma**T * ret, r + gamma**T * v
    left, right = 0, k.size  # k = j = 0: one push for all T steps, left in the first block, right in the second
    # nan where V or the return is the same at every state: no correlation to speak of (and no NumPy warning)
    varied = v_states.std() > 0 and ret_states.std() > 0
    corr = float(np.corrcoef(v_states, ret_states)[0, 1]) if varied else float("nan")
    return {"states": len(states), "corr_value_return": corr, "mean_value": float(v_states.mean()),
            "mean_return": float(ret_states.mean()), "value_pick_real": float(real[np.argmax(seen)]),
            "best_real": float(real.max()), "push_left_value": float(seen[left]),
            "push_right_value": float(seen[right]), "push_left_real": float(real[left]),
            "push_right_real": float(real[right])}


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("runs", nargs="*", type=Path, help="run directories of sparse_mountain_car")
    parser.add_argument("--every-episode", action="store_true",
                        help="compare each episode of a run, not only its last")
    parser.add_argument("--value", action="store_true", help="also set each run's V against its real returns")
    args = parser.parse_args(argv)
    try:  # every directory is checked before the first line of output
        runs = [(run_dir, *load_car_run(run_dir)) for run_dir in args.runs]
    except ValueError as err:
        parser.error(str(err))
    for sign in (-1.0, 1.0):
        steps, js = best_per_push(sign, np.arange(1, 121))  # k = 1, ..., 120
        i = int(np.argmax(steps))
        print(f"best first_push={sign:+.0f} k={i + 1} j={js[i]} goal_steps={steps[i]} stops_after={stops_after(sign)} "
              f"longest_push_over_half={longest_push_over_half(steps)}", flush=True)
    for run_dir, agent, steps in runs:
        numbered = list(enumerate(episodes(agent, steps), start=1))
        for episode, (actions, in_goal) in numbered if args.every_episode else numbered[-1:]:
            sign, k = first_push(actions)
            best, _, j = best_schedule(sign, k, episode_steps=len(actions))
            first_goal, exits = goal_stretch(in_goal)
            print(f"run={run_dir} {f'episode={episode} ' if args.every_episode else ''}first_push={sign:+.0f} "
                  f"k={k} goal_steps={int(in_goal.sum())} best_with_that_push={best} best_j={j} "
                  f"first_goal_step={first_goal} goal_exits={exits}", flush=True)
        if args.value:
            print(f"value run={run_dir} " + " ".join(f"{key}={x:.3f}" if isinstance(x, float) else f"{key}={x}"
                                                     for key, x in value_check(agent).items()), flush=True)


if __name__ == "__main__":
    main()
