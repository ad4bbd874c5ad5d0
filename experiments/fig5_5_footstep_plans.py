"""Fig. 5.5: footstep plans of the generator of Sect. 5.1 for a circular walk, an L-walk and a diagonal walk.

HRP-4 parameters (configs/fig5_5_{circle,lwalk,diagonal}.toml extend the "hrp4" preset). The plan is
replayed over the run without the MPC (the footsteps do not depend on the CoM state): at every
MPC instant t_k the generator plans the footsteps over T_p, and ``footsteps.advance`` moves to the
next support when its double support ends. The walked footsteps are the successive supports; the
black path is the template model (5.2) integrated under the reference velocities from the
midpoint of the initial feet, starting when the first step starts.

Checks (exit 1 if any fails): every footstep of *every* plan (all of the preview horizon, at every
t_k) and every walked footstep satisfies the kinematic constraint (5.3) relative to its predecessor
and |Δθ| ≤ θ_max, to 1e-6 m / 1e-6 rad. (The first footstep after the initial double support is the
initial foot itself: its rows are dropped by the generator, and it is checked against the other
initial foot only in the walked sequence.) Those constraints are what the footstep QP enforces;
the plan must also follow the template path: every walked footstep after the two initial feet lies
at the pose of the template model (5.2) at the instant it becomes the support, shifted by ±ℓ/2 along
the template's lateral axis, with the template's heading, to 1e-5 m / 1e-5 rad. The template is
integrated here independently of the package (RK4 in NumPy, 1 ms steps, from the midpoint of the
initial feet when the first step starts). This holds while neither (5.3) nor θ_max binds, as in
these three walks (the excess over the constraints is reported). Also reported: the distance of the
footsteps to the template path (ℓ/2 when the path runs along the heading; ℓ/2 · cos 15.7° on the
diagonal walk, whose heading stays 0).

Run: ``python experiments/fig5_5_footstep_plans.py [--dtype float64] [--out results]``.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _common  # noqa: E402

NAME = "fig5_5_footstep_plans"
RUNS = {"circle": "fig5_5_circle", "lwalk": "fig5_5_lwalk", "diagonal": "fig5_5_diagonal"}
TITLES = {"circle": "circular walk", "lwalk": "L-walk", "diagonal": "diagonal walk"}
TOL = 1e-6
TEMPLATE_TOL = 1e-5  # [m], [rad]: RK4's error over 26 s at 1 ms is far below; the footstep sampling is exact on δ
RK4_STEP = 1e-3  # [s]


def replay(cfg):
    """Plan/advance over the run. Returns a dict of per-step arrays (supports, plan checks)."""
    import jax
    import jax.numpy as jnp

    from ismpc_jax import config, footsteps, ismpc

    def fn(c):
        m, g = c.mpc, c.gait
        K = ismpc.steps_in(c)
        F = m.max_footsteps
        box = jnp.stack([g.kinematic_box_x, g.kinematic_box_y])
        ell = g.coronal_distance

        def body(gait, k):
            t = k * m.period
            plan = footsteps.plan(c, gait, t)
            prev, cur = plan.pose[:-1], plan.pose[1:]
            th = prev[:, 2]
            d = cur[:, :2] - prev[:, :2]
            local = jnp.stack([jnp.cos(th) * d[:, 0] + jnp.sin(th) * d[:, 1],
                               -jnp.sin(th) * d[:, 0] + jnp.cos(th) * d[:, 1]], -1)
            centre = jnp.stack([jnp.zeros(F - 1), plan.side[1:] * ell], -1)
            excess = jnp.maximum(jnp.abs(local - centre) - box / 2, 0.0).max(-1)
            turn = jnp.maximum(jnp.abs(cur[:, 2] - prev[:, 2]) - g.max_step_rotation, 0.0)
            j = jnp.arange(1, F)
            checked = (j < plan.count) & ~((j == 1) & (gait.support_side == 0))
            out = (gait.support, gait.support_side, jnp.max(jnp.where(checked, excess, 0.0)),
                   jnp.max(jnp.where(checked, turn, 0.0)), jnp.sum(checked))
            return footsteps.advance(gait, plan, t + m.period), out

        gait0 = footsteps.initial_gait_state(c)
        _, (support, side, excess, turn, n_checked) = jax.lax.scan(body, gait0, jnp.arange(K))
        return dict(support=support, support_side=side, plan_excess=excess, plan_turn_excess=turn,
                    plan_checked=n_checked, first_foot=gait0.first_foot, first_side=gait0.first_side,
                    swing_origin=gait0.swing_origin)

    return jax.device_get(jax.jit(fn)(config.cast(cfg)))


def walked(rep):
    """The walked footsteps (N, 3) and sides (N,): the two initial feet, then each new support."""
    import numpy as np

    poses = [np.asarray(rep["swing_origin"]), np.asarray(rep["first_foot"])]
    sides = [-float(rep["first_side"]), float(rep["first_side"])]
    sup, side = np.asarray(rep["support"]), np.asarray(rep["support_side"])
    new = np.concatenate([[True], np.any(np.abs(np.diff(sup, axis=0)) > 1e-9, axis=1) | (np.diff(side) != 0)])
    for k in np.nonzero(new & (side != 0))[0]:
        if len(poses) == 2 and np.allclose(sup[k], poses[1]) and side[k] == sides[1]:
            continue  # the first support is the initial foot
        poses.append(sup[k])
        sides.append(float(side[k]))
    return np.asarray(poses), np.asarray(sides)


def check_sequence(poses, sides, cfg):
    """Largest violations (m, rad) of (5.3) and of |Δθ| ≤ θ_max along a footstep sequence."""
    import numpy as np

    g = cfg.gait
    box = np.array([g.kinematic_box_x, g.kinematic_box_y], float)
    worst_pos, worst_rot = 0.0, 0.0
    for j in range(1, len(poses)):
        th = poses[j - 1, 2]
        R = np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])
        local = R.T @ (poses[j, :2] - poses[j - 1, :2])
        centre = np.array([0.0, sides[j] * float(g.coronal_distance)])
        worst_pos = max(worst_pos, float(np.max(np.abs(local - centre) - box / 2)), 0.0)
        worst_rot = max(worst_rot, abs(poses[j, 2] - poses[j - 1, 2]) - float(g.max_step_rotation), 0.0)
    return worst_pos, worst_rot


def first_step_start(cfg) -> float:
    """When the first step starts [s]: after the initial double support (or one step duration if there is none)."""
    g = cfg.gait
    return float(g.initial_double_support) or (float(g.step_duration) if g.timing == "fixed" else float(g.cruise_step_duration))


def template_path(cfg, n: int = 600):
    """Template model (5.2) from the midpoint of the initial feet, from the first step's start to the end."""
    import jax.numpy as jnp
    import numpy as np

    from ismpc_jax import footsteps

    ref = cfg.reference
    t0 = first_step_start(cfg)
    com = np.asarray(cfg.simulation.initial_com, float)
    tau = jnp.linspace(t0, cfg.simulation.duration, n)
    path = footsteps.integrate_template(jnp.array([com[0], com[1], 0.0]), jnp.asarray(t0), jnp.asarray(ref.times),
                                        jnp.asarray(ref.vx), jnp.asarray(ref.vy), jnp.asarray(ref.omega), tau)
    return np.asarray(path)


