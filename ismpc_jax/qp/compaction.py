"""Straggler compaction of a vmapped ADMM solve: no batch waits for its slowest instance.

A vmapped ``lax.while_loop`` runs every instance until the slowest one stops (JAX's batched
while-loop keeps a finished instance's carry unchanged but still computes it). With compaction
on (``Settings.compaction_after`` > 0) the solve carries a ``jax.custom_batching.custom_vmap``
rule, so any ``vmap`` over it, however deep (``vmap(simulate)`` over a ``lax.scan`` of
``mpc_step``), sees the batch explicitly:

1. the whole batch B runs a first block of ``compaction_after`` iterations;
2. while instances are undecided, a round gathers up to S = ⌈B · ``compaction_fraction``⌉ of
   them (the first S by index) into a fixed-size sub-batch, iterates it and scatters it back:
   to the end when at most S are left, else for one more block (finished slots are taken
   by the next undecided instances in the next round).

Each instance runs the same iteration from the same carry (iterates, status, iteration count,
ρ) as in the plain loop, checks at the same iteration counts and adapts ρ at the same ones, so
statuses, iteration counts and solutions are those of the plain loop (bitwise up to how XLA
compiles the same arithmetic for another batch size). Called without ``vmap`` the solve is the
plain loop. The operator is rebuilt in the sub-batch from its ρ (``Operator.with_rho``), which
carries the adapted ρ exactly (a structured operator's O(C) update; a dense one refactors).
Measured: experiments/benchmarks/stragglers.py.
"""

from __future__ import annotations

import math
from typing import Callable

import jax
import jax.numpy as jnp
from jax import Array

from ismpc_jax.qp.problem import Status
from ismpc_jax.qp.settings import Settings

__all__ = ["first_block", "sub_batch", "solve"]


def first_block(s: Settings) -> int | None:
    """Iterations of the first block (``compaction_after`` rounded up to a multiple of the check interval), or None: off."""
    if not s.compaction_after:
        return None
    k = max(1, min(s.check_every, s.max_iter))
    block = k * -(-s.compaction_after // k)
    return block if block < s.max_iter else None


def sub_batch(batch: int, s: Settings) -> int:
    """Fixed size S of the straggler sub-batch for a batch of ``batch`` instances."""
    return max(1, min(batch, math.ceil(batch * s.compaction_fraction)))


def _rho_leaves(op, flags) -> list[bool]:
    """Which leaves of ``op`` a ρ update rewrites (``with_rho`` replaces them): found by tracing it once."""
    found: list[bool] = []

    def probe(o):
        new = o.with_rho(o.rho * 1)  # a fresh ρ: every leaf computed from it is a new tracer
        found.extend(a is not b for a, b in zip(jax.tree.leaves(o), jax.tree.leaves(new)))
        return 0

    jax.eval_shape(jax.vmap(probe, in_axes=(flags,)), op)
    return found


def solve(loop: Callable, op, q: Array, l: Array, u: Array, s: Settings, init) -> tuple[object, object]:
    """``loop(op, q, l, u, s, iterate, limit) -> (iterate, operator)`` to the cap, compacted under vmap."""
    block = first_block(s)

    @jax.custom_batching.custom_vmap
    def admm(op, q, l, u, it):
        return loop(op, q, l, u, s, it, s.max_iter)

    @admm.def_vmap
    def rule(B, in_batched, op, q, l, u, it):
        axes = [jax.tree.map(lambda b: 0 if b else None, flags) for flags in in_batched]
        # the carried operator: batched where its input is, and (adaptive ρ) where a ρ update writes
        op_flags = in_batched[0]
        if s.adaptive_rho:
            touched = _rho_leaves(op, axes[0])
            op_flags = jax.tree.unflatten(jax.tree.structure(op_flags),
                                          [b or t for b, t in zip(jax.tree.leaves(op_flags), touched)])
        op_axes = jax.tree.map(lambda b: 0 if b else None, op_flags)
        it_flags = jax.tree.map(lambda _: True, it)
        S = sub_batch(B, s)
        run = lambda limit: jax.vmap(lambda *a: loop(*a[:4], s, a[4], limit), in_axes=tuple(axes),  # noqa: E731
                                     out_axes=(0, op_axes))
        if S >= B:
            return run(s.max_iter)(op, q, l, u, it), (it_flags, op_flags)
        it, op_c = run(block)(op, q, l, u, it)

        def undecided(it):
            return (it.status == Status.UNSOLVED) & (it.iterations < s.max_iter)

        def round_(carry):
            it, op_c = carry
            todo = undecided(it)
            index = jnp.nonzero(todo, size=S, fill_value=B)[0]
            valid = index < B
            safe = jnp.minimum(index, B - 1)
            gather = lambda tree, flags: jax.tree.map(lambda v, b: v[safe] if b else v, tree, flags)  # noqa: E731
            part = gather(it, it_flags)
            # padding slots (fewer than S undecided) never iterate and are dropped on the way back
            part = part._replace(status=jnp.where(valid, part.status, Status.SKIPPED).astype(jnp.int32))
            last = jnp.sum(todo) <= S  # all that is left fits: finish it
            limit = jnp.where(last, s.max_iter, jnp.minimum(part.iterations + block, s.max_iter))
            done, op_done = jax.vmap(lambda o, q, l, u, i, lim: loop(o, q, l, u, s, i, lim),
                                     in_axes=(op_axes, *axes[1:4], 0, 0), out_axes=(0, op_axes))(
                gather(op_c, op_flags), *(gather(v, f) for v, f in zip((q, l, u), in_batched[1:4])), part, limit)
            put = lambda full, new, b: full.at[index].set(new, mode="drop") if b else full  # noqa: E731
            return jax.tree.map(put, it, done, it_flags), jax.tree.map(put, op_c, op_done, op_flags)

        out = jax.lax.while_loop(lambda c: jnp.any(undecided(c[0])), round_, (it, op_c))
        return out, (it_flags, op_flags)

    return admm(op, q, l, u, init)
