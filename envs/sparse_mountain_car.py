"""The continuous mountain car with a sparse reward at the goal (paper Appendix B)."""

from __future__ import annotations

from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from . import render
from ._validation import check_action, check_batch, check_bool, check_nonnegative, check_options

# Constants of gymnasium's MountainCarContinuous-v0.
MIN_ACTION = -1.0
MAX_ACTION = 1.0
MIN_POSITION = -1.2
MAX_POSITION = 0.6
MAX_SPEED = 0.07
POWER = 0.0015
HILL = 0.0025
"""Weight of the hill term HILL cos(3x) that the velocity update subtracts (the original's literal 0.0025)."""
GOAL_POSITION = 0.45
START_POSITION = float(np.float32(-np.pi / 6))
"""The valley bottom x = -pi/6, rounded to float32 like every state of this env (-0.52359879...)."""
CTRL_COST_WEIGHT = 0.01
"""Default weight of the control cost ctrl_cost_weight * a**2, a clipped to [-1, 1]."""
EPISODE_STEPS = 200
"""Episode length: 200 steps, as MBBL's `gym_mountain` (the original MountainCarContinuous-v0 has 999)."""


def _force(action: np.ndarray) -> np.ndarray:
    """The action (...,) as float32 (not yet clipped)."""
    return np.asarray(action, dtype=np.float64).astype(np.float32)[..., 0]


def dynamics(state: np.ndarray, action: np.ndarray) -> np.ndarray:
    """Next state (..., 2) of [x, v] (..., 2) under `action` (..., 1); float64 in and out.

    MountainCarContinuous-v0 stores its state as float32 after every step and, under NumPy 2's
    promotion rules, computes in float32 whenever the state or the action is float32. This function
    reproduces that arithmetic operation for operation, so that it is bit-identical to the original
    stepped from a float32 state with float32 actions: the state and action are rounded to float32;
    the hill term 0.0025 cos(3x) is float64 with 3x a float32 product; an in-range action gives the
    float32 increment a * 0.0015 - hill, a clipped one (the original then uses the Python float +-1.0)
    the float64 increment +-0.0015 - hill rounded to float32; the velocity and position updates and
    clips are float32. The result is returned as float64, so every state lies on the float32 grid.
    """
    return _dynamics(check_batch(state, 2, "mountain car dynamics: state [x, v]"),
                     check_batch(action, 1, "mountain car dynamics: action"))


def _dynamics(state: np.ndarray, action: np.ndarray) -> np.ndarray:
    # `dynamics` without its checks, for `step`, which has checked its action and keeps its own state
    state = np.asarray(state, dtype=np.float64)
    x = state[..., 0].astype(np.float32)
    v = state[..., 1].astype(np.float32)
    a = _force(action)
    hill = HILL * np.cos((3 * x).astype(np.float64))
    in_range = (a >= MIN_ACTION) & (a <= MAX_ACTION)
    increment = np.where(
        in_range,
        a * POWER - hill.astype(np.float32),
        (np.where(a > 0, MAX_ACTION, MIN_ACTION) * POWER - hill).astype(np.float32),
    )
    v = np.clip(v + increment, -MAX_SPEED, MAX_SPEED)
    x = np.clip(x + v, MIN_POSITION, MAX_POSITION)
    v = np.where((x == np.float32(MIN_POSITION)) & (v < 0), np.float32(0.0), v)  # inelastic left wall
    return np.stack([x, v], axis=-1).astype(np.float64)


OBS_LOW = np.array([MIN_POSITION, -MAX_SPEED], dtype=np.float32)
OBS_HIGH = np.array([MAX_POSITION, MAX_SPEED], dtype=np.float32)
"""The observation Box's bounds of [x, v], float32 like every state of this env."""


def project_observation(obs: np.ndarray) -> np.ndarray:
    """[x, v] (..., 2) clipped into the observation Box, with v < 0 set to 0 at the left wall x = -1.2,
    as `dynamics` does after every step: (x, v) = (-1.2, v < 0) is in the Box but no state of the env.
    For agents that perturb observations (DOVE's initial conditions): clipped perturbations pile up on
    the Box's edges, and a model is never corrected at a state the car cannot be in."""
    obs = check_batch(obs, 2, "mountain car project_observation: [x, v]")
    obs = np.clip(obs, OBS_LOW, OBS_HIGH)  # float64, onto the Box's float32 edges
    # at x <= -1.2 in float64 too: the float32 edge lies just below it, and no float32 state lies between
    obs[..., 1] = np.where((obs[..., 0] <= MIN_POSITION) & (obs[..., 1] < 0), 0.0, obs[..., 1])
    return obs


def goal(state: np.ndarray) -> np.ndarray:
    """True (...,) where states [x, v] (..., 2) are at or past the goal position: x >= 0.45 (whatever v)."""
    return check_batch(state, 2, "mountain car goal: state [x, v]")[..., 0] >= GOAL_POSITION


def _reward(next_state: np.ndarray, a: np.ndarray, ctrl_cost_weight: float) -> np.ndarray:
    clipped = np.clip(a, MIN_ACTION, MAX_ACTION).astype(np.float64)
    return goal(next_state).astype(np.float64) - ctrl_cost_weight * np.square(clipped)


def reward(state: np.ndarray, action: np.ndarray, ctrl_cost_weight: float = CTRL_COST_WEIGHT) -> np.ndarray:
    """Reward r(s, a) (...,) of taking `action` (..., 1) in the pre-step `state` (..., 2).

    r = 1[x_{t+1} >= 0.45] - ctrl_cost_weight * clip(a, -1, 1)**2, the indicator evaluated on the state
    after the step. Equal to what `SparseMountainCarEnv.step` returns.
    """
    weight = check_nonnegative("ctrl_cost_weight", ctrl_cost_weight, "mountain car reward")
    return _reward(dynamics(state, action), _force(action), weight)


