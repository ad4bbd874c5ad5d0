"""The critical restriction slope of one disturbance draw: closed-loop failure at a slope r, and a bisection on r.

Shared by the Prop. 7 study (``verify``), the gradient tuner's reference (``tune.empirical_min_slope``)
and experiments/prop7_check.py, so that all three bisect the same closed loop.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from jax import Array

from ismpc_jax import ismpc
from ismpc_jax._pytree import replace
from ismpc_jax.config import Config

__all__ = ["restriction_failure", "slope_bisection"]


def restriction_failure(cfg: Config, scenario, slope: Array) -> tuple[Array, Array]:
    """One closed loop (``ismpc.rollout``) with the restriction slope r = ``slope`` [m/s].

    Returns (failed_step, status): the first infeasible step (−1: feasible throughout) and its
    QP status (−1: none). ``cfg.robust.restriction`` picks the shape of R; its slope rule is ignored.
    """
    dtype = jnp.result_type(cfg.robust.restriction_margin)
    cfg = replace(cfg, robust=replace(cfg.robust, slope_rule="given", restriction_slope=jnp.asarray(slope, dtype)))

    def reduce(status, state, out, detail):
        newly = detail.next.failed & ~state.failed
        return jnp.where(newly, out.status.astype(jnp.int32), status), None

    run = ismpc.rollout(cfg, scenario, reduce=reduce, init=jnp.asarray(-1, jnp.int32), dtype=dtype)
    return run.final.failed_step, run.carry


def slope_bisection(cfg: Config, scenario, probes: Array, top: Array, iterations: Array) -> dict[str, Array]:
    """Closed-loop failures at the probe slopes, then a bisection for the draw's critical slope on [0, top] (one instance).

    One loop of ``len(probes) + iterations`` closed loops (``restriction_failure``), so that a
    single closed loop is traced. The bisection keeps ``low`` failing and ``high`` feasible; it
    is meaningful when the draw fails at r = 0 and not at ``top`` (the caller checks, e.g. with
    probes 0 and ``top``): then ``high`` is a slope that keeps the draw feasible, within
    top/2^iterations of where it turns feasible (a crossing: feasibility need not be monotone in r).

    Args:
        probes: (n,) slopes [m/s] (n static, may be 0); top: upper end [m/s]; iterations: bisection steps (traced).
    Returns: failed (n,) bool and status (n,) int32 at the probes, low and high [m/s].
    """
    probes = jnp.asarray(probes, jnp.result_type(cfg.robust.restriction_margin))
    n = probes.shape[0]
    zero = jnp.zeros((), probes.dtype)

    def body(i, carry):
        lo, hi, failed, status = carry
        if n:
            probing = i < n
            j = jnp.minimum(i, n - 1)
            r = jnp.where(probing, probes[j], 0.5 * (lo + hi))
        else:
            probing, j, r = jnp.asarray(False), 0, 0.5 * (lo + hi)
        k, st = restriction_failure(cfg, scenario, r)
        fails = k >= 0
        if n:
            failed = jnp.where(probing, failed.at[j].set(fails), failed)
            status = jnp.where(probing, status.at[j].set(st), status)
        bisect = ~probing
        lo = jnp.where(bisect & fails, r, lo)
        hi = jnp.where(bisect & ~fails, r, hi)
        return lo, hi, failed, status

    init = (zero, jnp.asarray(top, probes.dtype), jnp.zeros(n, bool), jnp.full(n, -1, jnp.int32))
    lo, hi, failed, status = jax.lax.fori_loop(0, n + jnp.asarray(iterations, jnp.int32), body, init)
    return {"failed": failed, "status": status, "low": lo, "high": hi}
