"""Closed-form leg IK (Kajita et al., *Introduction to Humanoid Robotics*, Sect. 2.5), leg FK and whole-body CoM IK.

One instance per call, composable with ``jit``, ``vmap`` and ``grad``. A leg is hip yaw (z), roll (x),
pitch (y) meeting at the hip point, knee pitch, ankle pitch (y) and roll (x) meeting at the ankle
point (``mjcf.py``); for that layout the IK below is exact. Angles [rad], lengths [m], world frame
x forward, y left, z up. A leg is given by its side: ``"left"`` or ``"right"``.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
from jax import Array
from jax.typing import ArrayLike

from ismpc_jax.sim.mjcf import SIDES
from ismpc_jax.sim.model import LegGeometry

__all__ = [
    "rotation_x",
    "rotation_y",
    "rotation_z",
    "rotation_from_euler",
    "rotation_to_quaternion",
    "quaternion_to_rotation",
    "leg_link_frames",
    "leg_fk",
    "leg_ik",
    "leg_ik_at_hip",
    "com_position",
    "Posture",
    "whole_body_ik",
    "whole_body_ik_frames",
]

# Smallest value under a square root whose argument may touch 0 (straight knee, vertical leg):
# keeps values and gradients finite where the exact derivative is infinite.
_TINY = 1e-12


def _check(x: ArrayLike, shape: tuple[int, ...], name: str) -> Array:
    x = jnp.asarray(x)
    if x.shape != shape:
        raise ValueError(f"{name} must have shape {shape} (one instance; vmap for batches), got {x.shape}")
    return x


def _side(side: str) -> int:
    if side not in SIDES:
        raise ValueError(f"side must be one of {SIDES}, got {side!r}")
    return SIDES.index(side)


def _safe_sqrt(x: Array) -> Array:
    return jnp.sqrt(jnp.maximum(x, _TINY))


def _safe_atan2(y: Array, x: Array) -> Array:
    """atan2 that returns 0, with zero gradient, at (0, 0) (ankle on the hip, gimbal lock)."""
    degenerate = x * x + y * y < _TINY
    return jnp.arctan2(jnp.where(degenerate, 0.0, y), jnp.where(degenerate, 1.0, x))


def rotation_x(angle: ArrayLike) -> Array:
    """Rotation (3, 3) by ``angle`` [rad] about x."""
    c, s = jnp.cos(angle), jnp.sin(angle)
    o, z = jnp.ones_like(c), jnp.zeros_like(c)
    return jnp.stack([jnp.stack([o, z, z]), jnp.stack([z, c, -s]), jnp.stack([z, s, c])])


def rotation_y(angle: ArrayLike) -> Array:
    """Rotation (3, 3) by ``angle`` [rad] about y."""
    c, s = jnp.cos(angle), jnp.sin(angle)
    o, z = jnp.ones_like(c), jnp.zeros_like(c)
    return jnp.stack([jnp.stack([c, z, s]), jnp.stack([z, o, z]), jnp.stack([-s, z, c])])


def rotation_z(angle: ArrayLike) -> Array:
    """Rotation (3, 3) by ``angle`` [rad] about z."""
    c, s = jnp.cos(angle), jnp.sin(angle)
    o, z = jnp.ones_like(c), jnp.zeros_like(c)
    return jnp.stack([jnp.stack([c, -s, z]), jnp.stack([s, c, z]), jnp.stack([z, z, o])])


def rotation_from_euler(yaw: ArrayLike, pitch: ArrayLike = 0.0, roll: ArrayLike = 0.0) -> Array:
    """R = R_z(yaw) R_y(pitch) R_x(roll) (3, 3), angles [rad]."""
    return rotation_z(yaw) @ rotation_y(pitch) @ rotation_x(roll)


def leg_link_frames(
    geometry: LegGeometry, side: str, pelvis_position: ArrayLike, pelvis_rotation: ArrayLike, angles: ArrayLike
) -> tuple[Array, Array]:
    """World frames of the 6 leg bodies (hip yaw link … foot), as MuJoCo's xpos (6, 3) and xmat (6, 3, 3).

    ``angles`` (6,) are hip yaw, hip roll, hip pitch, knee, ankle pitch, ankle roll [rad].
    """
    i = _side(side)
    p = _check(pelvis_position, (3,), "pelvis_position")
    rot = _check(pelvis_rotation, (3, 3), "pelvis_rotation")
    q = _check(angles, (6,), "angles")
    down = lambda length: jnp.array([0.0, 0.0, -1.0]) * length  # noqa: E731
    hip = p + rot @ jnp.asarray(geometry.hip_offset)[i]
    r_yaw = rot @ rotation_z(q[0])
    r_roll = r_yaw @ rotation_x(q[1])
    r_thigh = r_roll @ rotation_y(q[2])
    r_shank = r_thigh @ rotation_y(q[3])
    r_ankle = r_shank @ rotation_y(q[4])
    r_foot = r_ankle @ rotation_x(q[5])
    knee = hip + r_thigh @ down(geometry.thigh_length)
    ankle = knee + r_shank @ down(geometry.shank_length)
    positions = jnp.stack([hip, hip, hip, knee, ankle, ankle])
    rotations = jnp.stack([r_yaw, r_roll, r_thigh, r_shank, r_ankle, r_foot])
    return positions, rotations


def leg_fk(
    geometry: LegGeometry, side: str, pelvis_position: ArrayLike, pelvis_rotation: ArrayLike, angles: ArrayLike
) -> tuple[Array, Array]:
    """Sole pose of one leg: position (3,) of the sole centre and rotation (3, 3) of the foot."""
    positions, rotations = leg_link_frames(geometry, side, pelvis_position, pelvis_rotation, angles)
    r_foot = rotations[5]
    return positions[5] - r_foot[:, 2] * geometry.ankle_height, r_foot


def _knee_distance(geometry: LegGeometry, knee: ArrayLike) -> Array:
    """Hip–ankle distance C [m] at knee angle ``knee`` (law of cosines)."""
    a, b = geometry.thigh_length, geometry.shank_length
    return jnp.sqrt(a * a + b * b + 2 * a * b * jnp.cos(knee))


def leg_ik(
    geometry: LegGeometry,
    side: str,
    pelvis_position: ArrayLike,
    pelvis_rotation: ArrayLike,
    sole_position: ArrayLike,
    sole_rotation: ArrayLike,
) -> tuple[Array, Array]:
    """Joint angles (6,) [rad] that put the sole at (``sole_position`` (3,), ``sole_rotation`` (3, 3)).

    Solves the branch of walking configurations: knee >= 0, hip above the ankle along the sole normal
    (|ankle roll| < π/2). Returns (angles, reachable). Out of reach, the knee is clipped to
    ``geometry.knee_range``: the foot keeps the target orientation, the ankle lies on the line from the
    hip towards its target, and ``reachable`` is False. Values and gradients stay finite.
    """
    # leg_ik_at_hip checks every array's shape
    return leg_ik_at_hip(geometry, jnp.asarray(geometry.hip_offset)[_side(side)], pelvis_position, pelvis_rotation,
                         sole_position, sole_rotation)


def leg_ik_at_hip(
    geometry: LegGeometry,
    hip_offset: ArrayLike,
    pelvis_position: ArrayLike,
    pelvis_rotation: ArrayLike,
    sole_position: ArrayLike,
    sole_rotation: ArrayLike,
) -> tuple[Array, Array]:
    """:func:`leg_ik` of the leg whose hip point is at ``hip_offset`` (3,) in the pelvis frame (a row of
    ``geometry.hip_offset``; the only side-dependent datum of the IK), so that the side may be traced: one solve
    for the leg that a traced support side selects."""
    p = _check(pelvis_position, (3,), "pelvis_position")
    rot = _check(pelvis_rotation, (3, 3), "pelvis_rotation")
    offset = _check(hip_offset, (3,), "hip_offset")
    sole = _check(sole_position, (3,), "sole_position")
    r_foot = _check(sole_rotation, (3, 3), "sole_rotation")
    a, b = geometry.thigh_length, geometry.shank_length
    hip = p + rot @ offset
    ankle = sole + r_foot[:, 2] * geometry.ankle_height
    r = r_foot.T @ (hip - ankle)  # ankle → hip in the foot frame
    distance = _safe_sqrt(r @ r)
    knee_lo, knee_hi = jnp.asarray(geometry.knee_range)[0], jnp.asarray(geometry.knee_range)[1]
    shortest, longest = _knee_distance(geometry, knee_hi), _knee_distance(geometry, knee_lo)
    reachable = (distance >= shortest) & (distance <= longest)
    c = jnp.clip(distance, shortest, longest)
    cos_knee = jnp.clip((c * c - a * a - b * b) / (2 * a * b), -1.0, 1.0)
    sin_knee = _safe_sqrt(1 - cos_knee * cos_knee)
    knee = jnp.arctan2(sin_knee, cos_knee)
    alpha = jnp.arctan2(a * sin_knee, b + a * cos_knee)  # angle between shank and ankle→hip line
    ankle_roll = _safe_atan2(r[1], r[2])
    lateral = jnp.where(r[2] >= 0, 1.0, -1.0) * _safe_sqrt(r[1] * r[1] + r[2] * r[2])
    ankle_pitch = -_safe_atan2(r[0], lateral) - alpha
    # what is left for the hip: R_z(yaw) R_x(roll) R_y(pitch)
    hip_rot = rot.T @ r_foot @ rotation_x(-ankle_roll) @ rotation_y(-(knee + ankle_pitch))
    hip_yaw = _safe_atan2(-hip_rot[0, 1], hip_rot[1, 1])
    hip_roll = _safe_atan2(hip_rot[2, 1], -hip_rot[0, 1] * jnp.sin(hip_yaw) + hip_rot[1, 1] * jnp.cos(hip_yaw))
    hip_pitch = _safe_atan2(-hip_rot[2, 0], hip_rot[2, 2])
    angles = jnp.stack([hip_yaw, hip_roll, hip_pitch, knee, ankle_pitch, ankle_roll])
    return angles, reachable


def com_position(geometry: LegGeometry, pelvis_position: ArrayLike, pelvis_rotation: ArrayLike, joints: ArrayLike) -> Array:
    """Whole-body CoM (3,) [m] from the pelvis pose and the 12 joint angles (left leg, then right leg).

    Mass-weighted over all bodies with the MjModel's body masses and CoM offsets, i.e. the value of
    MuJoCo's ``subtree_com`` of the root body.
    """
    p = _check(pelvis_position, (3,), "pelvis_position")
    rot = _check(pelvis_rotation, (3, 3), "pelvis_rotation")
    q = _check(joints, (12,), "joints")
    moment = geometry.pelvis_mass * (p + rot @ jnp.asarray(geometry.pelvis_com))
    for i, side in enumerate(SIDES):
        positions, rotations = leg_link_frames(geometry, side, p, rot, q[6 * i : 6 * i + 6])
        coms = positions + jnp.einsum("kij,kj->ki", rotations, jnp.asarray(geometry.link_com)[i])
        moment = moment + jnp.asarray(geometry.link_mass)[i] @ coms
    return moment / geometry.mass


class Posture(NamedTuple):
    """Whole-body IK result for one instance."""

    joints: Array  # (12,) leg joint targets [rad], actuator order (left leg, then right leg)
    qpos: Array  # (25,) MuJoCo qpos: pelvis position, pelvis quaternion (w, x, y, z), leg joints, the held arms
    pelvis_position: Array  # (3,) [m]
    pelvis_rotation: Array  # (3, 3)
    com: Array  # (3,) CoM of the returned posture [m]
    reachable: Array  # (2,) bool, per leg (left, right)


def _legs_ik(geometry, pelvis_position, pelvis_rotation, soles):
    """Both legs' IK: joints (12,) and reachable (2,)."""
    angles, reachable = zip(*(leg_ik(geometry, side, pelvis_position, pelvis_rotation, *soles[i]) for i, side in enumerate(SIDES)))
    return jnp.concatenate(angles), jnp.stack(reachable)


