"""Per-instance tasks of the sweep engine; ``closed_loop`` is the default.

A task acts on one instance (the engine vmaps and shards it) and returns scalars only, so
that a chunk's result is O(B) whatever the run length: margins and solver statistics are
reduced inside the scan instead of stacking K per-step outputs.
"""

from __future__ import annotations

from typing import Any, Callable, Mapping, Sequence

import jax.numpy as jnp
from jax import Array

from ismpc_jax import disturbances, feasibility, ismpc, lip
from ismpc_jax.config import Config
from ismpc_jax.qp.problem import Status
from ismpc_jax.sweep.registry import Task, register_task

__all__ = ["closed_loop", "zmp_box_margin", "region_margin", "compose_disturbances", "task_inputs", "CLOSED_LOOP",
           "DRAWS_KEY"]


def zmp_box_margin(zmp: Array, center: Array, angle: Array, half: Array) -> Array:
    """Signed distance [m] of the ZMP (2,) to the boundary of its box, in the box frame: > 0 inside.

    min over the two box axes of (half size − |offset|), the ∞-norm distance to the nearest side.
    """
    rel = zmp - center
    c, s = jnp.cos(angle), jnp.sin(angle)
    local = jnp.stack([c * rel[0] + s * rel[1], -s * rel[0] + c * rel[1]])
    return jnp.min(half - jnp.abs(local))


def region_margin(xu: Array, lo: Array, hi: Array) -> Array:
    """Signed distance [m] of x_u (2,) to the feasibility region [lo, hi] (Prop. 4): > 0 inside."""
    return jnp.minimum(jnp.min(xu - lo), jnp.min(hi - xu))


def _region(cfg: Config, model: ismpc.Model, state: ismpc.MpcState, plan, w_known: Array | None) -> tuple[Array, Array, Array]:
    """The Prop. 4 region (lo (2,), hi (2,)) at t_k, with (7.9)'s compensation and restriction if configured,
    and the largest |box orientation| over the control horizon (the region is exact when it is 0)."""
    return feasibility.region_at(cfg, model.eta, state.time, state.lip[:, 2], plan, w_known)


DRAWS_KEY = "draws.key"  # task input of the ``draws`` family: the instance's PRNG key (2,) uint32


