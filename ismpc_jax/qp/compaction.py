"""Straggler compaction of a vmapped ADMM solve: no batch waits for its slowest instance.

A vmapped ``lax.while_loop`` runs every instance until the slowest one stops (JAX's batched
while-loop keeps a finished instance's carry unchanged but still computes it). With compaction
on (``Settings.compaction_levels`` > 0) the solve carries a ``jax.custom_batching.custom_vmap``
rule, so any ``vmap`` over it, however deep (``vmap(simulate)`` over a ``lax.scan`` of
``mpc_step``), sees the batch explicitly. With sizes S_0 = B and S_{j+1} = ⌈S_j · f⌉
(f = ``compaction_fraction``), level j iterates its S_j instances while more than S_{j+1} of
them are undecided, then gathers the undecided ones (at most S_{j+1}, padded) into level j + 1;
the last level iterates until all its instances are decided. Each level scatters its results
back into the one above.

Every level runs the plain loop's pass (``check_every`` iterations, the checks, the ρ update)
on the instances still undecided, exactly as JAX's batched while-loop does, from the same carry
(iterates, status, iteration count, operator with its adapted ρ). So each instance runs the
same arithmetic as without compaction; statuses, iteration counts and solutions agree bitwise
where XLA compiles that arithmetic alike for the batch sizes involved (tests: float32 and float64
batches), else to rounding (seen in float32 on the CPU: the same instance a few checks later or
earlier). Called without ``vmap`` the solve is the plain loop.
Measured: experiments/benchmarks/branch_compare.py.
"""

from __future__ import annotations

import math
from typing import Callable

import jax
import jax.numpy as jnp
from jax import Array

from ismpc_jax.qp.problem import Status, full_precision
from ismpc_jax.qp.settings import Settings

__all__ = ["sizes", "solve"]


def sizes(batch: int, s: Settings) -> list[int]:
    """Batch sizes of the levels: S_0 = batch, S_{j+1} = ⌈S_j · compaction_fraction⌉, at most compaction_levels more
    (none below ``compaction_min_batch``)."""
    out = [batch]
    if batch < s.compaction_min_batch:
        return out
    for _ in range(s.compaction_levels):
        nxt = max(1, math.ceil(out[-1] * s.compaction_fraction))
        if nxt >= out[-1]:
            break
        out.append(nxt)
    return out


def _rho_leaves(op, flags, batch: int) -> list[bool]:
    """Which leaves of ``op`` a ρ update rewrites (``with_rho`` replaces them): found by tracing it once."""
    found: list[bool] = []

    def probe(o):
        new = o.with_rho(o.rho * 1)  # a fresh ρ: every leaf computed from it is a new tracer
        found.extend(a is not b for a, b in zip(jax.tree.leaves(o), jax.tree.leaves(new)))
        return 0

    # axis_size: the operator may be shared by the whole batch (no leaf batched), only q, l, u vary
    jax.eval_shape(jax.vmap(probe, in_axes=(flags,), axis_size=batch), op)
    return found


def _axes(flags):
    return jax.tree.map(lambda b: 0 if b else None, flags)


def solve(body: Callable, undecided: Callable, op, q: Array, l: Array, u: Array, s: Settings, init) -> tuple[object, object]:
    """The ADMM loop of ``body(q, l, u, s)`` (one pass on (iterate, operator)) while ``undecided(iterate, s)``, compacted under vmap."""

    def plain(op, q, l, u, it):
        return jax.lax.while_loop(lambda c: undecided(c[0], s), body(q, l, u, s), (it, op))

    @jax.custom_batching.custom_vmap
    def admm(op, q, l, u, it):
        return plain(op, q, l, u, it)

    @admm.def_vmap
    @full_precision  # traced when the batch transform reaches it (e.g. a scan body batched later), outside the caller's context
    def rule(B, in_batched, op, q, l, u, it):
        # the carried operator is batched where its input is and, with adaptive ρ, where a ρ update writes
        op_flags = in_batched[0]
        if s.adaptive_rho:
            touched = _rho_leaves(op, _axes(op_flags), B)
            op_flags = jax.tree.unflatten(jax.tree.structure(op_flags),
                                          [b or t for b, t in zip(jax.tree.leaves(op_flags), touched)])
        data_flags = list(in_batched[1:4])
        it_flags = jax.tree.map(lambda _: True, it)
        flags = (it_flags, op_flags)
        levels = sizes(B, s)

        def step(carry, q, l, u):
            """One pass on the undecided instances of a level; the decided ones keep their carry (as a batched while)."""
            def one(carry, q, l, u):
                go = undecided(carry[0], s)
                new = body(q, l, u, s)(carry)
                return jax.tree.map(lambda n, o, b: jnp.where(go, n, o) if b else o, new, carry, flags)
            return jax.vmap(one, in_axes=(_axes(flags), *map(_axes, data_flags)), out_axes=_axes(flags))(carry, q, l, u)

        def level(j, carry, q, l, u):
            """Iterate level j (size levels[j]) to the end, compacting into level j + 1 when its turn comes."""
            size = levels[j]
            if j == len(levels) - 1:
                return jax.lax.while_loop(lambda c: jnp.any(undecided(c[0], s)), lambda c: step(c, q, l, u), carry)
            nxt = levels[j + 1]
            carry = jax.lax.while_loop(lambda c: jnp.sum(undecided(c[0], s)) > nxt, lambda c: step(c, q, l, u), carry)
            index = jnp.nonzero(undecided(carry[0], s), size=nxt, fill_value=size)[0]
            safe = jnp.minimum(index, size - 1)
            gather = lambda tree, f: jax.tree.map(lambda v, b: v[safe] if b else v, tree, f)  # noqa: E731
            part_it, part_op = gather(carry, flags)
            # padding slots (fewer than nxt undecided) are marked decided: they never iterate and are dropped below
            part_it = part_it._replace(status=jnp.where(index < size, part_it.status, Status.SKIPPED).astype(jnp.int32))
            done = level(j + 1, (part_it, part_op), *(gather(v, f) for v, f in zip((q, l, u), data_flags)))
            put = lambda full, new, b: full.at[index].set(new, mode="drop") if b else full  # noqa: E731
            return jax.tree.map(put, carry, done, flags)

        if len(levels) == 1:
            out = jax.vmap(plain, in_axes=tuple(map(_axes, in_batched)), out_axes=_axes(flags))(op, q, l, u, it)
            return out, flags
        # the carry batched as the loop carries it: the iterate in full, the operator where flagged
        it = jax.tree.map(lambda v, b: v if b else jnp.broadcast_to(v, (B, *jnp.shape(v))), it, in_batched[4])
        op = jax.tree.map(lambda v, b, b0: jnp.broadcast_to(v, (B, *jnp.shape(v))) if b and not b0 else v,
                          op, op_flags, in_batched[0])
        return level(0, (it, op), q, l, u), flags

    return admm(op, q, l, u, init)
