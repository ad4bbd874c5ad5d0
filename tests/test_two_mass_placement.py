"""The two-mass scheme with automatic footstep placement (Sect. 9.2): the secondary ZMP affine in the footsteps,
the fixed-footstep QP when the footsteps are pinned, the placement scheme at m = 0, the total ZMP (3.32) in the box
(9.6) along a closed loop under vmap over the mass fraction (float32, float64), d/df against central differences.

One compile per dtype (the step-by-step loop of a batch, under jit(vmap)), plus the placement scheme's loop and the
gradient's in float64.
"""

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from ismpc_jax import config, footsteps, ismpc, placement, schemes, two_mass
from ismpc_jax._pytree import replace
from ismpc_jax.qp.problem import Status
from ismpc_jax.schemes import two_mass as fixed_scheme
from ismpc_jax.timeline import switch_tolerance, timeline
from two_mass_helpers import ACCURATE, check_fraction_gradient

CONFIG = "configs/nao_two_mass.toml"
STEPS = 110  # 1.1 s: the initial double support, two single supports and the double support between them
SAVED = (5, 40, 75, 95)  # states kept for the QP test: initial double support, single, double, single support
BATCH = ({"two_mass.secondary_mass_fraction": 0.3}, {"two_mass.secondary_mass_fraction": 0.0},
         {"two_mass.secondary_mass_fraction": 0.0, "two_mass.velocity_gain": 0.0})


def _cfg(dtype=jnp.float64, **changes):
    cfg = config.override(config.load(CONFIG), {"footstep_placement.automatic": True, "simulation.duration": 1.2,
                                                **changes})
    return config.cast(cfg, dtype)


def _step(c, state, key):
    """One MPC step, and what the tests check at t_k: the box excess of the total ZMP, the affine map's error."""
    nxt, out, plan, _ = ismpc.mpc_step(c, ismpc.prepare(c), state)
    tl = timeline(plan, state.time, c.mpc.sampling_time, c.mpc.preview_samples,
                  switch_tolerance(c.mpc.sampling_time, c.mpc.period))
    # the total ZMP at sample 1 with the footsteps the QP chose, in the box (9.6) of those footsteps
    sec = fixed_scheme.secondary_trajectory(c, state.gait, plan, tl)
    mu = two_mass.mass_ratio(c.two_mass.secondary_mass_fraction)
    total = two_mass.total_zmp(nxt.lip[:, 2], sec.zmp[1], mu, sec.acceleration[1, 2], c.robot.gravity)
    rel, a = total - tl.center[1], tl.angle[1]
    local = jnp.stack([jnp.cos(a) * rel[0] + jnp.sin(a) * rel[1], -jnp.sin(a) * rel[0] + jnp.cos(a) * rel[1]])
    excess = jnp.max(jnp.abs(local) - tl.half_size[1])
    # x_{z,m} = S p + k for any footsteps p (here the chosen ones moved at random)
    moved = replace(plan, pose=plan.pose + 0.05 * jax.random.normal(key, plan.pose.shape, plan.pose.dtype))
    S, known = fixed_scheme.secondary_zmp_map(c, state.gait, moved, tl)
    direct = fixed_scheme.secondary_trajectory(c, state.gait, moved, tl).zmp
    affine = jnp.max(jnp.abs(S @ moved.pose[:, :2] + known - direct))
    return nxt, out, excess, affine


def _loop(batch, steps=STEPS):
    """The closed loop of a batch of configs, step by step under jit(vmap): (final, outputs (K, B), excess, affine, states)."""
    step = jax.jit(jax.vmap(_step, in_axes=(0, 0, None)))
    state = jax.vmap(ismpc.initial_state)(batch)
    outs, excess, affine, saved = [], [], [], {}
    for k in range(steps):
        if k in SAVED:
            saved[k] = state
        state, out, e, a = step(batch, state, jax.random.PRNGKey(k))
        outs.append(out)
        excess.append(np.asarray(e))
        affine.append(np.asarray(a))
    return state, jax.tree.map(lambda *x: np.stack(x), *outs), np.asarray(excess), np.asarray(affine), saved


@pytest.fixture(scope="module", params=[jnp.float32, jnp.float64], ids=["float32", "float64"])
def loop(request):
    cfg = _cfg(request.param)
    batch = config.cast(config.stack([config.override(cfg, c) for c in BATCH]), request.param)
    return (cfg, batch) + _loop(batch)


def test_config_selects_the_placement_variant():
    cfg = _cfg()
    assert schemes.scheme_name(cfg) == "two_mass_placement"
    assert schemes.scheme_name(config.override(cfg, {"footstep_placement.automatic": False})) == "two_mass"
    assert schemes.scheme_name(config.override(cfg, {"two_mass.enabled": False})) == "placement"


