"""Linear inverted pendulum models: LIP (3.9), perturbed LIP (3.13), vertical 3D-LIP (3.21).

Every function acts on one axis of one instance (scalars, or a state of shape (3,)) and
composes with ``jax.jit``, ``jax.vmap`` and ``jax.grad``. The state of the dynamically
extended LIP (5.4) is ``(x_c, ẋ_c, x_z)``; its input is the ZMP velocity ``ẋ_z``.
"""

from __future__ import annotations

import jax.numpy as jnp
from jax import Array
from jax.typing import ArrayLike

__all__ = [
    "eta",
    "to_decoupled",
    "from_decoupled",
    "unstable_component",
    "continuous_model",
    "discrete_model",
    "disturbance_input",
    "step",
    "vertical_step",
    "zmp_from_com",
]


def eta(com_height: ArrayLike, gravity: ArrayLike = 9.81) -> Array:
    """Natural frequency η = sqrt(g / z̄_c) [1/s] of the LIP (3.9)."""
    return jnp.sqrt(jnp.asarray(gravity) / jnp.asarray(com_height))


def to_decoupled(com: ArrayLike, com_velocity: ArrayLike, eta: ArrayLike) -> tuple[Array, Array]:
    """Unstable and stable components (x_u, x_s) = (x_c + ẋ_c/η, x_c − ẋ_c/η), (3.11). Units [m]."""
    com, com_velocity, eta = jnp.asarray(com), jnp.asarray(com_velocity), jnp.asarray(eta)
    return com + com_velocity / eta, com - com_velocity / eta


def from_decoupled(unstable: ArrayLike, stable: ArrayLike, eta: ArrayLike) -> tuple[Array, Array]:
    """Inverse of (3.11): (x_c, ẋ_c) = ((x_u + x_s)/2, η (x_u − x_s)/2)."""
    unstable, stable = jnp.asarray(unstable), jnp.asarray(stable)
    return (unstable + stable) / 2, jnp.asarray(eta) * (unstable - stable) / 2


def unstable_component(state: ArrayLike, eta: ArrayLike) -> Array:
    """x_u = x_c + ẋ_c/η [m] of a state (..., 3) = (x_c, ẋ_c, x_z)."""
    state = jnp.asarray(state)
    return state[..., 0] + state[..., 1] / eta


def continuous_model(eta: ArrayLike) -> tuple[Array, Array, Array]:
    """Continuous dynamic extension (5.4) with the disturbance input of (7.4).

    Returns A (3, 3), B (3,) for the input ẋ_z, and E (3,) for the disturbance w [m/s²].
    """
    e2 = jnp.asarray(eta) ** 2
    zero, one = jnp.zeros_like(e2), jnp.ones_like(e2)
    a = jnp.stack(
        [
            jnp.stack([zero, one, zero]),
            jnp.stack([e2, zero, -e2]),
            jnp.stack([zero, zero, zero]),
        ]
    )
    return a, jnp.stack([zero, zero, one]), jnp.stack([zero, one, zero])


def discrete_model(eta: ArrayLike, delta: ArrayLike) -> tuple[Array, Array]:
    """Exact discretization (5.7) of (5.4) over δ [s] with constant ẋ_z. Returns A (3, 3), B (3,).

    Appendix A's (A.1) and (A.2) carry sign and function typos; this is (5.7), which is the
    matrix exponential of (5.4) (tests check it against ``expm``).
    """
    eta, delta = jnp.asarray(eta), jnp.asarray(delta)
    ch, sh = jnp.cosh(eta * delta), jnp.sinh(eta * delta)
    zero, one = jnp.zeros_like(ch), jnp.ones_like(ch)
    a = jnp.stack(
        [
            jnp.stack([ch, sh / eta, one - ch]),
            jnp.stack([eta * sh, ch, -eta * sh]),
            jnp.stack([zero, zero, one]),
        ]
    )
    b = jnp.stack([delta - sh / eta, one - ch, delta * one])
    return a, b


def disturbance_input(eta: ArrayLike, delta: ArrayLike) -> Array:
    """Exact effect over δ of a constant disturbance w in (7.4): E (3,) with x⁺ = A x + B ẋ_z + E w.

    From ẍ_c = η² (x_c − x_z) + w: x_c gains w (cosh ηδ − 1)/η² and ẋ_c gains w sinh(ηδ)/η.
    """
    eta, delta = jnp.asarray(eta), jnp.asarray(delta)
    ch, sh = jnp.cosh(eta * delta), jnp.sinh(eta * delta)
    return jnp.stack([(ch - 1) / eta**2, sh / eta, jnp.zeros_like(ch)])


def step(state: ArrayLike, zmp_velocity: ArrayLike, eta: ArrayLike, delta: ArrayLike, disturbance: ArrayLike = 0.0) -> Array:
    """One exact step of (5.7), or of (7.4) with a constant disturbance w [m/s²]. State (3,)."""
    a, b = discrete_model(eta, delta)
    return a @ jnp.asarray(state) + b * zmp_velocity + disturbance_input(eta, delta) * disturbance


def vertical_step(state: ArrayLike, zmp_velocity: ArrayLike, eta: ArrayLike, delta: ArrayLike, gravity: ArrayLike = 9.81) -> Array:
    """One exact step of the vertical 3D-LIP (3.21), z̈_c = η² (z_c − z_z) − g. State (z_c, ż_c, z_z)."""
    return step(state, zmp_velocity, eta, delta, -jnp.asarray(gravity))


def zmp_from_com(com: ArrayLike, com_acceleration: ArrayLike, eta: ArrayLike, disturbance: ArrayLike = 0.0) -> Array:
    """ZMP of the (perturbed) LIP, x_z = x_c − (ẍ_c − w)/η², from (3.13). Units [m]."""
    return jnp.asarray(com) - (jnp.asarray(com_acceleration) - disturbance) / jnp.asarray(eta) ** 2
