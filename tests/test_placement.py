"""Automatic footstep placement (Ch. 6): the QP's structure, kinematics, convergence to candidates, walk-to."""

from types import SimpleNamespace

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from ismpc_jax import config, footsteps, ismpc, placement
from ismpc_jax.timeline import timeline, wrap_angle

SIMULATE = jax.jit(ismpc.simulate, static_argnames=("steps",))
STEP = jax.jit(lambda c, m, s: ismpc.mpc_step(c, m, s)[0])
# the run length (static: one compile of SIMULATE per length and scheme) of the NAO walks with automatic placement,
# shared by the tests below so that they share that compile
AFP_DURATION = 4.0


@jax.jit
def _placement_qp(cfg, model, state):
    plan = footsteps.plan(cfg, state.gait, state.time)
    tl = timeline(plan, state.time, cfg.mpc.sampling_time, cfg.mpc.preview_samples)
    return ismpc.build_placement_qp(cfg, model, state, plan, tl).op


def _nao_afp(**changes):
    base = {"footstep_placement.automatic": True, "simulation.duration": 3.0, "reference.times": [0.0, 1.0],
            "reference.vx": [0.1, 0.1], "reference.vy": [0.0, 0.0], "reference.omega": [0.0, 0.0]}
    base.update(changes)
    return config.override(config.preset("nao"), base)


def _supports(traj):
    """The supports actually used, in order (the footsteps the MPC chose), and their sides."""
    sup, side = np.asarray(traj.steps.support), np.asarray(traj.steps.support_side)
    keep = np.concatenate([[True], np.any(np.abs(np.diff(sup, axis=0)) > 1e-9, axis=1)])
    return sup[keep], side[keep]


@pytest.mark.parametrize("orientations", [False, True])
def test_bordered_operator_is_consistent_with_its_dense_form(orientations):
    """matvec/rmatvec/pmatvec equal the dense matrices; the Schur-complement KKT solve inverts K."""
    cfg = config.cast(_nao_afp(**{"footstep_placement.orientations": orientations}))
    model = ismpc.prepare(cfg)
    state = ismpc.initial_state(cfg)
    for _ in range(80):
        state = STEP(cfg, model, state)
    op = _placement_qp(cfg, model, state)
    n, m = op.D.shape[0], op.E.shape[0]
    rng = np.random.default_rng(0)
    x, y = rng.normal(size=n), rng.normal(size=m)
    # the operator's products in one compiled program (called eagerly, each operation compiles on its own)
    (P, A), Ax, ATy, Px, Kx = jax.jit(lambda op, x, y: (op.dense(), op.matvec(x), op.rmatvec(y), op.pmatvec(x),
                                                        op.kkt_solve(x)))(op, x, y)
    P, A = np.asarray(P), np.asarray(A)
    D, E, c = np.asarray(op.D), np.asarray(op.E), float(op.c)
    As, Ps = E[:, None] * A * D[None, :], c * D[:, None] * P * D[None, :]
    np.testing.assert_allclose(Ax, As @ x, atol=1e-10)
    np.testing.assert_allclose(ATy, As.T @ y, atol=1e-10)
    np.testing.assert_allclose(Px, Ps @ x, atol=1e-10)
    K = Ps + op.sigma * np.eye(len(x)) + As.T @ (np.asarray(op.rho)[:, None] * As)
    np.testing.assert_allclose(K @ np.asarray(Kx), x, atol=1e-8)
    # the base (ZMP) part keeps the shared eigenbasis: V does not depend on the instance or the step
    V1 = op.base.V
    state = STEP(cfg, model, state)
    np.testing.assert_array_equal(_placement_qp(cfg, model, state).base.V, V1)


def test_chosen_footsteps_satisfy_the_kinematic_constraint():
    cfg = _nao_afp(**{"simulation.duration": AFP_DURATION, "reference.vx": [0.15, 0.15], "reference.omega": [0.0, 0.3]})
    traj = SIMULATE(cfg)
    assert int(traj.final.failed_step) == -1
    sup, side = _supports(traj)
    g = cfg.gait
    box, ell = np.array([g.kinematic_box_x, g.kinematic_box_y]), g.coronal_distance
    checked = 0
    for j in range(2, len(sup)):  # from the second real footstep on; 0 is the initial midpoint
        prev, cur = sup[j - 1], sup[j]
        c, s = np.cos(prev[2]), np.sin(prev[2])
        local = np.array([[c, s], [-s, c]]) @ (cur[:2] - prev[:2])
        assert np.all(np.abs(local - np.array([0.0, side[j] * ell])) <= box / 2 + 2e-4), (j, local)
        assert abs(wrap_angle(cur[2] - prev[2])) <= g.max_step_rotation + 1e-6
        checked += 1
    assert checked >= 5


