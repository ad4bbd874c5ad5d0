"""Straggler compaction (qp.compaction): a vmapped solve that compacts its stragglers returns the plain loop's results."""

import jax
import jax.extend
import jax.numpy as jnp
import numpy as np
import pytest

from ismpc_jax import qp
from ismpc_jax.errors import ConfigError
from ismpc_jax.qp import compaction, families, structured
from ismpc_jax.qp.problem import Status
from qp_helpers import dot_precisions, infeasible_dense, stack_problems

C = 40
# levels of 24, 6 and 2 instances (the batches below have 24): the hard instances end in the last one
COMPACT = dict(compaction_levels=2, compaction_fraction=0.25, compaction_min_batch=1)
PLAIN = qp.Settings(compaction_levels=0)


def _structured_batch(dtype):
    """24 cold IS-MPC QPs (C = 40): 19 feasible ones, 2 with tight boxes (slow), 3 infeasible (certified late)."""
    rng = np.random.default_rng(7)
    probs = [families.ismpc_shaped(rng, C, turn=0.4) for _ in range(19)]
    probs += [families.ismpc_shaped(rng, C, box=0.004) for _ in range(2)]
    probs += [families.ismpc_infeasible(rng, C) for _ in range(3)]
    order = rng.permutation(len(probs))  # the hard ones spread over the batch
    probs = [probs[i] for i in order]
    arrays = [np.stack([p["structure"][k] for p in probs]) for k in ("angles", "weights")]
    arrays += [np.stack([p[k] for p in probs]) for k in "qlu"]
    return [jnp.asarray(a, dtype) for a in arrays]


def _solve_structured(settings, jit=True):
    def one(angles, weights, q, l, u):
        op = structured.zmp_operator(angles, 0.01, weights, settings)
        sol, op_final = qp.solve_operator(op, q, l, u, settings, return_operator=True)
        return sol, op_final.step

    return jax.jit(jax.vmap(one)) if jit else jax.vmap(one)


def _assert_same(a, b):
    np.testing.assert_array_equal(np.asarray(a.status), np.asarray(b.status))
    np.testing.assert_array_equal(np.asarray(a.iterations), np.asarray(b.iterations))
    for name in ("x", "y", "z", "primal_residual", "dual_residual"):
        np.testing.assert_array_equal(np.asarray(getattr(a, name)), np.asarray(getattr(b, name)), err_msg=name)


@pytest.mark.parametrize("dtype", [jnp.float32, jnp.float64])
def test_compacted_structured_batch_equals_the_plain_loop(dtype):
    data = _structured_batch(dtype)
    plain, rho_plain = _solve_structured(PLAIN)(*data)
    compact, rho_compact = _solve_structured(qp.Settings(**COMPACT))(*data)
    status = np.asarray(plain.status)
    iterations = np.asarray(plain.iterations)
    assert np.sum(status == Status.PRIMAL_INFEASIBLE) == 3 and np.sum(status == Status.SOLVED) == 21, status
    assert np.sum(iterations > np.median(iterations)) > 6  # level 0 compacts before half are decided
    assert iterations.max() > 1.5 * np.median(iterations)  # stragglers
    _assert_same(compact, plain)
    np.testing.assert_array_equal(np.asarray(rho_compact), np.asarray(rho_plain))  # the adapted ρ a loop carries on
    if dtype == jnp.float64:
        # nested vmap (3 × 8): each outer instance compacts its own batch; the same statuses and iterations
        inner = _solve_structured(qp.Settings(**{**COMPACT, "compaction_levels": 1}), jit=False)
        nested, _ = jax.jit(jax.vmap(inner))(*(v.reshape(3, 8, *v.shape[1:]) for v in data))
        flat = jax.tree.map(lambda v: v.reshape(24, *v.shape[2:]), nested)
        np.testing.assert_array_equal(np.asarray(flat.status), status)
        np.testing.assert_array_equal(np.asarray(flat.iterations), iterations)
        np.testing.assert_allclose(np.asarray(flat.x), np.asarray(plain.x), rtol=0, atol=1e-12)


