"""A planar one-legged hopper in pymunk, a stand-in for MuJoCo's Hopper-v5 (paper section 7.2)."""

from __future__ import annotations

import math
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from . import render
from ._validation import (
    check_action,
    check_bool,
    check_finite,
    check_nonnegative,
    check_options,
    check_outcome,
    check_range,
)
from .hopper_body import DT, DT_PHYSICS, FRAME_SKIP, INIT_QPOS, build, coordinates

VELOCITY_CLIP = 10.0
EPISODE_STEPS = 1000
MBBL_REWARD: dict[str, float] = {"healthy_reward": 0.0, "alive_bonus": 1.0, "height_cost_weight": 3.0,
                                 "ctrl_cost_weight": 0.1}
"""Constructor arguments that give MBBL's Hopper reward (Wang et al. 2019), the paper's benchmark."""


class HopperEnv(gym.Env):
    """A planar hopper (torso, thigh, leg, foot; three actuated hinges) simulated with pymunk.

    ## Description
    A stand-in for MuJoCo's `Hopper-v5` that needs no MuJoCo: the geometry, capsule masses (density
    1000: torso 3.665, thigh 4.058, leg 2.781, foot 5.316 kg) and inertias, joint ranges (thigh and leg
    [-150, 0] deg, foot +-45 deg), joint damping 1, armature 1 (as extra link inertia), frictions and
    MuJoCo's sign conventions follow `hopper.xml`. Physics: 2 ms steps x 4 per control step (8 ms, as
    Hopper-v5), 20 solver iterations, collision slop 2 mm, no self-collision, a 1 m thick static ground
    box, and a new pymunk Space on every reset (so that a seed reproduces a rollout bit for bit). A copy
    (`copy.deepcopy`, pickle) made mid-episode is not the same system: pymunk does not copy its contacts'
    cached impulses, and the copy drifts from the original from its first step (by 2e-5 in the
    observation after 100 random steps); one made right after `reset` steps as the original does.
    The torques gear * a are re-applied before every 2 ms step, because pymunk zeroes them.

    ## Action Space
    `Box(-1, 1, (3,), float32)`: torques / gear on the thigh, leg and foot hinges, clipped to [-1, 1].
    The default gear is 50 (Hopper-v5 uses 200, too stiff for pymunk's soft constraints).

    ## Observation Space
    `Box(low, high, (11,), float32)`, positions unbounded, velocities clipped to +-10 as Hopper-v5:

    | Num | Observation                    | Min  | Max |
    |-----|--------------------------------|------|-----|
    | 0   | torso height z (m)             | -inf | inf |
    | 1   | torso angle (rad)              | -inf | inf |
    | 2-4 | thigh, leg, foot angles (rad)  | -inf | inf |
    | 5-6 | torso velocity x, z (m/s)      | -10  | 10  |
    | 7   | torso angular velocity (rad/s) | -10  | 10  |
    | 8-10| joint angular velocities       | -10  | 10  |

    ## Rewards
    r = forward_reward_weight * (x_{t+1} - x_t) / 0.008 + healthy_reward * healthy_{t+1} + alive_bonus
    - height_cost_weight * (z_{t+1} - target_height)^2 - ctrl_cost_weight * |clip(a)|^2. The defaults
    are Hopper-v5's (the bonus only while healthy, no height cost). MBBL's Hopper, the benchmark of the
    paper's section 7.2 (Wang et al. 2019, `gym_hopper`: v_x - 3 (z - 1.3)^2 - 0.1 |a|^2 + 1, no
    termination), is `healthy_reward=0, alive_bonus=1, height_cost_weight=3, ctrl_cost_weight=0.1`
    (`MBBL_REWARD`). `info` has `x_position`, `x_velocity`, `healthy`, the reward terms and
    `max_penetration`, the deepest any shape reached into the ground during the step (m).

    ## Starting State
    Hopper-v5's: [x, z, angle, thigh, leg, foot] = [0, 1.25, 0, 0, 0, 0] and zero velocities, each plus
    U(-reset_noise_scale, reset_noise_scale) noise from `self.np_random`. No reset options.

    ## Episode End
    Healthy means z in healthy_z_range (0.7, inf), torso angle in healthy_angle_range (-0.2, 0.2) and
    every angle and velocity in healthy_state_range (-100, 100). The episode terminates when unhealthy
    only if `terminate_when_unhealthy` (default False); truncated after 1000 steps
    (`max_episode_steps` of `dove_envs/Hopper-v0`).

    ## Arguments
    | Argument                   | Default     | Meaning                                     |
    |----------------------------|-------------|---------------------------------------------|
    | `gear`                     | 50.0        | torque (N m) per unit action, > 0            |
    | `forward_reward_weight`    | 1.0         | weight of the forward velocity, >= 0         |
    | `ctrl_cost_weight`         | 1e-3        | weight of the control cost, >= 0             |
    | `healthy_reward`           | 1.0         | bonus per healthy step, >= 0                 |
    | `alive_bonus`              | 0.0         | bonus per step, healthy or not, >= 0         |
    | `height_cost_weight`       | 0.0         | weight of (z - target_height)^2, >= 0        |
    | `target_height`            | 1.3         | torso height of no height cost (m), finite   |
    | `terminate_when_unhealthy` | False       | terminate on the first unhealthy state       |
    | `healthy_z_range`          | (0.7, inf)  | healthy torso heights (open interval)        |
    | `healthy_angle_range`      | (-0.2, 0.2) | healthy torso angles (open interval)         |
    | `healthy_state_range`      | (-100, 100) | healthy angles and velocities (open interval)|
    | `reset_noise_scale`        | 5e-3        | half-width of the uniform reset noise, >= 0  |
    | `render_mode`              | None        | None or "rgb_array" (240x320, NumPy only)    |
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["rgb_array"], "render_fps": 125}

    def __init__(
        self,
        gear: float = 50.0,
        forward_reward_weight: float = 1.0,
        ctrl_cost_weight: float = 1e-3,
        healthy_reward: float = 1.0,
        alive_bonus: float = 0.0,
        height_cost_weight: float = 0.0,
        target_height: float = 1.3,
        terminate_when_unhealthy: bool = False,
        healthy_z_range: tuple[float, float] = (0.7, float("inf")),
        healthy_angle_range: tuple[float, float] = (-0.2, 0.2),
        healthy_state_range: tuple[float, float] = (-100.0, 100.0),
        reset_noise_scale: float = 5e-3,
        render_mode: str | None = None,
    ) -> None:
        self.gear = check_nonnegative("gear", gear, "Hopper")
        if self.gear == 0.0:
            raise ValueError("Hopper: gear must be > 0, got 0")
        self.forward_reward_weight = check_nonnegative("forward_reward_weight", forward_reward_weight, "Hopper")
        self.ctrl_cost_weight = check_nonnegative("ctrl_cost_weight", ctrl_cost_weight, "Hopper")
        self.healthy_reward = check_nonnegative("healthy_reward", healthy_reward, "Hopper")
        self.alive_bonus = check_nonnegative("alive_bonus", alive_bonus, "Hopper")
        self.height_cost_weight = check_nonnegative("height_cost_weight", height_cost_weight, "Hopper")
        self.target_height = check_finite("target_height", target_height, "Hopper")
        self.terminate_when_unhealthy = check_bool("terminate_when_unhealthy", terminate_when_unhealthy, "Hopper")
        self.healthy_z_range = check_range("healthy_z_range", healthy_z_range, "Hopper")
        self.healthy_angle_range = check_range("healthy_angle_range", healthy_angle_range, "Hopper")
        self.healthy_state_range = check_range("healthy_state_range", healthy_state_range, "Hopper")
        self.reset_noise_scale = check_nonnegative("reset_noise_scale", reset_noise_scale, "Hopper")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"Hopper: render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.render_mode = render_mode
        self.action_space = spaces.Box(-1.0, 1.0, shape=(3,), dtype=np.float32)
        high = np.array([np.inf] * 5 + [VELOCITY_CLIP] * 6, dtype=np.float32)
        self.observation_space = spaces.Box(-high, high, dtype=np.float32)
        self._body = build(INIT_QPOS, np.zeros(6))

    def _obs(self, qpos: np.ndarray, qvel: np.ndarray) -> np.ndarray:
        return np.concatenate([qpos[1:], np.clip(qvel, -VELOCITY_CLIP, VELOCITY_CLIP)]).astype(np.float32)

    def _healthy(self, qpos: np.ndarray, qvel: np.ndarray) -> bool:
        state = np.concatenate([qpos[2:], qvel])
        (zlo, zhi), (alo, ahi), (slo, shi) = (
            self.healthy_z_range, self.healthy_angle_range, self.healthy_state_range
        )
        return bool(zlo < qpos[1] < zhi and alo < qpos[2] < ahi and np.all((slo < state) & (state < shi)))

    # --- gymnasium API -----------------------------------------------------------------------------

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        check_options(options, [], "Hopper")
        s = self.reset_noise_scale
        qpos = INIT_QPOS + self.np_random.uniform(low=-s, high=s, size=6)
        qvel = self.np_random.uniform(low=-s, high=s, size=6)
        self._body = build(qpos, qvel)  # a fresh Space: restoring bodies into an old one is not deterministic
        obs = self._obs(*coordinates(self._body))
        check_outcome(obs, 0.0, "Hopper")
        return obs, {"x_position": float(qpos[0])}

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        a = np.clip(check_action(action, (3,), "Hopper").astype(np.float64), -1.0, 1.0)
        # Net torque on torso, thigh, leg, foot (LINKS order, a chain): hinge i gives +tau_i to its child
        # and -tau_i to its parent.
        tau = [self.gear * float(u) for u in a]
        net = list(zip(self._body.bodies.values(), (-tau[0], tau[0] - tau[1], tau[1] - tau[2], tau[2])))
        x_before = self._body.bodies["torso"].position.x
        lowest = math.inf
        for _ in range(FRAME_SKIP):
            for body, torque in net:
                body.torque = torque  # pymunk zeroes torques after every step
            self._body.space.step(DT_PHYSICS)
            lowest = min(lowest, *[shape.cache_bb().bottom for shape in self._body.shapes])
        qpos, qvel = coordinates(self._body)
        healthy = self._healthy(qpos, qvel)
        x_velocity = (qpos[0] - x_before) / DT
        reward_forward = self.forward_reward_weight * x_velocity
        reward_survive = self.healthy_reward * healthy + self.alive_bonus
        height_cost = self.height_cost_weight * (qpos[1] - self.target_height) ** 2
        ctrl_cost = self.ctrl_cost_weight * float(np.sum(np.square(a)))
        info = {
            "x_position": float(qpos[0]),
            "x_velocity": float(x_velocity),
            "healthy": healthy,
            "reward_forward": float(reward_forward),
            "reward_ctrl": -ctrl_cost,
            "reward_survive": float(reward_survive),
            "reward_height": -float(height_cost),
            "max_penetration": max(0.0, -lowest),
        }
        terminated = self.terminate_when_unhealthy and not healthy
        reward, obs = float(reward_forward + reward_survive - height_cost - ctrl_cost), self._obs(qpos, qvel)
        check_outcome(obs, reward, "Hopper")
        return obs, reward, terminated, False, info

    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            render.warn_no_render_mode(self)
            return None
        x = self._body.bodies["torso"].position.x
        canvas = render.Canvas(320, 240, center=(x, 1.0), scale=100.0, background=render.WHITE)
        canvas.fill_below(0.0, render.GREY)
        for tick in np.arange(math.floor(x - 2.0), x + 2.0, 0.5):  # ground markers show the motion
            canvas.capsule((tick, -0.03), (tick + 0.2, -0.03), 0.02, render.BLACK)
        for shape in self._body.shapes:
            body = shape.body
            p0, p1 = body.local_to_world(shape.a), body.local_to_world(shape.b)
            canvas.capsule(p0, p1, shape.radius, render.BROWN)
        return canvas.image
