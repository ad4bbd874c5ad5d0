"""Certification in physics: the failure function of a batched MJX rollout, for ``tune.certify``.

A draw is a push of the family: force ~ U[0, force_max] [N] at an azimuth ~ U[0, 2π) starting at a time
~ U[start_min, start_max] [s], each from its own key (:func:`push_draws`). The push is either a pulse of the
options' ``push_duration`` (``persistent=False``: ``mjx.push_*``) or, as Fig. 7.4's, a force that stays from
its start on, faded in over the options' ``force_ramp`` (``persistent=True``: ``mjx.force_constant`` and
``force_onset``). What the MPC is told of it is the config's (``robust.compensation``, ``disturbance.seen``). A
failure is an instance that did not survive (``Summary.survived`` false: it fell, or an MPC step failed;
``ismpc_jax.sim.rollout``). The tuned θ enters the MJX config through ``spec.with_params``, so the LIP-tuned r
is certified on the same Clopper–Pearson rounds in MJX (experiments/mjx_certify_restriction.py,
docs/deviations.md#tune-mjx-certification). Imports mujoco (``ismpc_jax.sim``) only when called.
"""

from __future__ import annotations

import functools
from typing import Any, Callable, Sequence

import jax
import jax.numpy as jnp
import numpy as np

from ismpc_jax._pytree import replace
from ismpc_jax.config import Config
from ismpc_jax.tune.spec import with_params

__all__ = ["OUTCOME_FIELDS", "push_parameters", "push_draws", "push_outcomes", "push_failures", "mjx_failure"]

# what push_outcomes reports per draw: the rollout's outcome and the push it drew
OUTCOME_FIELDS = ("survived", "fallen", "fall_time", "mpc_failed", "mpc_failed_time", "force", "azimuth", "start")


def push_parameters(keys, force_max: float, start_min: float, start_max: float):
    """(force [N], azimuth [rad], start [s]), each (n,), of the pushes drawn from ``keys`` (n, 2), all uniform."""
    def one(key):
        kf, kd, ks = jax.random.split(key, 3)
        dtype = jnp.result_type(float)
        return (jax.random.uniform(kf, (), dtype, 0.0, force_max), jax.random.uniform(kd, (), dtype, 0.0, 2 * jnp.pi),
                jax.random.uniform(ks, (), dtype, start_min, start_max))

    return jax.vmap(one)(keys)


def push_draws(opts, keys, force_max: float, start_min: float, start_max: float, persistent: bool = False):
    """Mjx options (n,) with one random push each from ``keys`` (n, 2) (:func:`push_parameters`): a pulse
    (``push_*``), or with ``persistent`` a force from the start on (``force_constant``, ``force_onset``)."""
    def one(force, direction, start):
        if persistent:
            return replace(opts, force_constant=force * jnp.stack([jnp.cos(direction), jnp.sin(direction)]),
                           force_onset=start)
        return replace(opts, push_force=force, push_direction=direction, push_start=start)

    return jax.vmap(one)(*push_parameters(keys, force_max, start_min, start_max))


@functools.partial(jax.jit, static_argnames=("params", "persistent"))
def push_outcomes(rb, cfg: Config, opts, theta, keys, family, params: tuple[str, ...], persistent: bool = False):
    """{OUTCOME_FIELDS: (n,)} of the rollouts of ``with_params(cfg, params, θ)`` under the pushes ``push_draws(opts,
    keys, *family, persistent)``; family = (force_max [N], start_min [s], start_max [s]) is traced (one compile)."""
    from ismpc_jax.sim import rollout

    c = with_params(cfg, params, theta)
    batch = push_draws(opts, keys, family[0], family[1], family[2], persistent)
    s = jax.vmap(lambda o: rollout.rollout(rb, c, o).summary)(batch)
    force, azimuth, start = push_parameters(keys, family[0], family[1], family[2])
    return {"survived": s.survived, "fallen": s.fallen, "fall_time": s.fall_time, "mpc_failed": s.mpc_failed,
            "mpc_failed_time": s.mpc_failed_time, "force": force, "azimuth": azimuth, "start": start}


def push_failures(rb, cfg: Config, opts, theta, keys, family, params: tuple[str, ...], persistent: bool = False):
    """(n,) bool: the rollouts of :func:`push_outcomes` that did not survive."""
    return ~push_outcomes(rb, cfg, opts, theta, keys, family, params, persistent)["survived"]


def mjx_failure(cfg: Config, opts, params: Sequence[str], force_max: float, start_min: float, start_max: float,
                persistent: bool = False, log: list[dict[str, Any]] | None = None) -> Callable[[Any, Any], Any]:
    """failure(θ, keys) -> (n,) bool: the MJX rollout of ``with_params(cfg, params, θ)`` under a push per key did
    not survive. ``cfg``, ``opts``: an MJX experiment config (``sim.options.load``), validated here. ``log``: each
    call appends {"theta", "keys" (n, 2), OUTCOME_FIELDS...} as NumPy arrays (why each draw failed, and where)."""
    from ismpc_jax.sim import options, rollout

    options.validate(cfg, opts)
    opts = options.from_dict({"record": False}, base=opts)
    rb = rollout.robot(cfg.robot.name)  # loaded outside the trace (cached)
    family = jnp.asarray([force_max, start_min, start_max], jnp.result_type(float))

    def failure(theta, keys):
        out = push_outcomes(rb, cfg, opts, jnp.asarray(theta, family.dtype), keys, family, tuple(params), persistent)
        if log is not None:
            log.append({"theta": np.asarray(theta, float), "keys": np.asarray(keys),
                        **{k: np.asarray(v) for k, v in out.items()}})
        return ~out["survived"]

    return failure
