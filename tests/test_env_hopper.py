"""Hopper: robustness (no NaN, no tunnelling), determinism, geometry, reward and termination."""

from __future__ import annotations

import math

import dove_envs  # noqa: F401  (registers the envs)
import gymnasium as gym
import numpy as np
import pymunk
import pytest
from dove_envs import hopper, hopper_body
from gymnasium.utils import seeding

ID = "dove_envs/Hopper-v0"
MAX_PENETRATION = 0.03
"""Bound on any shape's depth in the ground (m); measured 0.6-1.3 cm over 10,000 bang-bang steps."""
EXACT = {"rel": 1e-12, "abs": 1e-15}
"""pytest.approx tolerances for quantities that float64 computes to rounding (sums, products of constants)."""
MAX_JOINT_GAP = 0.02
"""Bound on the distance between the two anchors of a hinge (m); measured about 4 mm."""


def rollout(env: hopper.HopperEnv, seed: int, steps: int) -> np.ndarray:
    obs, _ = env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    out = [obs]
    for _ in range(steps):
        out.append(env.step(rng.uniform(-1.0, 1.0, size=3).astype(np.float32))[0])
    return np.array(out)


def joint_gap(env: hopper.HopperEnv) -> float:
    return max(
        (c.a.local_to_world(c.anchor_a) - c.b.local_to_world(c.anchor_b)).length
        for c in env._body.space.constraints
        if isinstance(c, pymunk.PivotJoint)
    )


def test_masses_and_inertias_are_mujocos_capsules():
    # MuJoCo's hopper.xml with density 1000 gives these body masses.
    expected = {"torso": 3.66519143, "thigh": 4.05789051, "leg": 2.78135670, "foot": 5.31557477}
    env = hopper.HopperEnv()
    for name, (_, half, radius, _, _) in hopper_body.LINKS.items():
        mass, inertia = hopper_body.capsule_mass_inertia(half, radius)
        assert mass == pytest.approx(expected[name], rel=1e-8)
        body = env._body.bodies[name]
        assert body.mass == mass
        assert body.moment == pytest.approx(inertia + (name != "torso") * hopper_body.ARMATURE, **EXACT)
    # A capsule of zero length is a sphere: I = 2/5 m r^2.
    mass, inertia = hopper_body.capsule_mass_inertia(0.0, 0.1)
    assert inertia == pytest.approx(0.4 * mass * 0.01, **EXACT)


def test_reset_places_the_hopper_in_hopper_v5_coordinates():
    env = hopper.HopperEnv(reset_noise_scale=0.0)
    obs, info = env.reset(seed=0)
    assert np.array_equal(obs, np.array([1.25] + [0.0] * 10, dtype=np.float32)) and info["x_position"] == 0.0
    assert joint_gap(env) < 1e-12
    foot = env._body.bodies["foot"]
    ends = [foot.local_to_world(p) for p in (env._body.shapes[3].a, env._body.shapes[3].b)]
    assert ends[0] == pytest.approx((-0.13, 0.1), **EXACT) and ends[1] == pytest.approx((0.26, 0.1), **EXACT)
    # With noise, the bodies realise exactly the qpos and qvel that Hopper-v5 would sample.
    env = hopper.HopperEnv()
    for seed in range(5):
        env.reset(seed=seed)
        rng, _ = seeding.np_random(seed)
        qpos = hopper_body.INIT_QPOS + rng.uniform(-5e-3, 5e-3, size=6)
        qvel = rng.uniform(-5e-3, 5e-3, size=6)
        got_qpos, got_qvel = hopper_body.coordinates(env._body)
        np.testing.assert_allclose(got_qpos, qpos, rtol=0, atol=1e-14)
        np.testing.assert_allclose(got_qvel, qvel, rtol=0, atol=1e-14)
        assert joint_gap(env) < 1e-12


def test_actions_turn_the_joints_with_mujocos_signs():
    for index, sign in [(0, -1.0), (1, -1.0), (2, 1.0), (2, -1.0)]:
        env = hopper.HopperEnv(reset_noise_scale=0.0)
        env.reset(seed=0)
        action = np.zeros(3, dtype=np.float32)
        action[index] = sign
        for _ in range(5):
            obs, *_ = env.step(action)
        assert np.sign(obs[2 + index]) == sign and abs(obs[2 + index]) > 0.02