class SparseMountainCarEnv(gym.Env):
    """Continuous mountain car from rest at the valley bottom with a sparse goal reward (Appendix B).

    ## Description
    The dynamics are exactly those of gymnasium's `MountainCarContinuous-v0` (power 0.0015, gravity
    term 0.0025 cos 3x, x in [-1.2, 0.6], |v| <= 0.07, inelastic wall on the left): from the same float32
    state, the state trajectory is bit-identical to the original's under the same float32 actions. The
    original rounds its state to float32 after each step; this env keeps a float64 `state` holding those
    float32 values (see `dynamics`). It rounds a random start (below) to float32 too, where the original
    steps once from its unrounded draw, so from `randomize` the two differ in the last bits from the
    first step on. The car is too weak to drive up the right hill directly and must swing back and forth.

    ## Action Space
    `Box(-1.0, 1.0, (1,), float32)`: the push force. Finite out-of-range values are clipped, as the
    original does; any input is first rounded to float32.

    | Num | Action | Min  | Max |
    |-----|--------|------|-----|
    | 0   | Force  | -1.0 | 1.0 |

    ## Observation Space
    `Box([-1.2, -0.07], [0.6, 0.07], (2,), float32)`.

    | Num | Observation  | Min   | Max  |
    |-----|--------------|-------|------|
    | 0   | position x   | -1.2  | 0.6  |
    | 1   | velocity v   | -0.07 | 0.07 |

    ## Rewards
    r(s_t, a_t) = 1[x_{t+1} >= 0.45] - ctrl_cost_weight * clip(a_t, -1, 1)**2: 1 for every step that
    ends at or past the goal position, whatever the velocity, evaluated on the state *after* the step.
    `info["in_goal"]` is that indicator. The pure function `reward(state, action)` returns the same.

    ## Starting State
    At rest at the valley bottom: x = float32(-pi/6), v = 0. `reset(options={"randomize": True})`
    instead samples x ~ U(-0.6, -0.4) (rounded to float32), v = 0, from `self.np_random`, like the
    original. No other option keys are accepted.

    ## Episode End
    Never terminates (reaching the goal does not end the episode: the agent should get there and stay);
    truncated after 200 steps (`max_episode_steps` of `dove_envs/SparseMountainCar-v0`, the episode
    length of MBBL's `gym_mountain`; the original has 999). The right edge x = 0.6 clips the position and
    not the velocity, as the original does, and the hill's slope there pushes right: a car that reaches
    it stays there, in the goal, until it has pushed left at full force for 76 steps from v = 0.07 (the
    original never shows this: it ends the episode at the goal).

    ## Arguments
    | Argument           | Default | Meaning                                       |
    |--------------------|---------|-----------------------------------------------|
    | `ctrl_cost_weight` | 0.01    | weight of the control cost (finite, >= 0)     |
    | `render_mode`      | None    | None or "rgb_array" (a 240x320 NumPy drawing) |
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["rgb_array"], "render_fps": 30}

    def __init__(self, ctrl_cost_weight: float = CTRL_COST_WEIGHT, render_mode: str | None = None) -> None:
        self.ctrl_cost_weight = check_nonnegative("ctrl_cost_weight", ctrl_cost_weight, "SparseMountainCar")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"SparseMountainCar: render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.render_mode = render_mode
        self.action_space = spaces.Box(MIN_ACTION, MAX_ACTION, shape=(1,), dtype=np.float32)
        self.observation_space = spaces.Box(OBS_LOW, OBS_HIGH, dtype=np.float32)
        self.state = np.array([START_POSITION, 0.0])

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        options = check_options(options, ["randomize"], "SparseMountainCar")
        x = START_POSITION
        if check_bool("options['randomize']", options.get("randomize", False), "SparseMountainCar"):
            x = float(np.float32(self.np_random.uniform(low=-0.6, high=-0.4)))
        self.state = np.array([x, 0.0])
        return self.state.astype(np.float32), {}

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        a = check_action(action, (1,), "SparseMountainCar")
        self.state = _dynamics(self.state, a)
        in_goal = bool(goal(self.state))
        r = float(_reward(self.state, a[0], self.ctrl_cost_weight))
        return self.state.astype(np.float32), r, False, False, {"in_goal": in_goal}

    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            render.warn_no_render_mode(self)
            return None
        canvas = render.Canvas(320, 240, center=(-0.3, 0.55), scale=320 / 1.9)
        xs = np.linspace(MIN_POSITION, MAX_POSITION, 60)
        canvas.polyline(np.stack([xs, _height(xs)], axis=-1), 0.008, render.BLACK)
        flag = (GOAL_POSITION, float(_height(GOAL_POSITION)))
        canvas.capsule(flag, (flag[0], flag[1] + 0.12), 0.006, render.BLACK)
        canvas.capsule((flag[0], flag[1] + 0.1), (flag[0] + 0.05, flag[1] + 0.11), 0.012, render.GREEN)
        x = float(self.state[0])
        canvas.circle((x, float(_height(x)) + 0.04), 0.04, render.RED)
        return canvas.image


def _height(x: np.ndarray | float) -> np.ndarray:
    """Height of the track at x (for drawing only), as the original's renderer."""
    return np.sin(3 * np.asarray(x)) * 0.45 + 0.55