def test_without_disturbance_footsteps_converge_to_the_candidates_as_beta_grows():
    """The deviation from the candidates is set by β: a hundred times β, about a hundredth of the deviation."""
    deviations = []
    fixed = SIMULATE(_nao_afp(**{"footstep_placement.automatic": False, "simulation.duration": AFP_DURATION}))
    for beta in (1e4, 1e6):
        traj = SIMULATE(_nao_afp(**{"footstep_placement.weight": beta, "simulation.duration": AFP_DURATION}))
        assert int(traj.final.failed_step) == -1
        a, _ = _supports(traj)
        b, _ = _supports(fixed)
        n = min(len(a), len(b))
        deviations.append(np.max(np.abs(a[:n, :2] - b[:n, :2])))
    assert deviations[1] < deviations[0] / 20, deviations
    assert deviations[1] < 1e-3


@pytest.fixture(scope="module")
def walkto():
    """Fig. 6.6's walk-to (configs/nao_walkto.toml) over its goal time: (config, trajectory), one compile of
    SIMULATE shared by the two tests below (a run of another length would compile anew: the length is static)."""
    cfg = config.load("configs/nao_walkto.toml")
    cfg = config.override(cfg, {"simulation.duration": cfg.footstep_placement.goal_time})
    return cfg, SIMULATE(cfg)


def test_orientation_variant_respects_theta_max_and_its_linearized_kinematics(walkto):
    cfg, traj = walkto
    assert int(traj.final.failed_step) == -1
    # its first 4 s (the closed loop is causal: the steps of a 4 s run)
    k = ismpc.steps_in(config.override(cfg, {"simulation.duration": 4.0}))
    sup, side = _supports(SimpleNamespace(steps=jax.tree.map(lambda x: x[:k], traj.steps)))
    fp, g = cfg.footstep_placement, cfg.gait
    for j in range(2, len(sup)):
        assert abs(wrap_angle(sup[j, 2] - sup[j - 1, 2])) <= g.max_step_rotation + 1e-4
    # the robot turns toward the goal: the orientation grows step by step
    assert sup[-1, 2] > 2 * g.max_step_rotation


def test_nao_walks_to_the_goal_within_the_configured_time(walkto):
    """Fig. 6.6: with orientations as variables and the goal cost, NAO reaches the goal region in time."""
    cfg, traj = walkto
    fp = cfg.footstep_placement
    assert int(traj.final.failed_step) == -1
    com = np.asarray(traj.steps.com)[:, :2]
    dist = np.hypot(*(com - np.asarray(fp.goal[:2])).T)
    reached = np.flatnonzero(dist < fp.goal_tolerance)
    assert reached.size, dist.min()
    assert np.asarray(traj.steps.time)[reached[0]] <= fp.goal_time
    final_theta = np.asarray(traj.steps.support)[-1, 2]
    assert abs(wrap_angle(final_theta - fp.goal[2])) < 0.05


def test_afp_vmaps_over_differently_parameterized_instances():
    base = _nao_afp(**{"simulation.duration": AFP_DURATION})
    cfgs = [base, config.override(base, {"footstep_placement.weight": 1e5, "reference.vx": [0.05, 0.12]}),
            config.override(base, {"robot.com_height": 0.26, "gait.coronal_distance": 0.11})]
    # the batch runs 1.5 s; each instance alone the shared AFP_DURATION (SIMULATE compiled once), its first 1.5 s
    short = [config.override(c, {"simulation.duration": 1.5}) for c in cfgs]
    trajs = jax.jit(jax.vmap(ismpc.simulate))(config.stack(short))
    K = trajs.steps.com.shape[1]
    for i, c in enumerate(cfgs):
        one = SIMULATE(c)
        np.testing.assert_allclose(trajs.steps.support[i], one.steps.support[:K], atol=2e-5)
        np.testing.assert_allclose(trajs.steps.com[i], one.steps.com[:K], atol=2e-5)
    assert np.all(np.asarray(trajs.final.failed_step) == -1)


