"""Feed-forward joint torques of the commanded motion: inverse dynamics with the floor wrench on the support soles.

M(q) q̈ + c(q, q̇) = [0; τ] + Σ_i J_i(q)ᵀ λ_i over the soles i. The free joint's rows fix the total floor wrench
(``dynamics.free_joint_wrench``); ``support_weights`` shares it between the soles (all on the support sole in
single support, handed over smoothly in double support), each share acting at a point of its sole such that the
shares' CoP is the ideal ZMP. The joint rows then give τ. Sent through the position servos as an offset of
their target (``servo_targets``), the servo's own PD only corrects what the model misses (computed-torque
feed-forward; Kajita et al., *Introduction to Humanoid Robotics*, Sect. 4.6). One instance per call.
"""

from __future__ import annotations

import jax.numpy as jnp
from jax import Array
from mujoco import mjx

from ismpc_jax.sim import dynamics

__all__ = ["support_weights", "joint_torques", "servo_targets"]


def support_weights(zmp: Array, centers: Array, support_side: Array, double_support: Array, transfer: Array) -> Array:
    """Share (2,) of the floor force on the (left, right) soles.

    Single support: all on the support sole. A walking double support hands the load over from the support sole
    to the new one smoothly in time (``transfer`` ∈ [0, 1], a smoothstep), so that the landing sole starts
    unloaded and the share is continuous at both ends. The initial double support (``support_side`` 0): by the
    ZMP's position between the soles.
    """
    axis = centers[0] - centers[1]
    by_position = jnp.clip((zmp - centers[1]) @ axis / jnp.maximum(axis @ axis, 1e-12), 0.0, 1.0)
    handed = transfer * transfer * (3.0 - 2.0 * transfer)  # share of the landing sole
    support_left = support_side > 0
    left = jnp.where(double_support, jnp.where(support_left, 1.0 - handed, handed), jnp.where(support_left, 1.0, 0.0))
    left = jnp.where(support_side == 0, by_position, left)
    return jnp.stack([left, 1.0 - left])


def joint_torques(m: mjx.Model, data: mjx.Data, qpos: Array, qvel: Array, qacc: Array, feet: tuple[int, int],
                  soles: tuple[int, int], normal: Array, support_side: Array, double_support: Array,
                  transfer: Array) -> tuple[Array, Array]:
    """(joint torques (nv − 6,) [N m], ideal ZMP (3,) [m]) of the motion, the floor wrench on the soles.

    ``feet`` are the (left, right) foot body ids, ``soles`` their sole site ids, ``normal`` (3,) the floor normal.
    """
    d = data.replace(qpos=qpos, qvel=qvel, qacc=qacc)
    d = mjx.kinematics(m, d)
    d = mjx.com_pos(m, d)
    d = mjx.com_vel(m, d)
    d = mjx.rne(m, d, flg_acc=True)
    # Newton–Euler leaves out the rotor inertia, which M(q) has on its diagonal
    generalized = d.qfrc_bias + m.dof_armature * qacc
    force = generalized[0:3]
    pelvis = qpos[0:3]
    torque = d.xmat[1] @ generalized[3:6]
    zmp = dynamics.plane_zmp(force, torque, pelvis, normal)
    # the wrench about the ZMP: F and a moment along the normal only
    about_zmp = torque + jnp.cross(pelvis - zmp, force)
    centers = d.site_xpos[jnp.asarray(soles)]
    share = support_weights(zmp[:2], centers[:, :2], support_side, double_support, transfer)
    # each share acts at its sole's centre moved by one common offset, so that their CoP is the ZMP
    points = centers + (zmp - share @ centers)
    contact = jnp.zeros_like(generalized)
    for i, body in enumerate(feet):
        jacp, jacr = mjx.jac(m, d, points[i], body)
        contact = contact + share[i] * (jacp @ force + jacr @ about_zmp)
    return (generalized - contact)[6:], zmp


def servo_targets(joints: Array, joint_velocities: Array, torques: Array, kp: Array, kv: Array) -> Array:
    """Position-servo targets (nu,) that apply τ_ff + kp (q* − q) + kv (q̇* − q̇) through kp (ctrl − q) − kv q̇."""
    return joints + (torques + kv * joint_velocities) / kp
