"""The pendulum swing-up with a sparse reward of paper section 7.1 (Figure 1)."""

from __future__ import annotations

from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from . import render
from ._validation import check_action, check_batch, check_bool, check_nonnegative, check_options, check_outcome

# Constants of gymnasium's Pendulum-v1.
G = 10.0
M = 1.0
L = 1.0
DT = 0.05
MAX_TORQUE = 2.0
MAX_SPEED = 8.0
GOAL_ANGLE = float(np.deg2rad(15.0))
"""Half-width of the goal region around upright, in radians (15 degrees)."""
CTRL_COST_WEIGHT = 0.001
"""Default weight of the control cost ctrl_cost_weight * u**2, as Pendulum-v1's own 0.001 u**2 term."""
EPISODE_STEPS = 200


def angle_normalize(x: np.ndarray) -> np.ndarray:
    """Wrap angles x (any shape) to [-pi, pi], exactly as Pendulum-v1 does (0 is upright; rounding in `%`
    can give pi itself, just below -pi)."""
    return ((x + np.pi) % (2 * np.pi)) - np.pi


def _torque(action: np.ndarray) -> np.ndarray:
    """The applied torque (...,) in float32: the action rounded to float32, then clipped to +-2."""
    return np.clip(np.asarray(action, dtype=np.float64).astype(np.float32)[..., 0], -MAX_TORQUE, MAX_TORQUE)


def dynamics(state: np.ndarray, action: np.ndarray) -> np.ndarray:
    """Next state (..., 2) of [theta, theta_dot] (..., 2) under torque `action` (..., 1).

    Pendulum-v1's update, operation for operation, so that it is bit-identical to it: the action is
    taken as float32 (the action space's dtype) and Pendulum-v1's `3.0 * u` is then a float32 product;
    everything else is float64. Vectorised over any leading batch shape.
    """
    return _dynamics(check_batch(state, 2, "pendulum dynamics: state [theta, theta_dot]"),
                     check_batch(action, 1, "pendulum dynamics: action"))


def _dynamics(state: np.ndarray, action: np.ndarray) -> np.ndarray:
    # `dynamics` without its checks, for `step`, which has checked its action and keeps its own state
    state = np.asarray(state, dtype=np.float64)
    th, thdot = state[..., 0], state[..., 1]
    u = _torque(action)
    newthdot = thdot + (3 * G / (2 * L) * np.sin(th) + 3.0 / (M * L**2) * u) * DT
    newthdot = np.clip(newthdot, -MAX_SPEED, MAX_SPEED)
    newth = th + newthdot * DT
    return np.stack([newth, newthdot], axis=-1)


def observation(state: np.ndarray) -> np.ndarray:
    """Observation [cos theta, sin theta, theta_dot] (..., 3), float64, of states (..., 2)."""
    state = check_batch(state, 2, "pendulum observation: state [theta, theta_dot]")
    th, thdot = state[..., 0], state[..., 1]
    return np.stack([np.cos(th), np.sin(th), thdot], axis=-1)


def project_observation(obs: np.ndarray) -> np.ndarray:
    """[c, s, thdot] (..., 3) with (c, s) scaled onto the unit circle, where every real observation lies
    ((0, 0) goes to (1, 0)); thdot is left as it is. For agents that perturb observations (DOVE's
    initial conditions). (Clipping thdot to +-MAX_SPEED too was measured: it cost the sparse pendulum's
    seed 0 its first reward within 9 episodes, so optimism about speeds beyond 8 rad/s is left in.)"""
    obs = check_batch(obs, 3, "pendulum project_observation: [cos, sin, theta_dot]").copy()
    r = np.hypot(obs[..., 0], obs[..., 1])
    on_circle = r > 0
    radius = np.where(on_circle, r, 1.0)  # no division by 0 where (c, s) = (0, 0)
    obs[..., 0] = np.where(on_circle, obs[..., 0] / radius, 1.0)
    obs[..., 1] = np.where(on_circle, obs[..., 1] / radius, 0.0)
    return obs


def goal(state: np.ndarray) -> np.ndarray:
    """True (...,) where states (..., 2) have the pole within 15 degrees of upright:
    |angle_normalize(theta)| <= 15 deg."""
    th = check_batch(state, 2, "pendulum goal: state [theta, theta_dot]")[..., 0]
    return np.abs(angle_normalize(th)) <= GOAL_ANGLE


def _reward(next_state: np.ndarray, u: np.ndarray, ctrl_cost_weight: float) -> np.ndarray:
    return goal(next_state).astype(np.float64) - ctrl_cost_weight * np.square(u.astype(np.float64))


def reward(state: np.ndarray, action: np.ndarray, ctrl_cost_weight: float = CTRL_COST_WEIGHT) -> np.ndarray:
    """Reward r(s, a) (...,) of taking `action` (..., 1) in the pre-step `state` (..., 2).

    r = 1[goal(dynamics(s, a))] - ctrl_cost_weight * u**2, with u the clipped float32 torque; the goal
    indicator is evaluated on the state after the step. Equal to what `SparsePendulumEnv.step` returns.
    """
    weight = check_nonnegative("ctrl_cost_weight", ctrl_cost_weight, "pendulum reward")
    return _reward(dynamics(state, action), _torque(action), weight)