def whole_body_ik(
    geometry: LegGeometry,
    com: ArrayLike,
    left_sole_position: ArrayLike,
    left_yaw: ArrayLike,
    right_sole_position: ArrayLike,
    right_yaw: ArrayLike,
    torso_yaw: ArrayLike = 0.0,
    iterations: int = 8,
) -> Posture:
    """Joint targets that put the model's true CoM at ``com`` (3,) [m] with both soles at the given poses.

    The pelvis is upright with yaw ``torso_yaw`` [rad]; its position comes from ``iterations`` fixed-point
    steps p ← p + (com − CoM(p)), each with both legs' closed-form IK. The CoM moves less than the pelvis
    (the feet stay), so each step cuts the error 3.5–5× (measured; about 1 µm after the default 8).
    ``reachable`` is False for a leg whose knee had to be clipped. Soles flat (yaw only); see
    :func:`whole_body_ik_frames` for tilted soles, a tilted torso or a warm start.
    """
    yaw = _check(torso_yaw, (), "torso_yaw")
    return whole_body_ik_frames(
        geometry,
        com,
        left_sole_position,
        rotation_z(_check(left_yaw, (), "left_yaw")),
        right_sole_position,
        rotation_z(_check(right_yaw, (), "right_yaw")),
        rotation_z(yaw),
        iterations,
    )