def closed_loop(cfg: Config, inputs: Mapping[str, Array] | None = None,
                disturbance: ismpc.DisturbanceFn | None = None) -> dict[str, Array]:
    """Run the closed loop of ``ismpc.simulate`` for one instance and reduce it to its outcome.

    The plant sees the config's own disturbance, ``disturbances.from_config(cfg)`` (constant force,
    sinusoid, slope, impulsive push as a state jump, bounded variation (7.1)/(7.2)), so that every
    ``disturbance.*`` field is a sweep axis, plus ``disturbance``, the active families' sum. The
    bounded variation is drawn from ``simulation.seed``, the same draw for every instance, unless
    the ``draws`` family gives each instance its own key (``inputs["draws.key"]``).

    The loop is ``ismpc.rollout`` (the scan of ``simulate``; tests check they agree), with running
    reductions in its ``reduce`` carry. Steps after a failure are frozen and skipped,
    so every reduction is over the steps that were attempted (the failing one included).

    Returns scalars:
        feasible: no QP failed; failed_step (−1: none), failed_time [s] (nan: none), failed_status (qp.Status, −1: none).
        zmp_margin [m]: min over steps of the ZMP's distance to its box boundary (> 0 inside), ``zmp_box_margin``.
        xu_margin [m]: min over steps of x_u's distance to the Prop. 4 region (> 0 inside); nan for the
            standard MPC (no stability constraint). Exact while box orientations are 0 (Assumption 4):
            ``box_angle_max`` reports the largest |orientation| met.
        xu_margin_at_failure [m]: the region margin at the failing step (< 0: the QP was truly infeasible).
        iterations_mean, iterations_max, max_iter_steps (steps that hit the cap), primal_residual_max (solved steps).
        com_offset_max [m]: max |x_c − x_z| over axes and steps, the quantity bounded in (5.53).
        steps: steps attempted.
    """
    model = ismpc.prepare(cfg)
    dtype = jnp.asarray(cfg.robot.com_height).dtype  # the run keeps the config's dtype (a float32 batch stays float32)
    with_region = cfg.mpc.scheme == "ismpc"
    inf = jnp.asarray(jnp.inf, dtype)
    zero = jnp.asarray(0.0, dtype)
    acc0 = {
        "zmp_margin": inf, "xu_margin": inf, "xu_margin_at_failure": jnp.asarray(jnp.nan, dtype),
        "failed_status": jnp.asarray(-1, jnp.int32), "iterations_sum": jnp.asarray(0, jnp.int32),
        "iterations_max": jnp.asarray(0, jnp.int32), "max_iter_steps": jnp.asarray(0, jnp.int32),
        "primal_residual_max": zero, "com_offset_max": zero, "box_angle_max": zero, "steps": jnp.asarray(0, jnp.int32),
    }

    key = None if inputs is None else inputs.get(DRAWS_KEY)
    parts = (disturbances.from_config(cfg, key), disturbance)

    def reduce(acc, state, out, detail):
        nxt, plan, sol = detail.next, detail.plan, detail.solution
        live = ~state.failed
        newly = nxt.failed & live
        ok = sol.solved
        m_zmp = zmp_box_margin(out.zmp, out.box_center, out.box_angle, out.box_half)
        if with_region:
            # (7.9): the region moves with the w the controller compensates, not the true one
            w_comp = out.compensation if cfg.robust.compensation != "none" else None
            lo, hi, angle = _region(cfg, model, state, plan, w_comp)
            m_xu = region_margin(lip.unstable_component(state.lip, model.eta), lo, hi)
        else:
            m_xu, angle = jnp.asarray(jnp.nan, dtype), jnp.max(jnp.abs(out.box_angle))
        upd = lambda new, old: jnp.where(live, new, old)  # noqa: E731
        acc = {
            "zmp_margin": upd(jnp.minimum(acc["zmp_margin"], m_zmp), acc["zmp_margin"]),
            "xu_margin": upd(jnp.minimum(acc["xu_margin"], m_xu), acc["xu_margin"]),
            "xu_margin_at_failure": jnp.where(newly, m_xu, acc["xu_margin_at_failure"]),
            "failed_status": jnp.where(newly, sol.status.astype(jnp.int32), acc["failed_status"]),
            "iterations_sum": acc["iterations_sum"] + jnp.where(live, sol.iterations, 0).astype(jnp.int32),
            "iterations_max": upd(jnp.maximum(acc["iterations_max"], sol.iterations.astype(jnp.int32)), acc["iterations_max"]),
            "max_iter_steps": acc["max_iter_steps"] + (live & (sol.status == Status.MAX_ITER)).astype(jnp.int32),
            "primal_residual_max": jnp.where(live & ok, jnp.maximum(acc["primal_residual_max"], sol.primal_residual),
                                             acc["primal_residual_max"]),
            "com_offset_max": upd(jnp.maximum(acc["com_offset_max"], jnp.max(jnp.abs(state.lip[:, 0] - state.lip[:, 2]))),
                                  acc["com_offset_max"]),
            "box_angle_max": upd(jnp.maximum(acc["box_angle_max"], angle), acc["box_angle_max"]),
            "steps": acc["steps"] + live.astype(jnp.int32),
        }
        return acc, None

    run = ismpc.rollout(cfg, parts, reduce=reduce, init=acc0, dtype=dtype)
    final, acc = run.final, dict(run.carry)
    steps = acc.pop("steps")
    it_sum = acc.pop("iterations_sum")
    failed_step = final.failed_step
    if not with_region:
        acc["xu_margin"] = jnp.asarray(jnp.nan, dtype)
    return {
        "feasible": ~final.failed,
        "failed_step": failed_step,
        "failed_time": jnp.where(failed_step >= 0, failed_step.astype(dtype) * cfg.mpc.period, jnp.nan).astype(dtype),
        **acc,
        "iterations_mean": (it_sum / jnp.maximum(steps, 1)).astype(dtype),
        "steps": steps,
    }


def compose_disturbances(makers: Sequence[Callable[[], ismpc.DisturbanceFn | None]]) -> ismpc.DisturbanceFn | None:
    """Sum the (true, known) disturbances of several families; None when none is active."""
    fns = [f for f in (m() for m in makers) if f is not None]
    if not fns:
        return None
    if len(fns) == 1:
        return fns[0]

    def total(t, state):
        outs = [f(t, state) for f in fns]
        w_true = sum(o[0] for o in outs)
        knowns = [o[1] for o in outs if o[1] is not None]
        return w_true, (sum(knowns) if knowns else None)

    return total


def _check(cfg: Config) -> None:
    ismpc.validate(cfg)


CLOSED_LOOP = register_task(Task(
    name="closed_loop",
    fn=closed_loop,
    version="2",  # 2: the config's disturbance reaches the plant
    check=_check,
    success="feasible",
    margins=("zmp_margin", "xu_margin"),
    doc="IS-MPC closed loop (ismpc.mpc_step under lax.scan): feasibility, margins, solver statistics",
))


def task_inputs(inputs: Mapping[str, Any], prefix: str) -> dict[str, Any]:
    """The inputs of one family (keys without the '<family>.' prefix)."""
    n = len(prefix) + 1
    return {k[n:]: v for k, v in inputs.items() if k.startswith(prefix + ".")}