def test_ten_thousand_bang_bang_steps_stay_finite_and_above_ground():
    env = hopper.HopperEnv()
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    actions = rng.choice([-1.0, 1.0], size=(10_000, 3)).astype(np.float32)
    penetration = gap = 0.0
    lowest_z = np.inf
    for t, action in enumerate(actions):
        obs, reward, terminated, truncated, info = env.step(action)
        assert np.all(np.isfinite(obs)) and np.isfinite(reward), t
        assert obs in env.observation_space and not terminated and not truncated
        penetration = max(penetration, info["max_penetration"])
        lowest_z = min(lowest_z, obs[0])
        if t % 10 == 0:
            gap = max(gap, joint_gap(env))
    assert penetration < MAX_PENETRATION, penetration
    assert gap < MAX_JOINT_GAP, gap
    assert lowest_z > 0.05 - MAX_PENETRATION  # the torso (radius 5 cm) never sinks through the ground
    assert penetration > 0.0  # the measurement sees contacts at all


def test_same_seed_gives_bit_identical_rollouts_and_reset_rebuilds():
    first, second = hopper.HopperEnv(), hopper.HopperEnv()
    a = rollout(first, seed=3, steps=500)
    assert np.array_equal(a, rollout(second, seed=3, steps=500))  # two instances
    rollout(first, seed=4, steps=100)
    assert np.array_equal(a, rollout(first, seed=3, steps=500))  # after other episodes
    assert not np.array_equal(a, rollout(first, seed=4, steps=500))
    space = first._body.space
    first.reset(seed=3)
    assert first._body.space is not space  # a new Space on every reset


def test_standing_still_falls_over_without_exploding():
    env = hopper.HopperEnv()
    env.reset(seed=1)
    heights, healthy = [], []
    for _ in range(1000):
        obs, _, _, _, info = env.step(np.zeros(3))
        assert np.all(np.isfinite(obs)) and info["max_penetration"] < MAX_PENETRATION
        heights.append(obs[0])
        healthy.append(info["healthy"])
    assert healthy[0] and not healthy[-1]
    assert min(heights) < 0.7  # it fell...
    _, qvel = hopper_body.coordinates(env._body)
    assert np.all(np.abs(qvel) < 0.1)  # ...and came to rest on the ground,
    assert info["max_penetration"] < 1.5 * hopper_body.COLLISION_SLOP  # sunk in by no more than the slop


def test_reward_terms_and_info():
    env = hopper.HopperEnv()
    _, info = env.reset(seed=0)
    x_before = info["x_position"]
    _, reward, terminated, truncated, info = env.step(np.array([2.0, -0.5, 0.25]))  # a[0] clipped to 1
    assert info["x_velocity"] == pytest.approx((info["x_position"] - x_before) / 0.008, rel=1e-9)
    assert info["reward_forward"] == info["x_velocity"]
    assert info["reward_ctrl"] == pytest.approx(-1e-3 * (1.0 + 0.25 + 0.0625), **EXACT)
    assert info["healthy"] and info["reward_survive"] == 1.0
    assert reward == pytest.approx(info["reward_forward"] + info["reward_survive"] + info["reward_ctrl"], **EXACT)
    assert not terminated and not truncated
    weighted = hopper.HopperEnv(forward_reward_weight=2.0, healthy_reward=0.5, ctrl_cost_weight=0.0)
    weighted.reset(seed=0)
    _, reward2, *_ = weighted.step(np.array([2.0, -0.5, 0.25]))
    assert reward2 == pytest.approx(2.0 * info["x_velocity"] + 0.5, **EXACT)