def template_rk4(cfg, times):
    """Template model (5.2) integrated by RK4 in NumPy (independent of ``footsteps.integrate_template``).

    Starts from the midpoint of the initial feet at the first step's start, heading 0, under the
    piecewise-constant reference velocities. Returns poses (len(times), 3) at the given times ≥ start.
    """
    import numpy as np

    ref = cfg.reference
    t0 = first_step_start(cfg)
    knots, v = np.asarray(ref.times, float), np.stack([np.asarray(ref.vx), np.asarray(ref.vy), np.asarray(ref.omega)], -1)

    def f(q, vel):
        c, s = np.cos(q[2]), np.sin(q[2])
        return np.array([c * vel[0] - s * vel[1], s * vel[0] + c * vel[1], vel[2]])  # (5.2)

    times = np.asarray(times, float)
    # integrate piece by piece between the schedule's knots and the requested times: constant v on each
    marks = np.unique(np.concatenate([[t0], knots[knots > t0], times]))
    q = np.array([*np.asarray(cfg.simulation.initial_com, float)[:2], 0.0])
    poses = {t0: q.copy()}
    for lo, hi in zip(marks[:-1], marks[1:]):
        vel = v[np.searchsorted(knots, (lo + hi) / 2, side="right") - 1]
        n = int(np.ceil((hi - lo) / RK4_STEP))
        h = (hi - lo) / n
        for _ in range(n):
            k1 = f(q, vel)
            k2 = f(q + h / 2 * k1, vel)
            k3 = f(q + h / 2 * k2, vel)
            k4 = f(q + h * k3, vel)
            q = q + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        poses[hi] = q.copy()
    return np.asarray([poses[t] for t in times])


def template_offsets(cfg, rep):
    """Per walked footstep after the initial feet: (along, lateral − side·ℓ/2, heading) error [m, m, rad] (N, 3)
    against the template pose (5.2) at the instant it becomes the support."""
    import numpy as np

    sup, side = np.asarray(rep["support"]), np.asarray(rep["support_side"])
    new = np.concatenate([[True], np.any(np.abs(np.diff(sup, axis=0)) > 1e-9, axis=1) | (np.diff(side) != 0)])
    ks = np.nonzero(new & (side != 0))[0]
    ks = ks[~(np.all(np.isclose(sup[ks], np.asarray(rep["first_foot"])), axis=1) & (side[ks] == float(rep["first_side"])))]
    pose = template_rk4(cfg, ks * cfg.mpc.period)
    d = sup[ks, :2] - pose[:, :2]
    c, s = np.cos(pose[:, 2]), np.sin(pose[:, 2])
    ell = float(cfg.gait.coronal_distance)
    return np.stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1] - side[ks] * ell / 2,
                     np.angle(np.exp(1j * (sup[ks, 2] - pose[:, 2])))], -1)


