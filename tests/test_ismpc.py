"""The closed loop: the Ch. 5 outcomes as assertions, batching, freezing on failure, bad input."""

import jax
import jax.extend
import jax.numpy as jnp
import numpy as np
import pytest

from ismpc_jax import config, ismpc, lip
from ismpc_jax.config import ConfigError
from ismpc_jax.qp.problem import Status
from ismpc_jax.schemes import standard
from qp_helpers import dot_precisions
from xla_env import RUN_BOUND

SIMULATE = jax.jit(ismpc.simulate, static_argnames=("steps",))
# Sim 1 (5 s at C = 150): run-bound at level 0 (its standard MPC: 13.6 s of run, 3.6 of compile), LLVM level 2 for
# it (RUN_BOUND: 2.9 and 5.8; the test 23.6 -> 15.8 CPU s). Not Sim 2 (C = 100): 15.1 -> 18.7
SIMULATE_LONG = jax.jit(ismpc.simulate, static_argnames=("steps",), compiler_options=RUN_BOUND)


def _run(path, long=False, **changes):
    cfg = config.load(path)
    if changes:
        cfg = config.override(cfg, changes)
    ismpc.validate(cfg)
    return cfg, (SIMULATE_LONG if long else SIMULATE)(cfg)


def _offset(traj):
    """|x_c − x_z| and |y_c − y_z| per step (K, 2)."""
    return np.abs(np.asarray(traj.steps.com)[:, :2] - np.asarray(traj.steps.zmp))