def test_mbbl_reward_is_velocity_minus_height_and_control_costs_plus_one():
    # MBBL's gym_hopper: r = v_x - 3 (z - 1.3)^2 - 0.1 |a|^2 + 1, healthy or not (Wang et al. 2019).
    env = gym.make(ID, **hopper.MBBL_REWARD)
    env.reset(seed=0)
    a = np.array([2.0, -0.5, 0.25])  # a[0] clipped to 1
    for step in range(300):  # the still hopper falls: the height cost grows, the bonus stays
        obs, reward, terminated, _, info = env.step(a if step == 0 else np.zeros(3))
        z = float(hopper_body.coordinates(env.unwrapped._body)[0][1])
        ctrl = 0.1 * (1.0 + 0.25 + 0.0625) if step == 0 else 0.0
        assert info["reward_height"] == pytest.approx(-3.0 * (z - 1.3) ** 2, rel=1e-12, abs=1e-15)
        assert info["reward_survive"] == 1.0 and info["reward_ctrl"] == pytest.approx(-ctrl, **EXACT)
        assert reward == pytest.approx(info["x_velocity"] + 1.0 - 3.0 * (z - 1.3) ** 2 - ctrl, rel=1e-12)
        assert obs[0] == np.float32(z) and not terminated
    assert not info["healthy"] and reward < -1.0  # fallen: no bonus to lose, but a height cost
    # By default there is no height cost (Hopper-v5's reward), wherever the target height is.
    default = hopper.HopperEnv(target_height=0.0)
    default.reset(seed=0)
    assert default.step(np.zeros(3))[4]["reward_height"] == 0.0


def test_termination_is_optional_and_follows_the_healthy_rule():
    for terminate in (False, True):
        env = hopper.HopperEnv(terminate_when_unhealthy=terminate)
        env.reset(seed=1)
        steps = 0
        for _ in range(1000):
            steps += 1
            _, _, terminated, _, info = env.step(np.zeros(3))
            qpos, qvel = hopper_body.coordinates(env._body)
            expected = 0.7 < qpos[1] and -0.2 < qpos[2] < 0.2 and np.all(np.abs(np.r_[qpos[2:], qvel]) < 100)
            assert info["healthy"] == expected
            assert info["reward_survive"] == float(expected)
            assert terminated == (terminate and not expected)
            if terminated:
                break
        assert (steps < 1000) == terminate
    # Through gymnasium.make, with the flag passed as a keyword.
    env = gym.make(ID, terminate_when_unhealthy=True)
    env.reset(seed=1)
    assert any(env.step(np.zeros(3))[2] for _ in range(1000))


def test_each_healthy_range_bounds_its_own_coordinates():
    """healthy_z_range bounds z, healthy_angle_range the torso's angle, healthy_state_range every angle
    (the torso's too) and every velocity; each check applies with the others wide open."""
    wide = {"healthy_z_range": (-10.0, 10.0), "healthy_angle_range": (-10.0, 10.0),
            "healthy_state_range": (-10.0, 10.0)}
    assert hopper.HopperEnv(**wide)._healthy(hopper_body.INIT_QPOS, np.zeros(6))
    cases = [  # (range, its bounds, qpos or qvel, index, a value outside, a value inside)
        ("healthy_z_range", (0.7, 10.0), "qpos", 1, 0.5, 1.25),
        ("healthy_angle_range", (-0.3, 0.3), "qpos", 2, 0.5, 0.1),
        ("healthy_state_range", (-0.3, 0.3), "qpos", 2, 0.5, 0.1),  # the torso's angle
        ("healthy_state_range", (-0.3, 0.3), "qpos", 4, 0.5, 0.1),  # the leg joint's angle
        ("healthy_state_range", (-0.3, 0.3), "qvel", 2, 0.5, 0.1),
        ("healthy_state_range", (-0.3, 0.3), "qvel", 5, -0.5, -0.1),
    ]
    for name, bounds, which, index, outside, inside in cases:
        env = hopper.HopperEnv(**{**wide, name: bounds})
        for value, healthy in ((outside, False), (inside, True)):
            state = {"qpos": hopper_body.INIT_QPOS.copy(), "qvel": np.zeros(6)}
            state[which][index] = value
            assert env._healthy(state["qpos"], state["qvel"]) == healthy, (name, which, index, value)


def test_gear_scales_the_torque():
    weak, strong = hopper.HopperEnv(gear=10.0, reset_noise_scale=0.0), hopper.HopperEnv(reset_noise_scale=0.0)
    weak.reset(seed=0)
    strong.reset(seed=0)
    action = np.array([0.0, 0.0, 1.0])
    for _ in range(3):
        weak_obs, *_ = weak.step(action)
        strong_obs, *_ = strong.step(action)
    assert 0.0 < weak_obs[10] < strong_obs[10]  # foot joint velocity


