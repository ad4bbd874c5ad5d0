"""ρ-update rules (solver.rho_update): OSQP's and the floor-aware one, on the diagnosed float32 QP, against OSQP,
under jit and vmap, with compaction, in every operator (dense, structured, dense-cost, bordered) and under grad."""

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from ismpc_jax import config, ismpc, qp
from ismpc_jax.errors import ConfigError
from ismpc_jax.qp import bordered, families, structured
from ismpc_jax.qp.settings import RHO_UPDATE, RHO_UPDATES
from ismpc_jax.qp.problem import Status
from qp_helpers import ACCURATE, check_against_osqp, osqp_reference, stack_problems

OSQP, FLOOR = qp.Settings(rho_update="osqp"), qp.Settings(rho_update="floor_aware")


class _Captured(Exception):
    pass


@functools.lru_cache(maxsize=8)
def _first_qp(path: str, changes: tuple, dtype):
    """The closed loop's first QP (operator, q, l, u, warm start, shift) of the config at ``path`` with ``changes``.

    Captured under jit, as the closed loop forms it (inside its compiled step): prepare, the initial state and the
    step up to its QP are one program. Called eagerly they compiled each of their operations on its own (739 and
    439 compiles in the two tests that capture first)."""
    cfg = ismpc.config_cast(config.override(config.load(path), dict(changes)), dtype)

    def capture_first_qp(cfg):
        found = {}

        def capture(op, q, l, u, settings, warm_start=None, status0=None, return_operator=False, shift=None):
            found["qp"] = (op, q, l, u, warm_start, shift)
            raise _Captured

        original = ismpc.qp.solve_operator
        ismpc.qp.solve_operator = capture
        try:
            ismpc.mpc_step(cfg, ismpc.prepare(cfg), ismpc.initial_state(cfg))
        except _Captured:
            pass
        finally:
            ismpc.qp.solve_operator = original
        return found["qp"]  # tracers of this trace: the jitted function's outputs

    return jax.jit(capture_first_qp)(cfg)


def _solve_captured(captured, settings):
    op, q, l, u, warm, shift = captured
    run = jax.jit(lambda op, q, l, u: qp.solve_operator(op, q, l, u, settings, warm, return_operator=True, shift=shift))
    return run(op, q, l, u)


TWO_MASS = ("configs/nao_two_mass.toml", (("two_mass.secondary_mass_fraction", 0.0),))
AFP = ("configs/nao.toml", (("footstep_placement.automatic", True),))


def test_the_rule_is_a_validated_setting():
    assert qp.Settings().rho_update == RHO_UPDATE and RHO_UPDATES == ("osqp", "floor_aware")
    assert config.loads('[solver]\nrho_update = "floor_aware"').solver.rho_update == "floor_aware"
    with pytest.raises(ConfigError) as info:
        config.loads('[solver]\nrho_update = "floor"')
    assert "solver.rho_update = 'floor': must be one of 'osqp', 'floor_aware'" in str(info.value)
    with pytest.raises(ConfigError, match=r"solver.rho_update_floor = 0.0: must be > 0"):
        qp.Settings(rho_update_floor=0.0)


def test_floor_aware_lowers_rho_on_the_float32_two_mass_qp_that_osqps_rule_never_adapts():
    """The two-mass closed loop's first QP (f = 0; docs/testing.md#profile): in float32 the primal residual sits at
    its rounding floor, OSQP's ratio stays in its dead band and ρ is never updated (2640 iterations, measured);
    the floor-aware rule lowers ρ and stops in 170 (float64, OSQP's rule: 380), closer to float64's solution."""
    (sol64, op64) = _solve_captured(_first_qp(*TWO_MASS, jnp.float64), OSQP)
    (old, op_old), (new, op_new) = (_solve_captured(_first_qp(*TWO_MASS, jnp.float32), s) for s in (OSQP, FLOOR))
    assert int(sol64.status) == int(old.status) == int(new.status) == Status.SOLVED
    assert int(old.iterations) > 1500 and float(op_old.step) == pytest.approx(0.1)  # the default ρ, never moved
    assert int(new.iterations) < 300 and float(op_new.step) < 0.01, (int(new.iterations), float(op_new.step))
    x64 = np.asarray(sol64.x)
    err_old = np.max(np.abs(np.asarray(old.x, float) - x64))
    err_new = np.max(np.abs(np.asarray(new.x, float) - x64))
    assert err_new < 0.5 * err_old, (err_new, err_old)
    # float64: the rule is OSQP's (its floor, 1e3 · 2.2e-16, is never reached here)
    sol64_new, op64_new = _solve_captured(_first_qp(*TWO_MASS, jnp.float64), FLOOR)
    assert int(sol64_new.iterations) == int(sol64.iterations) and float(op64_new.step) == float(op64.step)
    np.testing.assert_array_equal(np.asarray(sol64_new.x), x64)