def test_footstep_weights_follow_5_12():
    """W puts (1 − s) on the support point of sample i and s on the next one."""
    cfg = config.cast(_nao_afp())
    C, M = cfg.mpc.control_samples, cfg.footstep_placement.max_moving

    @jax.jit  # one compile (called eagerly, the planner's and the timeline's operations compile one by one)
    def weights(cfg):
        state = footsteps.initial_gait_state(cfg)
        plan = footsteps.plan(cfg, state, jnp.asarray(0.0))
        state = footsteps.advance(state, plan, jnp.asarray(0.5))
        plan = footsteps.plan(cfg, state, jnp.asarray(0.5))
        tl = timeline(plan, 0.5, cfg.mpc.sampling_time, cfg.mpc.preview_samples)
        return placement.footstep_weights(tl, C, M), plan.pose, tl.center

    (W, w0), pose, center = weights(cfg)
    centre = np.asarray(w0)[:, None] * np.asarray(pose[0, :2]) + np.asarray(W) @ np.asarray(pose[1:M + 1, :2])
    np.testing.assert_allclose(centre, np.asarray(center[1:C + 1]), atol=1e-6)


# ---------------------------------------------------------------------------------------------
# reactive stepping: impulsive pushes (configs/afp_push_recovery.toml, shortened to 1 s after the push)
# ---------------------------------------------------------------------------------------------

PUSH_TIME = 1.2  # start of a single support on the left foot (the right foot swings)
# (angle [rad], Δv [m/s]): none, forward, backward, left (toward the support foot), right (outward), hard backward
PUSHES = [(0.0, 0.0), (0.0, 0.13), (np.pi, 0.13), (np.pi / 2, 0.13), (-np.pi / 2, 0.08), (np.pi, 0.2)]


@pytest.fixture(scope="module")
def pushed():
    """Both schemes under the same vmapped batch of pushes: {scheme: (failed_step (B,), next_footstep (B, K, 3))}."""
    from ismpc_jax import disturbances

    afp = config.override(config.load("configs/afp_push_recovery.toml"), {"simulation.duration": 2.2})
    fixed = config.override(afp, {"footstep_placement.automatic": False})
    angles, dv = (jnp.asarray(v) for v in zip(*PUSHES))

    def run(cfg, angle, velocity):
        push = disturbances.Push(jnp.asarray(PUSH_TIME, angle.dtype), angle, velocity)
        traj = ismpc.simulate(cfg, disturbances.Scenario(push, seen="none"))
        return traj.final.failed_step, traj.steps.next_footstep, traj.steps.support_side

    batch = jax.jit(lambda a, v: {name: jax.vmap(run, in_axes=(None, 0, 0))(c, a, v)
                                  for name, c in (("fixed", fixed), ("afp", afp))})
    out = jax.device_get(batch(angles, dv))
    return out, int(round(PUSH_TIME / afp.mpc.period))


def test_a_push_that_fixed_footsteps_cannot_survive_automatic_placement_does_with_margin(pushed):
    out, _ = pushed
    fixed_failed, afp_failed = out["fixed"][0], out["afp"][0]
    assert fixed_failed[0] == -1 and afp_failed[0] == -1  # both walk without a push
    # forward and backward pushes of 0.13 m/s: fixed footsteps lose feasibility, AFP steps out of them
    for i in (1, 2):
        assert fixed_failed[i] >= 0 and afp_failed[i] == -1, (PUSHES[i], fixed_failed[i], afp_failed[i])
    # margin: AFP survives a backward push 1.5 times the one that fixed footsteps already fail
    assert PUSHES[5][1] >= 1.5 * PUSHES[2][1] and afp_failed[5] == -1


def test_under_a_push_the_next_footstep_moves_along_it(pushed):
    """The footstep chosen right after the push moves in the push direction (it restores feasibility): forward,
    backward, inward within the kinematic box, and outward for a push away from the support foot."""
    out, k = pushed
    _, nxt, side = out["afp"]
    assert side[0, k] == 1 and side[0, k + 1] == 1  # single support on the left foot: the right foot swings
    for i in range(1, 5):
        angle = PUSHES[i][0]
        shift = nxt[i, k + 1, :2] - nxt[0, k + 1, :2]  # against the unpushed walk at the same time
        along = shift @ np.array([np.cos(angle), np.sin(angle)])
        across = shift @ np.array([-np.sin(angle), np.cos(angle)])
        assert along > 5e-3 and abs(across) < 1e-3, (PUSHES[i], shift)
        # and the choice holds until touchdown
        np.testing.assert_allclose(nxt[i, k + 10, :2], nxt[i, k + 1, :2], atol=1e-3)