class SparsePendulumEnv(gym.Env):
    """Pendulum swing-up from rest with a sparse reward around upright (DOVE paper, section 7.1).

    ## Description
    The dynamics are exactly those of gymnasium's `Pendulum-v1` (g = 10, m = l = 1, dt = 0.05, torque
    limit 2, speed limit 8; bit-identical states under the same float32 actions), with theta = 0
    upright. The pendulum starts at rest hanging down and is rewarded only near upright, so a random or
    motionless policy never sees a reward: exploration has to come from the agent.

    ## Action Space
    `Box(-2.0, 2.0, (1,), float32)`: the torque. Finite out-of-range values are clipped, as Pendulum-v1
    does; any input is first rounded to float32.

    | Num | Action | Min  | Max |
    |-----|--------|------|-----|
    | 0   | Torque | -2.0 | 2.0 |

    ## Observation Space
    `Box([-1, -1, -8], [1, 1, 8], (3,), float32)`.

    | Num | Observation      | Min  | Max |
    |-----|------------------|------|-----|
    | 0   | cos(theta)       | -1.0 | 1.0 |
    | 1   | sin(theta)       | -1.0 | 1.0 |
    | 2   | angular velocity | -8.0 | 8.0 |

    ## Rewards
    r(s_t, a_t) = 1[|angle_normalize(theta_{t+1})| <= 15 deg] - ctrl_cost_weight * u_t**2, where u_t is
    the clipped torque and the indicator is evaluated on the state *after* the step. `info["in_goal"]`
    is that indicator. The pure function `reward(state, action)` returns the same number.

    ## Starting State
    Exactly at rest hanging down: theta = pi, theta_dot = 0 (observation [-1, 1.2e-16, 0]).
    `reset(options={"randomize": True})` instead samples theta ~ U(-pi, pi), theta_dot ~ U(-1, 1) from
    `self.np_random`, like Pendulum-v1. No other option keys are accepted.

    ## Episode End
    Never terminates; truncated after 200 steps (`max_episode_steps` of `dove_envs/SparsePendulum-v0`).

    ## Arguments
    | Argument           | Default | Meaning                                       |
    |--------------------|---------|-----------------------------------------------|
    | `ctrl_cost_weight` | 0.001   | weight of the control cost (finite, >= 0)     |
    | `render_mode`      | None    | None or "rgb_array" (a 240x240 NumPy drawing) |
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["rgb_array"], "render_fps": 20}

    def __init__(self, ctrl_cost_weight: float = CTRL_COST_WEIGHT, render_mode: str | None = None) -> None:
        self.ctrl_cost_weight = check_nonnegative("ctrl_cost_weight", ctrl_cost_weight, "SparsePendulum")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"SparsePendulum: render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.render_mode = render_mode
        high = np.array([1.0, 1.0, MAX_SPEED], dtype=np.float32)
        self.action_space = spaces.Box(-MAX_TORQUE, MAX_TORQUE, shape=(1,), dtype=np.float32)
        self.observation_space = spaces.Box(-high, high, dtype=np.float32)
        self.state = np.array([np.pi, 0.0])
        self.last_u: float | None = None

    def _obs(self) -> np.ndarray:
        return observation(self.state).astype(np.float32)

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        options = check_options(options, ["randomize"], "SparsePendulum")
        if check_bool("options['randomize']", options.get("randomize", False), "SparsePendulum"):
            self.state = self.np_random.uniform(low=[-np.pi, -1.0], high=[np.pi, 1.0])
        else:
            self.state = np.array([np.pi, 0.0])
        self.last_u = None
        return self._obs(), {}

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        a = check_action(action, (1,), "SparsePendulum")
        u = _torque(a)
        self.state = _dynamics(self.state, a)
        in_goal = bool(goal(self.state))
        r = float(_reward(self.state, u, self.ctrl_cost_weight))
        self.last_u = float(u)
        obs = self._obs()
        check_outcome(obs, r, "SparsePendulum")
        return obs, r, False, False, {"in_goal": in_goal}

    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            render.warn_no_render_mode(self)
            return None
        canvas = render.Canvas(240, 240, center=(0.0, 0.0), scale=240 / 2.6)
        for sign in (-1.0, 1.0):  # the goal region's edges
            tip = (1.15 * np.sin(sign * GOAL_ANGLE), 1.15 * np.cos(GOAL_ANGLE))
            canvas.capsule((0.0, 0.0), tip, 0.01, render.GREEN)
        th = float(self.state[0])
        canvas.capsule((0.0, 0.0), (-np.sin(th), np.cos(th)), 0.1, render.RED)
        canvas.circle((0.0, 0.0), 0.05, render.BLACK)
        if self.last_u:
            canvas.capsule((0.0, -1.15), (0.5 * self.last_u, -1.15), 0.03, render.GREY)  # torque bar
        return canvas.image