@pytest.mark.parametrize("make,shape", [(families.dense, (12, 18)), (families.equality_only, (20, 8)),
                                        (families.with_infinite_bounds, (15, 25))],
                         ids=["dense", "equality_only", "infinite_bounds"])
def test_float64_floor_aware_agrees_with_osqp_and_equals_osqps_rule(make, shape):
    rng = np.random.default_rng(3)
    probs = [make(rng, *shape) for _ in range(6)]
    batch = stack_problems(probs)
    solve = lambda s: jax.jit(jax.vmap(lambda P, q, A, l, u: qp.solve(P, q, A, l, u, s)))(*(batch[k] for k in "PqAlu"))  # noqa: E731
    accurate = solve(qp.Settings(**{**_fields(ACCURATE), "rho_update": "floor_aware", "compaction_levels": 0}))
    check_against_osqp(probs, accurate)
    a, b = solve(OSQP), solve(FLOOR)  # default tolerances
    np.testing.assert_array_equal(np.asarray(a.iterations), np.asarray(b.iterations))
    np.testing.assert_array_equal(np.asarray(a.x), np.asarray(b.x))


def _fields(s: qp.Settings) -> dict:
    import dataclasses

    return {f.name: getattr(s, f.name) for f in dataclasses.fields(s)}


def _structured(settings, dtype, probs):
    arrays = [np.stack([p["structure"][k] for p in probs]) for k in ("angles", "weights")]
    arrays += [np.stack([p[k] for p in probs]) for k in "qlu"]

    def one(angles, weights, q, l, u):
        op = structured.zmp_operator(angles, 0.01, weights, settings)
        return qp.solve_operator(op, q, l, u, settings)

    return jax.jit(jax.vmap(one))(*(jnp.asarray(a, dtype) for a in arrays)), one, arrays


def test_float32_floor_aware_reaches_the_default_tolerance_as_close_to_osqp_under_vmap_and_compaction():
    """Cold IS-MPC QPs (C = 50) in float32: the same statuses as OSQP's rule (all SOLVED), x as close to OSQP's
    reference as float64 at the same tolerance (factor 2 + 1e-3, as test_qp_admm's float32 test); the vmapped solve
    equals single jitted solves, and straggler compaction the plain loop."""
    rng = np.random.default_rng(12)
    probs = [families.ismpc_shaped(rng, 50, turn=0.3) for _ in range(8)]
    refs = [osqp_reference(p, 1e-9)[0] for p in probs]
    old, _, _ = _structured(qp.Settings(rho_update="osqp", compaction_levels=0), jnp.float32, probs)
    s = qp.Settings(rho_update="floor_aware", compaction_levels=0)
    new, one, arrays = _structured(s, jnp.float32, probs)
    f64, _, _ = _structured(s, jnp.float64, probs)
    assert np.all(np.asarray(old.status) == Status.SOLVED) and np.all(np.asarray(new.status) == Status.SOLVED)
    for i, ref in enumerate(refs):
        err64 = np.max(np.abs(np.asarray(f64.x[i]) - ref))
        assert np.max(np.abs(np.asarray(new.x[i], float) - ref)) <= 2 * err64 + 1e-3
    single = jax.jit(one)
    for i in (0, 5):
        sol = single(*(jnp.asarray(a[i], jnp.float32) for a in arrays))
        assert int(sol.iterations) == int(new.iterations[i]) and int(sol.status) == int(new.status[i])
        np.testing.assert_allclose(np.asarray(sol.x), np.asarray(new.x[i]), rtol=0, atol=1e-5)
    compact, _, _ = _structured(qp.Settings(rho_update="floor_aware", compaction_levels=2, compaction_fraction=0.25,
                                            compaction_min_batch=1), jnp.float32, probs)
    np.testing.assert_array_equal(np.asarray(compact.status), np.asarray(new.status))
    np.testing.assert_array_equal(np.asarray(compact.iterations), np.asarray(new.iterations))


