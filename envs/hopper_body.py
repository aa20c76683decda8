"""The hopper's body in pymunk: Hopper-v5's links, joints, masses and frictions (`hopper.xml`), built from
MuJoCo's generalised coordinates and read back as them. `hopper.HopperEnv` applies torques to it and steps
its Space; `build` makes a new Space on every reset, so that a seed reproduces a rollout bit for bit.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
import pymunk

# Physics (SI units; pymunk's x is MuJoCo's x, pymunk's y is MuJoCo's z).
GRAVITY = 9.81
DT_PHYSICS = 0.002
FRAME_SKIP = 4
DT = DT_PHYSICS * FRAME_SKIP
"""Control time step, 8 ms, as Hopper-v5 (4 x 2 ms)."""
ITERATIONS = 20
JOINT_DAMPING = 1.0
ARMATURE = 1.0
"""Imitates MuJoCo's joint armature 1 by adding 1 kg m^2 to the moment of each actuated link."""
COLLISION_SLOP = 0.002
GROUND_FRICTION = 1.0
DENSITY = 1000.0


def capsule_mass_inertia(half_length: float, radius: float, density: float = DENSITY) -> tuple[float, float]:
    """Mass and moment about the centre, across the axis, of a capsule, as MuJoCo computes them.

    A cylinder of length 2 * half_length plus two hemispheres: I = m_c (3 r^2 + h^2) / 12
    + m_s (2 r^2 / 5 + h^2 / 4 + 3 h r / 8), with h = 2 * half_length and m_s the mass of both ends.
    """
    h, r = 2.0 * half_length, radius
    m_cyl = density * math.pi * r * r * h
    m_sph = density * 4.0 / 3.0 * math.pi * r**3
    inertia = m_cyl * (3 * r * r + h * h) / 12 + m_sph * (2 * r * r / 5 + h * h / 4 + 3 * h * r / 8)
    return m_cyl + m_sph, inertia


# Links of Hopper-v5's XML in its initial pose: centre, half length, radius, axis ("v" along z, "h"
# along x), friction. MuJoCo's geoms have friction 0.9 (the foot 2.0) and combine it by max with the
# floor's 1; pymunk multiplies it with the ground's 1, so 1.0 (2.0) here gives the same contacts.
# Masses: 3.6652, 4.0579, 2.7814, 5.3156 kg.
LINKS: dict[str, tuple[tuple[float, float], float, float, str, float]] = {
    "torso": ((0.0, 1.25), 0.2, 0.05, "v", 1.0),
    "thigh": ((0.0, 0.825), 0.225, 0.05, "v", 1.0),
    "leg": ((0.0, 0.35), 0.25, 0.04, "v", 1.0),
    "foot": ((0.065, 0.1), 0.195, 0.06, "h", 2.0),
}
# Hinges (parent, child, anchor in the initial pose, range of child.angle - parent.angle in radians).
# pymunk's counter-clockwise angles equal MuJoCo's joint angles about the axis (0, -1, 0).
JOINTS: tuple[tuple[str, str, tuple[float, float], tuple[float, float]], ...] = (
    ("torso", "thigh", (0.0, 1.05), (math.radians(-150.0), 0.0)),
    ("thigh", "leg", (0.0, 0.6), (math.radians(-150.0), 0.0)),
    ("leg", "foot", (0.0, 0.1), (math.radians(-45.0), math.radians(45.0))),
)
INIT_QPOS = np.array([0.0, 1.25, 0.0, 0.0, 0.0, 0.0])
"""[x, z, torso angle, thigh, leg, foot] at rest, as Hopper-v5's init_qpos."""


def _cross(w: float, r: pymunk.Vec2d) -> pymunk.Vec2d:
    return pymunk.Vec2d(-w * r.y, w * r.x)


class Body(NamedTuple):
    """A hopper in its own Space: each link's body (LINKS order), its capsule shapes, and each hinge's
    (parent, child) bodies (JOINTS order)."""

    space: pymunk.Space
    bodies: dict[str, pymunk.Body]
    shapes: list[pymunk.Segment]
    joints: list[tuple[pymunk.Body, pymunk.Body]]


