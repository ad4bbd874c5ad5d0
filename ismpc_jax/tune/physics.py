"""Certification in physics: the failure function of a batched MJX rollout, for ``tune.certify``.

A draw is a push of the family: force ~ U[0, force_max] [N] at an azimuth ~ U[0, 2π) starting at a time
~ U[start_min, start_max] [s], for the options' ``push_duration``, each from its own key
(:func:`push_draws`); a failure is an instance that did not survive (``Summary.survived`` false: it fell,
or an MPC step failed; ``ismpc_jax.sim.rollout``). The tuned θ enters the MJX config through
``spec.with_params``, so the LIP-tuned r is certified on the same Clopper–Pearson rounds in MJX.
Imports mujoco (``ismpc_jax.sim``) only when called.
"""

from __future__ import annotations

import functools
from typing import Sequence

import jax
import jax.numpy as jnp

from ismpc_jax._pytree import replace
from ismpc_jax.config import Config
from ismpc_jax.tune.spec import with_params

__all__ = ["push_draws", "push_failures", "mjx_failure"]


def push_draws(opts, keys, force_max: float, start_min: float, start_max: float):
    """Mjx options (n,) with one random push each from ``keys`` (n, 2): force, azimuth and start uniform."""
    def one(key):
        kf, kd, ks = jax.random.split(key, 3)
        dtype = jnp.result_type(float)
        force = jax.random.uniform(kf, (), dtype, 0.0, force_max)
        direction = jax.random.uniform(kd, (), dtype, 0.0, 2 * jnp.pi)
        start = jax.random.uniform(ks, (), dtype, start_min, start_max)
        return replace(opts, push_force=force, push_direction=direction, push_start=start)

    return jax.vmap(one)(keys)


@functools.partial(jax.jit, static_argnames=("params",))
def push_failures(rb, cfg: Config, opts, theta, keys, family, params: tuple[str, ...]):
    """(n,) bool: the rollouts of ``with_params(cfg, params, θ)`` under the pushes ``push_draws(opts, keys, *family)``
    that did not survive; family = (force_max [N], start_min [s], start_max [s]) is traced (one compile for all)."""
    from ismpc_jax.sim import rollout

    c = with_params(cfg, params, theta)
    batch = push_draws(opts, keys, family[0], family[1], family[2])
    return ~jax.vmap(lambda o: rollout.rollout(rb, c, o).summary.survived)(batch)


def mjx_failure(cfg: Config, opts, params: Sequence[str], force_max: float, start_min: float, start_max: float):
    """failure(θ, keys) -> (n,) bool: the MJX rollout of ``with_params(cfg, params, θ)`` under a push per key did
    not survive. ``cfg``, ``opts``: an MJX experiment config (``sim.options.load``), validated here."""
    from ismpc_jax.sim import options, rollout

    options.validate(cfg, opts)
    opts = options.from_dict({"record": False}, base=opts)
    rb = rollout.robot(cfg.robot.name)  # loaded outside the trace (cached)
    family = jnp.asarray([force_max, start_min, start_max], jnp.result_type(float))
    return lambda theta, keys: push_failures(rb, cfg, opts, jnp.asarray(theta, family.dtype), keys, family, tuple(params))
