"""What the envs draw: one frame per env step at render_fps, the pendulum's rod at its angle and the car where it
is on the track."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from dove_envs import hopper, hopper_body, render, sparse_mountain_car, sparse_pendulum


@pytest.mark.parametrize(
    ("cls", "fps"),
    [
        (sparse_pendulum.SparsePendulumEnv, round(1 / sparse_pendulum.DT)),  # 20: dt 0.05 (Pendulum-v1 says 30)
        (hopper.HopperEnv, round(1 / hopper_body.DT)),  # 125: 4 physics steps of 2 ms per env step
        # MountainCarContinuous-v0 has no time step; 30 is the original's own render_fps.
        (sparse_mountain_car.SparseMountainCarEnv, gym.make("MountainCarContinuous-v0").metadata["render_fps"]),
    ],
)
def test_render_fps_plays_one_frame_per_env_step(cls, fps):
    """A video recorded at render_fps frame per step plays in real time."""
    assert cls.metadata["render_fps"] == fps


def _red_pixels(env) -> tuple[np.ndarray, np.ndarray]:
    rows, cols = np.nonzero(np.all(env.render() == render.RED, axis=-1))
    assert rows.size > 0
    return rows, cols


@pytest.mark.parametrize("theta", [0.0, 0.5, -0.5, 2.5, np.pi])
def test_pendulum_frame_draws_the_rod_at_its_angle(theta):
    """As in Pendulum-v1, theta is counter-clockwise from upright: the rod's tip is at (-sin theta, cos theta)."""
    env = sparse_pendulum.SparsePendulumEnv(render_mode="rgb_array")
    env.reset(seed=0)
    env.state = np.array([theta, 0.0])
    rows, cols = _red_pixels(env)
    height, width = env.render().shape[:2]
    direction = np.array([cols.mean() + 0.5 - width / 2, height / 2 - rows.mean() - 0.5])  # from the pivot, y up
    np.testing.assert_allclose(direction / np.linalg.norm(direction), [-np.sin(theta), np.cos(theta)], atol=0.02)


def test_mountain_car_frame_draws_the_car_at_its_position_on_the_track():
    """The red car moves right with x, and up with the track's height sin(3x)."""
    env = sparse_mountain_car.SparseMountainCarEnv(render_mode="rgb_array")
    env.reset(seed=0)
    xs = [-1.1, -0.6, -0.1, 0.5]
    centres = []
    for x in xs:
        env.state = np.array([x, 0.0])
        rows, cols = _red_pixels(env)
        centres.append((cols.mean(), rows.mean()))
    cols, rows = np.array(centres).T
    assert np.all(np.diff(cols) > 0)
    assert np.array_equal(np.argsort(-rows), np.argsort(np.sin(3 * np.array(xs))))


def test_a_reset_clears_the_last_episodes_torque_bar():
    env = sparse_pendulum.SparsePendulumEnv(render_mode="rgb_array")
    env.reset(seed=0)
    first = env.render()
    env.step(np.array([2.0], dtype=np.float32))
    assert not np.array_equal(env.render(), first)  # the bar, and the rod a little turned
    env.reset(seed=0)
    assert np.array_equal(env.render(), first)