def quaternion_to_rotation(quaternion: ArrayLike) -> Array:
    """Rotation matrix (3, 3) of a unit quaternion (w, x, y, z) (MuJoCo's order)."""
    w, x, y, z = _check(quaternion, (4,), "quaternion")
    return jnp.stack([
        jnp.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)]),
        jnp.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)]),
        jnp.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]),
    ])


def rotation_to_quaternion(rot: ArrayLike) -> Array:
    """Unit quaternion (w, x, y, z), w >= 0, of a rotation matrix (3, 3) (Shepperd's method, any rotation)."""
    r = _check(rot, (3, 3), "rotation")
    trace = r[0, 0] + r[1, 1] + r[2, 2]
    # the four candidate formulas, each well conditioned where its pivot is the largest
    cands = jnp.stack([
        jnp.stack([1 + trace, r[2, 1] - r[1, 2], r[0, 2] - r[2, 0], r[1, 0] - r[0, 1]]),
        jnp.stack([r[2, 1] - r[1, 2], 1 + r[0, 0] - r[1, 1] - r[2, 2], r[0, 1] + r[1, 0], r[0, 2] + r[2, 0]]),
        jnp.stack([r[0, 2] - r[2, 0], r[0, 1] + r[1, 0], 1 - r[0, 0] + r[1, 1] - r[2, 2], r[1, 2] + r[2, 1]]),
        jnp.stack([r[1, 0] - r[0, 1], r[0, 2] + r[2, 0], r[1, 2] + r[2, 1], 1 - r[0, 0] - r[1, 1] + r[2, 2]]),
    ])
    pivot = jnp.argmax(jnp.stack([trace, r[0, 0], r[1, 1], r[2, 2]]))
    q = cands[pivot]
    q = q / jnp.linalg.norm(q)
    return jnp.where(q[0] < 0, -q, q)