def test_total_zmp_in_the_box_along_a_closed_loop_under_vmap_and_the_secondary_zmp_affine(loop):
    cfg, batch, final, out, excess, affine, _ = loop
    dtype = jnp.asarray(cfg.robot.com_height).dtype
    assert out.com.dtype == dtype
    assert np.all(np.asarray(final.failed_step) == -1)
    assert np.all(np.isin(out.status, (Status.SOLVED, Status.SOLVED_INACCURATE))) and np.mean(out.status == 1) > 0.95
    tol = 1e-4  # the ADMM tolerances (measured: 4e-5 in float64 on the f = 0 instance, 5e-6 at f = 0.3)
    assert np.max(excess) < tol, (np.max(excess), np.unravel_index(np.argmax(excess), excess.shape))
    assert np.max(affine) < (1e-5 if dtype == jnp.float32 else 1e-12), np.max(affine)
    # a heavier swing leg moves the chosen footsteps (the candidates are the same)
    assert np.max(np.abs(out.next_footstep[:, 0] - out.next_footstep[:, 1])) > 1e-3


@functools.partial(jax.jit, static_argnames="name")
def _qp(cfg, state, name):
    """The QP of scheme ``name`` at ``state`` with the automatic-placement slots at the plan's footsteps, dense (P, A)."""
    tol = switch_tolerance(cfg.mpc.sampling_time, cfg.mpc.period)
    plan = footsteps.plan(cfg, state.gait, state.time, tolerance=tol)
    tl = timeline(plan, state.time, cfg.mpc.sampling_time, cfg.mpc.preview_samples, tol)
    M = cfg.footstep_placement.max_moving
    state = replace(state, footsteps=plan.pose[1:M + 1])  # a landed slot stands on the plan's footstep
    parts = schemes.get(name).build(cfg, ismpc.prepare(cfg), state, plan, tl, None, tol)
    return parts, parts.op.dense(), plan


def test_pinned_footsteps_give_the_fixed_footstep_qp(loop):
    """With the footsteps at the fixed plan's, the placement QP's rows and cost on u are the fixed variant's."""
    cfg, batch, *_, saved = loop
    if jnp.asarray(cfg.robot.com_height).dtype != jnp.float64:
        pytest.skip("an algebraic identity: float64 only")
    C, M = cfg.mpc.control_samples, cfg.footstep_placement.max_moving
    c = jax.tree.map(lambda x: x[0], batch)
    fixed = config.override(c, {"footstep_placement.automatic": False})
    n, m = 2 * C, 2 * C + 2
    for k, states in saved.items():
        state = jax.tree.map(lambda x: x[0], states)
        afp, (P, A), plan = _qp(c, state, "two_mass_placement")
        ref, (P0, A0), _ = _qp(fixed, state, "two_mass")
        shift = A[:m, n:] @ placement.variables(c, plan.pose[1:M + 1])  # the footstep columns at the pinned footsteps
        assert np.allclose(P[:n, :n], P0, rtol=1e-12, atol=1e-12), k
        assert np.allclose(A[:m, :n], A0, rtol=1e-12, atol=1e-12), k
        assert np.allclose(afp.q[:n], ref.q, rtol=1e-10, atol=1e-12), k
        assert np.allclose(afp.l[:m] - shift, ref.l, rtol=1e-10, atol=1e-10), k
        assert np.allclose(afp.u[:m] - shift, ref.u, rtol=1e-10, atol=1e-10), k
        assert np.max(np.abs(shift)) > 1e-3  # the footsteps do enter the rows


def test_reduces_to_the_placement_scheme_at_zero_secondary_mass(loop):
    """m = 0 and k_v = 0: the placement scheme's QPs (on a dense identity cost block), the same walk (float64)."""
    cfg, batch, _, out, *_ = loop
    if jnp.asarray(cfg.robot.com_height).dtype != jnp.float64:
        pytest.skip("float64: the two operators round differently")
    basic = config.override(jax.tree.map(lambda x: x[2], batch), {"two_mass.enabled": False})
    assert schemes.scheme_name(basic) == "placement"
    final, ref, *_ = _loop(config.cast(config.stack([basic]), jnp.float64))
    assert int(final.failed_step[0]) == -1
    for name in ("com", "com_velocity", "zmp", "zmp_velocity", "next_footstep"):
        err = np.max(np.abs(getattr(out, name)[:, 2] - getattr(ref, name)[:, 0]))
        assert err < 1e-8, (name, err)
    # the secondary mass changes the walk
    assert np.max(np.abs(out.zmp[:, 0] - ref.zmp[:, 0])) > 1e-3


def test_gradient_in_the_mass_fraction_matches_central_differences():
    """d loss / d f through the placement loop (implicit differentiation of each QP in its bounds and in the rows,
    whose footstep columns depend on f), float64, default KKT solve: unrefined 1.4e-4 off, refined (4 passes) 6.6e-7
    (docs/deviations.md#kkt-refinement)."""
    check_fraction_gradient(_cfg(**ACCURATE))
