"""Ideal multibody ZMP of a motion: inverse dynamics with contacts off, the free joint's wrench on the floor plane.

For a floating-base robot the free joint's rows of M(q) q̈ + c(q, q̇) are the external wrench the motion needs
(gravity included in c). With the contacts off, that is the wrench the floor must supply, and the point of the
floor plane where its moment has no tangential component is the ZMP of the motion (the multibody ZMP, which the
LIP approximates by x_c − ẍ_c / η², (4.5)). For the motion the robot actually performs it equals the measured CoP
(checked in tests/test_sim_dynamics.py against MuJoCo's forward dynamics); for the *commanded* motion it is the
CoP a perfect inner loop would produce. One instance per call; jit/vmap at the top.
"""

from __future__ import annotations

import jax.numpy as jnp
from jax import Array
from mujoco import mjx

__all__ = ["free_joint_wrench", "plane_zmp", "ideal_zmp"]

# vertical force [N] below which the ZMP is not defined (the robot would be in flight); the ZMP reads 0 there
MIN_NORMAL_FORCE = 1e-6


def free_joint_wrench(m: mjx.Model, data: mjx.Data, qpos: Array, qvel: Array, qacc: Array) -> tuple[Array, Array]:
    """External (force (3,) [N], torque (3,) [N m] about the root body's origin), world frame, that q̈ needs.

    The free joint's rows of M q̈ + c by recursive Newton–Euler (``mjx.rne`` with the acceleration term): the
    free-joint rows of ``mujoco.mj_inverse`` with the contacts off (Newton–Euler never adds constraint forces,
    and a free joint has no passive force or armature). ``data`` only supplies the buffers (any ``mjx.Data``
    of ``m``).
    The root must be a free joint at qpos[0:7] / qvel[0:6] (translation world, rotation in the body frame).
    """
    d = data.replace(qpos=qpos, qvel=qvel, qacc=qacc)
    d = mjx.kinematics(m, d)
    d = mjx.com_pos(m, d)
    d = mjx.com_vel(m, d)
    d = mjx.rne(m, d, flg_acc=True)
    root = d.xmat[1]  # body 1 carries the free joint (checked by model.leg_geometry's layout check)
    return d.qfrc_bias[0:3], root @ d.qfrc_bias[3:6]


def plane_zmp(force: Array, torque: Array, point: Array, normal: Array, offset: Array = 0.0) -> Array:
    """ZMP (3,) [m] on the plane n·x = offset of a floor wrench (force, torque about ``point``), world frame.

    z = c n + n × M_c / (F·n) with M_c = τ + (p − c n) × F the moment about c n, c = ``offset``: the moment about
    z is then parallel to n (Sardain and Bessonnet's definition), and n·z = c. Zeros when F·n <= ``MIN_NORMAL_FORCE``.
    A raised patch of a world of stairs is the plane z = z_f (n = e_z, c = z_f).
    """
    base = jnp.asarray(offset, force.dtype) * normal
    moment = torque + jnp.cross(point - base, force)
    normal_force = force @ normal
    ok = normal_force > MIN_NORMAL_FORCE
    z = base + jnp.cross(normal, moment) / jnp.where(ok, normal_force, 1.0)
    return jnp.where(ok, z, 0.0)


def ideal_zmp(m: mjx.Model, data: mjx.Data, qpos: Array, qvel: Array, qacc: Array, normal: Array,
              offset: Array = 0.0) -> Array:
    """Multibody ZMP (3,) [m] of the motion (qpos, qvel, qacc) on the plane n·x = ``offset`` [m] with unit normal
    ``normal`` (3,): the floor (offset 0), or the stance sole's patch on a world of stairs."""
    force, torque = free_joint_wrench(m, data, qpos, qvel, qacc)
    return plane_zmp(force, torque, qpos[0:3], normal, offset)