def whole_body_ik_frames(
    geometry: LegGeometry,
    com: ArrayLike,
    left_sole_position: ArrayLike,
    left_sole_rotation: ArrayLike,
    right_sole_position: ArrayLike,
    right_sole_rotation: ArrayLike,
    pelvis_rotation: ArrayLike,
    iterations: int = 8,
    initial_pelvis: ArrayLike | None = None,
) -> Posture:
    """:func:`whole_body_ik` for full sole rotations (3, 3) (tilted floors) and a given pelvis rotation (3, 3).

    ``initial_pelvis`` (3,) starts the fixed point (e.g. the previous control step's pelvis, so that 2–3
    iterations suffice); None starts from the straight-legged posture's CoM offset.
    """
    target = _check(com, (3,), "com")
    rot = _check(pelvis_rotation, (3, 3), "pelvis_rotation")
    soles = (
        (_check(left_sole_position, (3,), "left_sole_position"), _check(left_sole_rotation, (3, 3), "left_sole_rotation")),
        (_check(right_sole_position, (3,), "right_sole_position"), _check(right_sole_rotation, (3, 3), "right_sole_rotation")),
    )
    if initial_pelvis is None:
        # start from the CoM offset of the straight-legged posture
        offset = com_position(geometry, jnp.zeros(3, target.dtype), rot, jnp.zeros(12, target.dtype))
        start = target - offset
    else:
        start = _check(initial_pelvis, (3,), "initial_pelvis")

    def step(_, pelvis):
        joints, _ = _legs_ik(geometry, pelvis, rot, soles)
        return pelvis + (target - com_position(geometry, pelvis, rot, joints))

    # a warm start's few iterations unrolled (the rollout's every physics step: a loop iteration is a launch and a
    # predicate check on a GPU); a cold start's 8 stay a loop
    pelvis = jax.lax.fori_loop(0, iterations, step, start, unroll=iterations <= 4)
    joints, reachable = _legs_ik(geometry, pelvis, rot, soles)
    arms = jnp.asarray(geometry.arm_posture, pelvis.dtype)
    qpos = jnp.concatenate([pelvis, rotation_to_quaternion(rot).astype(pelvis.dtype), joints, arms])
    return Posture(joints, qpos, pelvis, rot, com_position(geometry, pelvis, rot, joints), reachable)
