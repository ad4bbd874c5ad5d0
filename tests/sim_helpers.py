"""Shared helpers of the sim tests (no fixtures with side effects here)."""

from __future__ import annotations

import contextlib

import jax
import jax.numpy as jnp

from ismpc_jax.config import preset
from ismpc_jax.sim import ik

ROBOTS = ("nao", "hrp4")


@contextlib.contextmanager
def float64():
    """Enable x64 for the block and restore the previous setting (a global conftest may set it too)."""
    previous = jax.config.jax_enable_x64
    jax.config.update("jax_enable_x64", True)
    try:
        yield
    finally:
        jax.config.update("jax_enable_x64", previous)


def coronal_distance(robot: str) -> float:
    """ℓ [m] of the robot's preset."""
    return float(preset(robot).gait.coronal_distance)


def standing_posture(geometry, robot: str, com_xy=(0.0, 0.0), com_height: float | None = None) -> ik.Posture:
    """Whole-body IK posture with the soles at ±ℓ/2 on the floor and the CoM at (com_xy, z̄_c)."""
    ell = coronal_distance(robot)
    height = float(preset(robot).robot.com_height) if com_height is None else com_height
    return ik.whole_body_ik(
        geometry,
        jnp.array([com_xy[0], com_xy[1], height]),
        jnp.array([0.0, ell / 2, 0.0]),
        0.0,
        jnp.array([0.0, -ell / 2, 0.0]),
        0.0,
    )
