"""Continue a sparse mountain car run with every particle replaced by the car's exact dynamics and reward.

A diagnostic, not DOVE: it asks whether the car's short hold comes from the learned models or from the
policy and value learning. Inside `exact_models()` the rollouts of eqs. (2)-(5) step every particle with
`exact_step` instead of the ensemble, so that

    v' = clip(v + 0.0015 clip(a, -1, 1) - 0.0025 cos 3x, -0.07, 0.07),   x' = clip(x + v', -1.2, 0.6),
    v' = 0 where x' = -1.2 and v' < 0,   r = 1[x' >= 0.45] - 0.01 clip(a, -1, 1)^2,

in float64 (the env rounds to float32 after every step: the two differ by at most about 1e-7). The M
particles agree exactly, so sigma = sqrt(eps_sigma) and beta hardly acts. The indicator has no gradient:
within the horizon only the control cost does, and gamma^T V(s_T) carries the goal. The models are not
trained. The policy and V learn as in `DOVE.train`, on the run's memory and its Config with `--set`'s
changes. `--learned` keeps the agent's own models: plain DOVE, continued with those changes (the run
scripts' `--resume` refuses them).

    python examples/car_exact_model.py runs/sweep-sparse_mountain_car/dove-seed1 --episodes 8
    python examples/car_exact_model.py DIR --episodes 8 --set unperturbed_fraction=1.0 B=100
    python examples/car_exact_model.py DIR --episodes 8 --learned --set unperturbed_fraction=1.0 B=100

Prints one `key=value` line per episode: its goal steps, the first push (as `examples/car_schedules.py`
counts it) and the record's J, sigma and explained_variance; a run that diverges ends with a `stopped: ...` line
and exit status 1. The run directory is only read; `--out DIR` saves the continued agent's checkpoint there,
with the run's records and the new episodes' in its metrics.jsonl (for `car_schedules.py --value DIR`); it refuses
a DIR that holds either file already.
"""

from __future__ import annotations

import argparse
import dataclasses
from collections.abc import Iterator
from contextlib import contextmanager, nullcontext
from pathlib import Path
from typing import NamedTuple

import numpy as np
from car_schedules import first_push, load_car_run
from dove_envs import sparse_mountain_car as car

import dove_ref.rollout
from dove_ref.checkpoint import save_checkpoint
from dove_ref.checks import DivergenceError
from dove_ref.flags import Once, directory, positive_int
from dove_ref.mlp import Params
from dove_ref.run_files import make_dir, read_records, write_records
from dove_ref.runs import format_record
from dove_ref.sweep import parse_overrides
from dove_ref.tasks import TASKS

TASK = TASKS["sparse_mountain_car"]
NOT_SET = {"seed": "the run (its checkpoint holds the RNG states)",
           "K": "--episodes, which counts the episodes to continue"}
"""The Config fields that `--set` refuses here, with what sets them instead."""


class ExactStepCache(NamedTuple):
    """What the VJP of `exact_step` needs, each (M, B): x, the clipped action, and where each clip let its
    input through (the action's, the velocity's and the position's), and where the left wall stopped the car."""

    x: np.ndarray
    force: np.ndarray
    action_free: np.ndarray
    velocity_free: np.ndarray
    position_free: np.ndarray
    wall: np.ndarray


def exact_step(model: Params, s: np.ndarray, a: np.ndarray) -> tuple[np.ndarray, np.ndarray, ExactStepCache]:
    """`ensemble.model_step` with the car's own step: s (M, B, 2), a (M, B, 1) -> s' (M, B, 2), r (M, B).
    `model` is not used."""
    x, v = s[..., 0], s[..., 1]
    force = np.clip(a[..., 0], car.MIN_ACTION, car.MAX_ACTION)
    v_free = v + force * car.POWER - car.HILL * np.cos(3 * x)
    v_next = np.clip(v_free, -car.MAX_SPEED, car.MAX_SPEED)
    x_free = x + v_next
    x_next = np.clip(x_free, car.MIN_POSITION, car.MAX_POSITION)
    wall = (x_next <= car.MIN_POSITION) & (v_next < 0)
    r = (x_next >= car.GOAL_POSITION) - car.CTRL_COST_WEIGHT * force**2
    cache = ExactStepCache(x, force, np.abs(a[..., 0]) <= car.MAX_ACTION, np.abs(v_free) < car.MAX_SPEED,
                           (x_free > car.MIN_POSITION) & (x_free < car.MAX_POSITION), wall)
    return np.stack([x_next, np.where(wall, 0.0, v_next)], axis=-1), r, cache