def test_the_torque_acts_during_every_substep():
    """One 8 ms step of full foot torque from rest, in the air, gives the joint rate the torque implies.

    The hopper starts 4 cm above the ground, so the first step is free fall, which does not load the
    joints. Torque tau = 50 between the foot (moment I_f = 0.1035 + armature 1) and the rest of the
    leg (I_r >= 1.072 for the leg alone) gives a relative angular acceleration between
    tau / (I_f + m_f d^2) = 44.4 rad/s^2 (d = 0.065 m from the ankle to the foot's centre; the rest
    infinitely heavy) and tau (1 / I_f + 1 / I_r) = 91.9 rad/s^2, so a rate of 0.355-0.735 rad/s after
    8 ms. A torque applied in only one of the four 2 ms substeps would give at most 0.19 rad/s.
    """
    env = hopper.HopperEnv(reset_noise_scale=0.0)
    env.reset(seed=0)
    obs, *_, info = env.step(np.array([0.0, 0.0, 1.0]))
    assert info["max_penetration"] == 0.0 and obs[0] > 1.2  # still in the air
    assert 0.355 < obs[10] < 0.735


def test_a_hopper_state_on_a_healthy_bound_is_unhealthy():
    """The healthy ranges are open intervals: a state on a bound is unhealthy, the next float inside it healthy."""
    env = hopper.HopperEnv()
    qpos = hopper_body.INIT_QPOS.copy()
    for index, bound in ((1, 0.7), (2, 0.2), (2, -0.2)):
        q = qpos.copy()
        q[index] = bound
        assert not env._healthy(q, np.zeros(6)), (index, bound)
        q[index] = np.nextafter(bound, qpos[index])
        assert env._healthy(q, np.zeros(6)), (index, bound)


def test_the_body_has_hopper_v5s_joints_frictions_and_gravity():
    """The values of Hopper-v5's hopper.xml (joint ranges, damping 1, the foot's friction 2, no contact between
    the links) and MuJoCo's gravity, written out: the tests above bound the motion, and passed with each changed."""
    body = hopper.HopperEnv()._body
    constraints = body.space.constraints
    limits = [(c.min, c.max) for c in constraints if isinstance(c, pymunk.RotaryLimitJoint)]
    np.testing.assert_allclose(limits, np.radians([(-150.0, 0.0), (-150.0, 0.0), (-45.0, 45.0)]), rtol=0, atol=1e-15)
    assert [c.damping for c in constraints if isinstance(c, pymunk.DampedRotarySpring)] == [1.0, 1.0, 1.0]
    assert [s.friction for s in body.shapes] == [1.0, 1.0, 1.0, 2.0]  # MuJoCo's max(0.9, floor 1) and foot 2
    assert [s.filter.group for s in body.shapes] == [1, 1, 1, 1]  # one group: the links never collide
    assert tuple(body.space.gravity) == (0.0, -9.81) and body.space.collision_slop == 0.002


def test_the_first_step_from_rest_is_free_fall():
    """Started 4 cm above the ground with no noise: one 8 ms step of no torque drops at g, no contact."""
    env = hopper.HopperEnv(reset_noise_scale=0.0)
    env.reset(seed=0)
    obs, *_, info = env.step(np.zeros(3))
    assert info["max_penetration"] == 0.0
    assert hopper_body.coordinates(env._body)[1][1] == pytest.approx(-9.81 * hopper_body.DT, **EXACT)
    assert obs[6] == np.float32(-9.81 * hopper_body.DT)


def test_the_thigh_stops_at_its_limit():
    env = hopper.HopperEnv(reset_noise_scale=0.0)
    env.reset(seed=0)
    for _ in range(300):
        obs, *_ = env.step(np.array([-1.0, 0.0, 0.0]))
    assert obs[2] == pytest.approx(math.radians(-150.0), abs=1e-3)  # measured -2.61802 (pymunk 7.4)


def test_max_penetration_is_the_deepest_of_the_four_substeps():
    """info["max_penetration"] bounds the contacts of every 2 ms substep, not of the last one only."""
    env = hopper.HopperEnv()
    env.reset(seed=0)
    space, step, depths = env._body.space, env._body.space.step, []

    def step_and_measure(dt: float) -> None:
        step(dt)
        depths.append(-min(shape.cache_bb().bottom for shape in env._body.shapes))

    space.step = step_and_measure
    rng = np.random.default_rng(0)
    for t in range(200):
        depths.clear()
        info = env.step(rng.choice([-1.0, 1.0], size=3).astype(np.float32))[4]
        assert len(depths) == hopper_body.FRAME_SKIP and info["max_penetration"] == max(0.0, *depths), t