def test_compacted_dense_batch_with_an_infeasible_instance_equals_the_plain_loop(dtype=jnp.float32):
    rng = np.random.default_rng(11)
    probs = [families.dense(rng, 6, 9) for _ in range(16)]
    probs[5] = infeasible_dense(rng, 6, 9)
    batch = {k: jnp.asarray(v, dtype) for k, v in stack_problems(probs).items()}
    run = lambda s: jax.jit(jax.vmap(lambda P, q, A, l, u: qp.solve(P, q, A, l, u, s)))(*(batch[k] for k in "PqAlu"))  # noqa: E731
    plain, compact = run(PLAIN), run(qp.Settings(**{**COMPACT, "compaction_levels": 1}))
    assert int(plain.status[5]) == Status.PRIMAL_INFEASIBLE
    _assert_same(compact, plain)


def test_a_batch_that_shares_its_operator_compacts_too():
    """Only q, l, u batched (one structured operator for the whole batch, as in a closed loop over disturbances):
    no leaf of the operator carries the batch axis, which the ρ-leaf probe once vmapped without an axis size."""
    angles, weights, q, l, u = _structured_batch(jnp.float32)

    def run(settings):
        op = structured.zmp_operator(angles[0], 0.01, weights[0], settings)
        return jax.jit(jax.vmap(lambda q, l, u: qp.solve_operator(op, q, l, u, settings)))(q, l, u)

    _assert_same(run(qp.Settings(**COMPACT)), run(PLAIN))


def test_the_vmapped_solve_iterates_a_sub_batch():
    data = _structured_batch(jnp.float64)
    settings = qp.Settings(**COMPACT)
    levels = compaction.sizes(24, settings)
    assert levels == [24, 6, 2]
    assert compaction.sizes(24, qp.Settings()) == [24]  # below the default compaction_min_batch: the plain loop
    assert compaction.sizes(64, qp.Settings()) == [64, 16, 4]

    def loop_batches(fn, *args):
        """Leading sizes of the x carried by the while loops of fn's jaxpr (nested ones included)."""
        sizes = []

        def walk(jaxpr):
            for eqn in jaxpr.eqns:
                if eqn.primitive.name == "while":
                    sizes.extend(v.aval.shape[0] for v in eqn.invars if v.aval.shape[-1:] == (2 * C,) and v.aval.ndim == 2)
                for sub in jax.extend.core.jaxprs_in_params(eqn.params):
                    walk(sub)

        walk(jax.make_jaxpr(fn)(*args).jaxpr)
        return set(sizes)

    assert loop_batches(_solve_structured(settings), *data) == set(levels)
    assert loop_batches(_solve_structured(PLAIN), *data) == {24}


@pytest.mark.parametrize("field,value,match", [
    ("compaction_levels", -1, r"solver.compaction_levels = -1: must be an integer >= 0"),
    ("compaction_fraction", 0.0, r"solver.compaction_fraction = 0.0: must be in \(0, 1\]"),
    ("compaction_fraction", 1.5, r"solver.compaction_fraction = 1.5: must be in \(0, 1\]"),
    ("compaction_min_batch", 0, r"solver.compaction_min_batch = 0: must be an integer >= 1"),
])
def test_bad_compaction_settings_are_rejected(field, value, match):
    with pytest.raises(ConfigError, match=match):
        qp.Settings(**{field: value})


def test_the_compacted_loop_keeps_full_precision_products():
    """The solver's products run at "highest" (qp.problem.full_precision: on a GPU a float32 product at default
    precision is TF32-class, and ADMM stalls; every QP of the MJX walk failed at its first step on an H200).
    The compaction rule is traced when the batch transform reaches it, e.g. when vmap batches a lax.scan body
    traced earlier, after the caller's precision context has closed: it must set the precision itself."""
    angles, weights, q, l, u = _structured_batch(jnp.float32)
    settings = qp.Settings(**COMPACT)

    def one(angles, weights, q, l, u):
        def body(carry, _):
            op = structured.zmp_operator(angles, 0.01, weights, settings)
            return carry, qp.solve_operator(op, q, l, u, settings).x
        return jax.lax.scan(body, 0, None, length=1)[1]

    with jax.default_matmul_precision("default"):
        precisions = dot_precisions(jax.make_jaxpr(jax.vmap(one))(angles, weights, q, l, u).jaxpr)
    highest = (jax.lax.Precision.HIGHEST, jax.lax.Precision.HIGHEST)
    assert len(precisions) > 10
    assert all(p == highest for p in precisions), sorted({str(p) for p in precisions})