def exact_predict(model: Params, s: np.ndarray, a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """`ensemble.model_predict` with the car's own step."""
    s_next, r, _ = exact_step(model, s, a)
    return s_next, r


def exact_step_input_backward(model: Params, cache: ExactStepCache, ds_next: np.ndarray,
                              dr: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """VJP of `exact_step`: (ds' (M, B, 2), dr (M, B)) -> (ds (M, B, 2), da (M, B, 1)); 0 through a clip
    that applied and through the wall's stop."""
    dx_free = ds_next[..., 0] * cache.position_free
    dv_next = ds_next[..., 1] * ~cache.wall + dx_free
    dv_free = dv_next * cache.velocity_free
    dx = dx_free + dv_free * (3 * car.HILL) * np.sin(3 * cache.x)
    da = (dv_free * car.POWER - dr * 2 * car.CTRL_COST_WEIGHT * cache.force) * cache.action_free
    return np.stack([dx, dv_free], axis=-1), da[..., None]


@contextmanager
def exact_models() -> Iterator[None]:
    """Inside the block every rollout (`dove_ref.rollout`) steps its particles with the car's exact step."""
    names = ("model_step", "model_predict", "model_step_input_backward")
    saved = [getattr(dove_ref.rollout, name) for name in names]
    for name, exact in zip(names, (exact_step, exact_predict, exact_step_input_backward)):
        setattr(dove_ref.rollout, name, exact)
    try:
        yield
    finally:
        for name, original in zip(names, saved):
            setattr(dove_ref.rollout, name, original)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], allow_abbrev=False)
    parser.add_argument("run", type=Path, help="run directory of sparse_mountain_car (only read)")
    parser.add_argument("--episodes", type=positive_int, default=8, action=Once,
                        help="episodes to continue, >= 1 (default 8)")
    parser.add_argument("--set", nargs="*", action=Once, default=[], metavar="FIELD=VALUE",
                        help="Config changes, as examples/sweep.py's --set, e.g. unperturbed_fraction=1.0 B=100")
    parser.add_argument("--learned", action="store_true", help="keep the agent's learned models (plain DOVE)")
    parser.add_argument("--out", type=directory, action=Once,
                        help="directory to save the continued agent's checkpoint.npz and metrics.jsonl in (the run's "
                             "records and the new episodes')")
    args = parser.parse_args(argv)
    if args.out is not None and args.out.resolve() == args.run.resolve():
        parser.error(f"--out {args.out}: expected another directory than the run's, which is only read")
    try:
        agent, _ = load_car_run(args.run)
        overrides = parse_overrides(TASK, args.set, NOT_SET)
        agent.config = dataclasses.replace(agent.config, **overrides)
        if args.out is not None:
            make_dir(args.out)
            earlier = [name for name in ("checkpoint.npz", "metrics.jsonl") if (args.out / name).exists()]
            if earlier:  # an earlier continuation's, which this one would replace without a word
                raise ValueError(f"--out {args.out} already holds {' and '.join(earlier)}; expected a directory "
                                 "without them: give another, or remove them")
    except ValueError as err:
        parser.error(str(err))
    if not args.learned:
        agent.train_model = lambda: float("nan")  # no model to train: model_loss=nan in the records
    env = TASK.make_env()
    records = read_records(args.run)[: agent.episode]
    with nullcontext() if args.learned else exact_models():
        for _ in range(args.episodes):
            try:
                record = agent.train(env, 1)[0]
                records.append(record)
            except DivergenceError as err:  # the agent is mid-episode: nothing is saved
                print(f"stopped: {err}", flush=True)
                raise SystemExit(1) from None
            sign, k = first_push(agent.memory.a[-record["steps"]:, 0])
            line = {"episode": record["episode"], "goal_steps": record["goal_steps"], "first_push": f"{sign:+.0f}x{k}",
                    **{key: record[key] for key in ("J", "sigma", "explained_variance")}}
            print(format_record(line), flush=True)
    if args.out is not None:  # a run directory as car_schedules.py reads one
        save_checkpoint(agent, args.out / "checkpoint.npz", task=TASK.name)
        write_records(args.out / "metrics.jsonl", records)


if __name__ == "__main__":
    main()