def build(qpos: np.ndarray, qvel: np.ndarray) -> Body:
    """A new Space with the hopper in generalised coordinates (qpos, qvel) as Hopper-v5's: [x, z, torso
    angle, thigh, leg, foot] and their rates."""
    space = pymunk.Space()
    space.gravity = (0.0, -GRAVITY)
    space.iterations = ITERATIONS
    space.collision_slop = COLLISION_SLOP
    ground = pymunk.Poly(space.static_body, [(-1e3, -1.0), (1e4, -1.0), (1e4, 0.0), (-1e3, 0.0)])
    ground.friction = GROUND_FRICTION
    space.add(ground)

    angles = {"torso": -float(qpos[2])}  # pymunk angles are counter-clockwise, MuJoCo's rooty is not
    omegas = {"torso": -float(qvel[2])}
    for (parent, child, _, _), q, qd in zip(JOINTS, qpos[3:], qvel[3:]):
        angles[child] = angles[parent] + float(q)
        omegas[child] = omegas[parent] + float(qd)
    centers = {"torso": pymunk.Vec2d(float(qpos[0]), float(qpos[1]))}
    velocities = {"torso": pymunk.Vec2d(float(qvel[0]), float(qvel[1]))}
    anchors = {}
    for parent, child, anchor0, _ in JOINTS:
        c_p0, c_i0 = pymunk.Vec2d(*LINKS[parent][0]), pymunk.Vec2d(*LINKS[child][0])
        anchor = centers[parent] + (pymunk.Vec2d(*anchor0) - c_p0).rotated(angles[parent])
        v_anchor = velocities[parent] + _cross(omegas[parent], anchor - centers[parent])
        centers[child] = anchor + (c_i0 - pymunk.Vec2d(*anchor0)).rotated(angles[child])
        velocities[child] = v_anchor + _cross(omegas[child], centers[child] - anchor)
        anchors[child] = anchor

    no_self_collision = pymunk.ShapeFilter(group=1)
    bodies: dict[str, pymunk.Body] = {}
    shapes: list[pymunk.Segment] = []
    for name, (_, half, radius, axis, friction) in LINKS.items():
        mass, moment = capsule_mass_inertia(half, radius)
        body = pymunk.Body(mass, moment + (ARMATURE if name != "torso" else 0.0))
        body.position, body.angle = centers[name], angles[name]
        body.velocity, body.angular_velocity = velocities[name], omegas[name]
        end = (0.0, half) if axis == "v" else (half, 0.0)
        shape = pymunk.Segment(body, (-end[0], -end[1]), end, radius)
        shape.friction, shape.filter = friction, no_self_collision
        space.add(body, shape)
        bodies[name] = body
        shapes.append(shape)
    joints: list[tuple[pymunk.Body, pymunk.Body]] = []
    for parent, child, _, (low, high) in JOINTS:
        a, b = bodies[parent], bodies[child]
        pivot = pymunk.PivotJoint(a, b, anchors[child])
        limit = pymunk.RotaryLimitJoint(a, b, low, high)  # limits b.angle - a.angle
        damper = pymunk.DampedRotarySpring(a, b, 0.0, 0.0, JOINT_DAMPING)
        for constraint in (pivot, limit, damper):
            constraint.collide_bodies = False
        space.add(pivot, limit, damper)
        joints.append((a, b))
    return Body(space, bodies, shapes, joints)


def coordinates(body: Body) -> tuple[np.ndarray, np.ndarray]:
    """Generalised coordinates as Hopper-v5's qpos, qvel: [x, z, angle, thigh, leg, foot] and rates."""
    torso = body.bodies["torso"]
    qpos = [torso.position.x, torso.position.y, -torso.angle]
    qvel = [torso.velocity.x, torso.velocity.y, -torso.angular_velocity]
    for a, b in body.joints:
        qpos.append(b.angle - a.angle)
        qvel.append(b.angular_velocity - a.angular_velocity)
    return np.array(qpos), np.array(qvel)