def distance_to_path(points, path):
    import numpy as np

    a, b = path[:-1, :2], path[1:, :2]
    ab = b - a
    L2 = np.maximum(np.sum(ab**2, axis=1), 1e-18)
    out = []
    for p in points[:, :2]:
        s = np.clip(np.sum((p - a) * ab, axis=1) / L2, 0.0, 1.0)
        out.append(np.min(np.linalg.norm(a + s[:, None] * ab - p, axis=1)))
    return np.asarray(out)


def main(argv=None) -> None:
    args = _common.parse_args(__doc__.splitlines()[0], "float64", argv)
    import numpy as np

    from ismpc_jax import plots

    out = _common.results_dir(args.out, NAME)
    fig, axes = plots.new_figure(3, 1, size=(9.0, 13.0))
    data, lines, failures = {}, [], []
    start = time.perf_counter()
    for row, (run, cfg_name) in enumerate(RUNS.items()):
        cfg = _common.load(cfg_name)
        _common.write_config(out / f"config_{run}.toml", cfg)
        if row == 0:
            _common.write_config(out / "config.toml", cfg)
        rep = replay(cfg)
        poses, sides = walked(rep)
        path = template_path(cfg)
        pos_ex, rot_ex = check_sequence(poses, sides, cfg)
        plan_pos, plan_rot = float(np.max(rep["plan_excess"])), float(np.max(rep["plan_turn_excess"]))
        dist = distance_to_path(poses[2:], path) if len(poses) > 2 else np.zeros(1)
        dtheta = np.abs(np.diff(poses[:, 2]))
        ok = max(pos_ex, plan_pos) <= TOL and max(rot_ex, plan_rot) <= TOL
        if not ok:
            failures.append(f"{run}: (5.3) excess {max(pos_ex, plan_pos):.2e} m, rotation excess {max(rot_ex, plan_rot):.2e} rad")
        off = np.abs(template_offsets(cfg, rep))
        worst = off.max(axis=0) if len(off) else np.full(3, np.inf)
        if not np.all(worst <= TEMPLATE_TOL):
            failures.append(f"{run}: footsteps off the template (5.2) ± ℓ/2 by up to {worst[0]:.2e} m along, "
                            f"{worst[1]:.2e} m across, {worst[2]:.2e} rad (tolerance {TEMPLATE_TOL:g})")
        lines.append(f"{TITLES[run]}: {len(poses)} footsteps walked in {cfg.simulation.duration:g} s, "
                     f"{int(np.sum(rep['plan_checked']))} planned footsteps checked over {len(rep['support'])} plans; "
                     f"largest excess over (5.3) {max(pos_ex, plan_pos):.1e} m, over θ_max {max(rot_ex, plan_rot):.1e} rad "
                     f"(max |Δθ| {dtheta.max():.3f} of θ_max {float(cfg.gait.max_step_rotation):.3f}); {len(off)} footsteps against the "
                     f"template pose (5.2) ± ℓ/2 when they become the support: largest error {worst[0]:.1e} m along, "
                     f"{worst[1]:.1e} m across, {worst[2]:.1e} rad (tolerance {TEMPLATE_TOL:g}); footstep distance to the "
                     f"template path {dist.min():.3f}-{dist.max():.3f} m (ℓ/2 = {float(cfg.gait.coronal_distance) / 2:.3f})")
        data[run] = dict(poses=poses, sides=sides, template=path, template_offsets=off, plan_excess=rep["plan_excess"],
                         plan_turn_excess=rep["plan_turn_excess"], distance_to_template=dist)
        plots.footstep_plan(poses, sides, cfg, template=path, ax=axes[row, 0],
                            title=f"{TITLES[run]}: v_x {np.asarray(cfg.reference.vx).tolist()}, "
                                  f"v_y {np.asarray(cfg.reference.vy).tolist()}, ω {np.round(np.asarray(cfg.reference.omega), 3).tolist()}")
    _common.savez(out / f"{NAME}.npz", data)
    plots.save(fig, out / f"{NAME}.png")
    elapsed = time.perf_counter() - start
    summary = (f"Fig. 5.5, footstep generation (Sect. 5.1) with HRP-4 parameters, {args.dtype}. " + " ".join(l + "." for l in lines)
               + f" Tolerance {TOL:g}. Wrote {out}/ in {elapsed:.1f} s.")
    _common.finish(not failures, summary, failures)


if __name__ == "__main__":
    main()