@pytest.mark.parametrize("case", [TWO_MASS, AFP], ids=["dense_cost", "bordered"])
def test_the_closed_loops_operators_take_the_rule(case):
    """The two-mass scheme's DenseCostZmpOperator and the AFP scheme's BorderedZmpOperator: float32 solved under
    either rule, never more iterations with the floor-aware one here; float64 the same under both."""
    op32 = _first_qp(*case, jnp.float32)
    assert isinstance(op32[0], structured.DenseCostZmpOperator if case is TWO_MASS else bordered.BorderedZmpOperator)
    (old, _), (new, _) = (_solve_captured(op32, s) for s in (OSQP, FLOOR))
    assert int(old.status) == int(new.status) == Status.SOLVED
    assert int(new.iterations) <= int(old.iterations)
    (a, _), (b, _) = (_solve_captured(_first_qp(*case, jnp.float64), s) for s in (OSQP, FLOOR))
    assert int(a.iterations) == int(b.iterations)
    np.testing.assert_array_equal(np.asarray(a.x), np.asarray(b.x))


def test_gradients_through_a_float32_floor_aware_solve_match_float64():
    """Implicit differentiation is untouched: d(sum x)/dq of a float32 floor-aware dense solve against float64's."""
    prob = families.ismpc_shaped(np.random.default_rng(4), 30)

    def grad(dtype, settings):
        P, q, A, l, u = (jnp.asarray(prob[k], dtype) for k in "PqAlu")
        return jax.jit(jax.grad(lambda q: jnp.sum(qp.solve(P, q, A, l, u, settings).x)))(q)

    tight = dict(eps_abs=1e-6, eps_rel=1e-6, max_iter=20000)
    g64 = np.asarray(grad(jnp.float64, qp.Settings(**tight)))
    g32 = np.asarray(grad(jnp.float32, qp.Settings(rho_update="floor_aware", **tight)), float)
    assert np.all(np.isfinite(g32)) and np.max(np.abs(g64)) > 1e-3
    np.testing.assert_allclose(g32, g64, rtol=0, atol=1e-2 * np.max(np.abs(g64)))


@pytest.mark.parametrize("dtype", [jnp.float32, jnp.float64])
def test_the_rules_decision_in_each_case_under_jit_and_vmap(dtype):
    """qp.admm.rho_ratio on hand-set residuals: OSQP's ratio outside the dead band; inside it, floor_aware steps ρ
    down when the primal is met at its floor and the dual is not, up in the mirror case (the half that the measured
    workloads never reached), and keeps OSQP's ratio when both or neither are met or the met one is above its floor."""
    from ismpc_jax.qp.admm import rho_ratio
    eps = float(jnp.finfo(dtype).eps)
    floor = FLOOR.rho_update_floor * eps
    tol = FLOOR.adaptive_rho_tolerance
    met, unmet, tiny, above = 1e-5, 1e-2, 0.5 * floor, 10 * floor  # residuals against eps_prim = eps_dual = 1e-4
    # (p_rel, d_rel, prim, dual): the floored one's normalized residual is tiny, the ratio √(p_rel/d_rel) inside the band
    cases = {
        "primal met at its floor": ((tiny, tiny * 4, met, unmet), "down"),
        "dual met at its floor": ((tiny * 4, tiny, unmet, met), "up"),
        "both met": ((tiny, tiny * 4, met, met), "osqp"),
        "neither met": ((tiny, tiny * 4, unmet, unmet), "osqp"),
        "primal met above its floor": ((above, above * 4, met, unmet), "osqp"),
        "dual met above its floor": ((above * 4, above, unmet, met), "osqp"),
        "outside the band": ((tiny, tiny * 100, met, unmet), "osqp"),
    }
    args = np.array([c for c, _ in cases.values()], dtype)
    eps_tol = jnp.full(len(cases), 1e-4, dtype)
    run = jax.jit(jax.vmap(lambda p_rel, d_rel, prim, dual, e: rho_ratio(p_rel, d_rel, prim, dual, e, e, FLOOR)))
    got = np.asarray(run(*args.T, eps_tol))
    osqp = np.asarray(jax.vmap(lambda p, d: rho_ratio(p, d, p, d, p, d, OSQP))(args[:, 0], args[:, 1]))
    np.testing.assert_allclose(osqp, np.sqrt(args[:, 0] / args[:, 1]), rtol=1e-6)
    for (name, (_, expected)), r, o in zip(cases.items(), got, osqp):
        if expected == "down":
            assert r < 1 / tol and r > 0.99 / tol, name  # just beyond the band: OSQP's smallest step down
        elif expected == "up":
            assert r > tol and r < 1.01 * tol, name
        else:
            assert r == o, name
    assert (1 / tol <= osqp[0] <= tol) and (1 / tol <= osqp[1] <= tol)  # the floored cases are inside OSQP's band