def test_sim2_standard_mpc_diverges_while_ismpc_stays_within_5_53():
    """Sect. 5.6.4, Sim 2 (T_c = 1 s): the CoM of the standard MPC diverges from the ZMP; IS-MPC's obeys (5.53)."""
    cfg, ism = _run("configs/sim2_stability.toml", **{"simulation.duration": 8.0})
    _, std = _run("configs/sim2_stability.toml", **{"simulation.duration": 8.0, "mpc.scheme": "standard"})
    assert int(ism.final.failed_step) == -1
    eta = float(lip.eta(cfg.robot.com_height))
    D = float(np.max(np.abs(np.asarray(ism.steps.zmp_velocity))))  # bound on the ZMP velocity over the run
    assert np.all(_offset(ism) <= D / eta + 1e-6), (_offset(ism).max(0), D / eta)
    # the standard MPC keeps its ZMP feasible but the CoM runs away: the offset grows without bound
    off = _offset(std)[:, 1]
    K = off.shape[0]
    halves = [np.nanmax(off[: K // 2]), np.nanmax(off[K // 2:])]
    assert halves[1] > 10 * D / eta and halves[1] > 5 * halves[0], halves


def test_sim1_both_schemes_bounded():
    """Sim 1 (T_c = 1.5 s): both gaits are stable."""
    cfg, ism = _run("configs/sim1_stability.toml", long=True, **{"simulation.duration": 5.0})
    _, std = _run("configs/sim1_stability.toml", long=True, **{"simulation.duration": 5.0, "mpc.scheme": "standard"})
    assert int(ism.final.failed_step) == -1 and int(std.final.failed_step) == -1
    assert _offset(std).max() < 0.2 and _offset(ism).max() < 0.2


@pytest.mark.parametrize("path,fails,survives", [
    ("configs/sim3_tails.toml", "truncated", "periodic"),  # Sim 3, Fig. 5.11
    ("configs/sim4_tails.toml", "periodic", "anticipative"),  # Sim 4, Fig. 5.12
])
def test_tails_sim3_and_sim4(path, fails, survives):
    _, bad = _run(path, **{"mpc.tail": fails, "simulation.duration": 4.0})
    _, good = _run(path, **{"mpc.tail": survives, "simulation.duration": 4.0})
    assert int(bad.final.failed_step) >= 0, f"{fails} should lose feasibility"
    assert int(good.final.failed_step) == -1, f"{survives} should stay feasible"
    # after the failure the instance is frozen and finite, and its QPs are skipped
    k = int(bad.final.failed_step)
    com = np.asarray(bad.steps.com)
    assert np.all(np.isfinite(com))
    np.testing.assert_array_equal(com[k + 1:], np.broadcast_to(com[k + 1], com[k + 1:].shape))
    assert np.all(np.asarray(bad.steps.status)[k + 1:] == Status.SKIPPED)
    assert np.all(np.asarray(bad.steps.failed)[k:])


def test_zmp_stays_in_its_box_and_outputs_are_consistent():
    # 4 s: the program of test_tails_sim3_and_sim4's Sim 4 anticipative run (the same static config), compiled once
    cfg, traj = _run("configs/sim3_tails.toml", **{"mpc.tail": "anticipative", "simulation.duration": 4.0})
    s = ismpc.to_numpy(traj)
    rel = s["zmp"] - s["box_center"]
    c, sn = np.cos(s["box_angle"]), np.sin(s["box_angle"])
    local = np.stack([c * rel[:, 0] + sn * rel[:, 1], -sn * rel[:, 0] + c * rel[:, 1]], -1)
    assert np.all(np.abs(local) <= s["box_half"] + 2e-4)  # to the solver's tolerance (eps 1e-4)
    # the LIP state follows the exact model (5.7) with the applied inputs
    eta = float(lip.eta(cfg.robot.com_height))
    state = np.stack([s["com"][10, :2], s["com_velocity"][10], s["zmp"][10]], -1)
    nxt = [np.asarray(lip.step(state[a], s["zmp_velocity"][10, a], eta, cfg.mpc.period)) for a in range(2)]
    np.testing.assert_allclose([n[0] for n in nxt], s["com"][11, :2], atol=1e-9)
    assert np.all(s["com"][:, 2] == pytest.approx(cfg.robot.com_height))
    assert np.all(s["status"] == Status.SOLVED)


def test_vmap_over_instances_equals_separate_runs_and_does_not_recompile():
    base = config.override(config.preset("nao"), {"simulation.duration": 1.5, "reference.times": [0.0, 1.0],
                                                   "reference.vx": [0.1, 0.1], "reference.vy": [0.0, 0.0],
                                                   "reference.omega": [0.0, 0.0]})
    variants = [
        {},
        {"reference.vx": [0.05, 0.15], "reference.omega": [0.0, 0.2]},
        {"robot.com_height": 0.26, "reference.vy": [0.03, 0.0]},
        {"simulation.initial_com": [0.005, -0.004], "gait.single_support_fraction": 0.7},
    ]
    cfgs = [config.override(base, v) for v in variants]
    batch = config.stack(cfgs)
    trajs = jax.jit(jax.vmap(ismpc.simulate))(batch)
    for i, c in enumerate(cfgs):
        one = SIMULATE(c)
        np.testing.assert_allclose(trajs.steps.com[i], one.steps.com, atol=2e-5)
        np.testing.assert_allclose(trajs.steps.zmp[i], one.steps.zmp, atol=2e-5)
        assert int(trajs.final.failed_step[i]) == int(one.final.failed_step) == -1
    before = SIMULATE._cache_size()
    SIMULATE(config.override(base, {"robot.com_height": 0.3}))
    assert SIMULATE._cache_size() == before


@pytest.mark.parametrize("text,match", [
    ('extends = "nao"\n[reference]\ntimes = []\nvx = []\nvy = []\nomega = []', r"reference.times = \[\]: must have at least 1 entry"),
    ('extends = "nao"\n[gait]\ntiming = "fixed"\nstep_duration = 0.005', r"gait.step_duration = 0.005: must be >= mpc.sampling_time"),
    ('extends = "nao"\n[mpc]\nmax_footsteps = 4', r"mpc.max_footsteps = 4: too small"),
    ('extends = "nao"\n[simulation]\ninitial_com = [nan, 0.0]', r"simulation.initial_com = \[nan, +0.\]: entries must be finite$"),
])
def test_bad_input_is_rejected_before_tracing(text, match):
    with pytest.raises(ConfigError, match=match):
        ismpc.validate(config.loads(text))


def test_given_sequence_needs_the_two_initial_feet():
    cfg = config.loads('extends = "nao"\n[footsteps]\nmode = "given"\nx = [0.0]\ny = [0.05]')
    with pytest.raises(ConfigError, match="needs at least the two initial feet"):
        ismpc.validate(cfg)


def test_standard_mpc_jerk_map_matches_the_model():
    """jerk_i = η²(ẋ_c^{k+i} − ẋ_z^{k+i}) computed by stepping (5.7) equals J u + η² e2ᵀAⁱ s."""
    eta, delta, C = lip.eta(0.78), 0.01, 30
    rng = np.random.default_rng(0)
    u = rng.normal(size=C) * 0.2
    s0 = jnp.array([0.01, 0.05, -0.02])
    J = standard.jerk_map(eta, delta, C)
    Phi = standard.velocity_map(eta, delta, C)
    state, jerk = s0, []
    for i in range(C):
        jerk.append(eta**2 * (state[1] - u[i]))
        state = lip.step(state, u[i], eta, delta)
    np.testing.assert_allclose(J @ u + eta**2 * Phi @ s0, np.array(jerk), atol=1e-9)


# ---------------------------------------------------------------------------------------------
# the scheme seam, the one scan, finite outputs of bad instances
# ---------------------------------------------------------------------------------------------
from ismpc_jax import disturbances, schemes  # noqa: E402
from ismpc_jax._pytree import replace  # noqa: E402
from ismpc_jax.schemes.ismpc import IsMpc  # noqa: E402


def _short(seconds=0.3, **changes):
    return config.override(config.preset("nao"), {"simulation.duration": seconds, **changes})


def test_an_unknown_scheme_is_a_clear_error_listing_the_registered_ones():
    with pytest.raises(ValueError, match=r"scheme = 'nope': not registered; registered schemes: .*ismpc, ismpc3d, placement, standard, two_mass"):
        ismpc.rollout(_short(), options=ismpc.StepOptions(scheme="nope"))
    with pytest.raises(ValueError, match="solve = 'fast'"):
        ismpc.StepOptions(solve="fast")
    with pytest.raises(ValueError, match="slack_penalty = 0.0: solve = 'relaxed' needs slack_penalty > 0"):
        ismpc.StepOptions(solve="relaxed")


class _OffsetIsMpc(IsMpc):
    """IS-MPC whose ZMP box is offset by a fixed vector (as the two-mass scheme of Ch. 9 will offset it)."""

    name = "test_offset_ismpc"
    offset = (0.0, 0.004)

    def zmp_box(self, cfg, model, state, tl):
        box = super().zmp_box(cfg, model, state, tl)
        return replace(box, offset=box.offset + jnp.asarray(self.offset, box.offset.dtype))


def test_a_scheme_registered_from_a_test_runs_in_the_loop():
    scheme = schemes.register(_OffsetIsMpc(), replace=True)
    assert scheme.name in schemes.names()
    with pytest.raises(ValueError, match="already registered"):
        schemes.register(_OffsetIsMpc())
    # 1.5 s: the nao preset's static config of test_vmap_over_instances' single runs, so that `base` is SIMULATE's
    # program of that test (compiled once in this file; only the registered scheme's loop compiles here)
    cfg = _short(1.5)
    moved = jax.jit(lambda c: ismpc.simulate(c, options=ismpc.StepOptions(scheme=scheme.name)))(cfg).steps
    base = SIMULATE(cfg).steps
    assert np.all(np.asarray(moved.status) == Status.SOLVED)
    # the ZMP keeps to the offset box (to the solver's tolerance), and the offset changed the gait
    shifted = replace(moved, box_center=moved.box_center + jnp.asarray(_OffsetIsMpc.offset))
    assert float(jax.vmap(_margin)(shifted)[1:].min()) >= -2e-4
    assert float(jnp.max(jnp.abs(moved.zmp[:, 1] - base.zmp[:, 1]))) > 1e-3


def _margin(out):
    rel = out.zmp - out.box_center
    c, s = jnp.cos(out.box_angle), jnp.sin(out.box_angle)
    local = jnp.stack([c * rel[0] + s * rel[1], -s * rel[0] + c * rel[1]])
    return jnp.min(out.box_half - jnp.abs(local))


def test_rollout_reduction_equals_the_full_trajectory_under_jit_and_vmap():
    cfgs = [_short(0.4), _short(0.4, **{"robot.com_height": 0.27})]
    batch = config.stack(cfgs)
    scenario = disturbances.Scenario(disturbances.Constant(jnp.array([0.05, -0.02])))

    def reduce(carry, state, out, detail):
        margin, iters = carry
        assert detail.next.step.shape == () and detail.solution.x.ndim == 1
        return (jnp.minimum(margin, _margin(out)), iters + out.iterations), None

    def reduced(c):
        r = ismpc.rollout(c, scenario, reduce=reduce, init=(jnp.asarray(jnp.inf), jnp.asarray(0, jnp.int32)))
        assert r.records is None
        return r.carry, r.final

    (margin, iters), final = jax.jit(jax.vmap(reduced))(batch)
    full = jax.jit(jax.vmap(lambda c: ismpc.simulate(c, scenario)))(batch)
    np.testing.assert_array_equal(iters, np.asarray(full.steps.iterations).sum(axis=1))
    np.testing.assert_array_equal(margin, jax.vmap(jax.vmap(_margin))(full.steps).min(axis=1))
    np.testing.assert_array_equal(final.lip, full.final.lip)
    # simulate is the rollout without a reduction (one instance: batched products round differently)
    one = jax.jit(lambda c: ismpc.rollout(c, scenario).records)(cfgs[1])
    np.testing.assert_allclose(one.zmp, full.steps.zmp[1], atol=1e-12)


BAD = [  # (section, field, value at one entry): each kind of bad instance
    ("simulation", "initial_com", np.nan), ("simulation", "initial_com", np.inf),
    ("simulation", "initial_com_velocity", -np.inf), ("simulation", "initial_zmp", np.nan),
    ("robot", "com_height", -0.26), ("robot", "com_height", np.nan), ("robot", "com_height", 0.0),
    ("robot", "zmp_box_x", np.nan), ("robot", "zmp_box_y", np.inf), ("robot", "zmp_box_y", -0.02),
]


def _spoil(batch, i, section, name, value):
    sec = getattr(batch, section)
    arr = jnp.asarray(getattr(sec, name))
    arr = arr.at[(i, 0) if arr.ndim == 2 else i].set(value)
    return replace(batch, **{section: replace(sec, **{name: arr})})


@pytest.mark.parametrize("dtype", [jnp.float32, jnp.float64])
def test_bad_instances_fail_at_step_0_with_finite_outputs_and_leave_their_batch_mates_bitwise_unchanged(dtype):
    cfg = _short(0.1)
    n = len(BAD) + 1
    good = config.stack([cfg] * n)
    bad = good
    for i, (section, name, value) in enumerate(BAD, start=1):
        bad = _spoil(bad, i, section, name, value)
    run = jax.jit(jax.vmap(lambda c: ismpc.simulate(c, dtype=dtype)))
    ref, traj = run(good), run(bad)
    assert traj.steps.zmp.dtype == dtype
    for leaf in jax.tree.leaves(traj):
        if jnp.issubdtype(leaf.dtype, jnp.inexact):
            assert np.all(np.isfinite(np.asarray(leaf)))
    np.testing.assert_array_equal(np.asarray(traj.final.failed_step), [-1] + [0] * len(BAD))
    status = np.asarray(traj.steps.status)
    assert np.all(np.isin(status[1:, 0], [Status.NON_FINITE, Status.INVALID_INPUT])), status[:, 0]
    assert np.all(status[1:, 1:] == Status.SKIPPED)
    assert np.all(np.asarray(traj.steps.primal_residual)[1:, 1:] == ismpc.FILL["primal_residual"])
    for a, b in zip(jax.tree.leaves(jax.tree.map(lambda x: x[0], traj)), jax.tree.leaves(jax.tree.map(lambda x: x[0], ref))):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))


@pytest.mark.parametrize("scheme_changes", [{}, {"footstep_placement.automatic": True}], ids=["ismpc", "placement"])
def test_every_product_of_a_batched_closed_loop_runs_at_full_precision(scheme_changes):
    """mpc_step runs its products at "highest" (on a GPU, float32 at default precision is TF32-class and ADMM
    stalls: every QP of an MJX walk failed at its first step on an H200). Under vmap, parts of the step are traced
    late (the scan body is batched after mpc_step returned); none of them may fall back to default precision."""
    cfg = _short(**scheme_changes)
    cfgs = jax.tree.map(lambda x: jnp.stack([jnp.asarray(x)] * 2), cfg)
    with jax.default_matmul_precision("default"):
        closed = jax.make_jaxpr(jax.vmap(lambda c: ismpc.rollout(c, steps=2).final.lip))(cfgs)
    # the loop only (prepare and the initial state run once, outside it)
    precisions = [p for eqn in closed.jaxpr.eqns if eqn.primitive.name == "scan"
                  for sub in jax.extend.core.jaxprs_in_params(eqn.params) for p in dot_precisions(sub)]
    highest = (jax.lax.Precision.HIGHEST, jax.lax.Precision.HIGHEST)
    assert len(precisions) > 10
    assert all(p == highest for p in precisions), sorted({str(p) for p in precisions})
