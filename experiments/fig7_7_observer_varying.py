"""Fig. 7.7: an unknown slowly varying force F = 2 + 3.8 sin(0.45 π t) N on x and y; nominal vs observer-based IS-MPC.

Config: configs/nao_robust_observer_varying.toml (nao-robust; δ 0.05 s re-solved every 0.01 s; the
controller is told nothing; observer poles −20…−24 /s; ŵ in (7.3); no restriction; 10 s). The
thesis does not say when the force starts: ours fades in over 1 s from t = 1 s (docs/deviations.md).

Outcome checked at the thesis's force (exit 1 otherwise): nominal IS-MPC goes infeasible and the
observer-based one (ŵ in (7.3), as in the thesis) stays feasible for the whole run. At the LIP level
it does not: the observer-based run goes infeasible within a second of the onset, and so does the
run told the true w. The script prints NOT REPRODUCED with the measured reason:
* not the lean: a lean x_z − x_c of F/(m η²) = 43 mm at the peak force, beyond d/2 = 25 mm, is
  allowed (the CoM may leave the ZMP box). A run with the peak force constant, known, faded in
  over 4 s, walks the whole run with that lean (skipped with --quick);
* what fails is the rate of change of w. (7.3) takes w constant over the horizon; for a w that
  changes at rate ẇ the bounded solution (4.17) lies (w + ẇ/η)/η² from the unperturbed one, so the
  constant-w conjecture misses ẇ/η³ (about 7–8 mm at this force), and the observer's lag adds
  (w − ŵ)/η². The undisturbed gait's x_u keeps only about 4 mm from the region's bound (y). The
  script measures and prints that margin, the largest ẇ/η³, and per variant the largest miss
  |w + ẇ/η − w_used|/η² before its failure.
Extra information (not the thesis's setting): the same runs with the force scaled by k ∈ K
(vmapped), for four variants: "nominal" (compensation none), "observer" (the thesis), "observer_rate"
(ŵ + ŵ̇/η, the bounded solution for the observer's ramp exosystem) and "known" (the true w in (7.3)),
with ẇ/η³ per k. The figure shows nominal and observer at the largest k where the observer survives
and nominal does not, and the observer at k = 1.

Run: ``python experiments/fig7_7_observer_varying.py [--quick] [--out results]``. --quick: 3 s runs, no
scan and no lean run (the outcome at k = 1 is the same: every variant fails before 2 s).
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import fig7_common as common  # noqa: E402

NAME = "fig7_7_observer_varying"
SCALES = (0.1, 0.2, 0.25, 0.3, 0.4, 0.5, 0.75, 1.0)
QUICK_DURATION = 3.0  # [s] --quick: the k = 1 runs fail before 2 s
LEAN_RAMP = 4.0  # [s] fade-in of the constant peak force in the lean run: its ẇ/η³ is a quarter of the thesis force's
VARIANTS = {
    "nominal": {"robust.compensation": "none"},
    "observer": {},
    "observer_rate": {"robust.observer_rate": True},
    "known": {"robust.compensation": "known", "disturbance.seen": "true"},
}


def scaled_runs(cfg, scales):
    """Trajectories (leading axis: k) of cfg with its forces scaled by each k."""
    import jax
    import jax.numpy as jnp

    from ismpc_jax import config, disturbances, ismpc
    from ismpc_jax._pytree import replace

    c = config.cast(cfg)

    def one(k):
        d = replace(c.disturbance, force=k * c.disturbance.force, sinusoid_force=k * c.disturbance.sinusoid_force)
        return ismpc.simulate(c, disturbances.from_config(replace(c, disturbance=d)))

    traj = jax.jit(jax.vmap(one))(jnp.asarray(scales, c.robot.mass.dtype))
    return jax.device_get(traj)


def rate_term(d, period: float, eta: float):
    """ẇ/η³ [m] per step and axis (K, 2): what the constant-w conjecture of (7.3) misses in x_u."""
    import numpy as np

    return np.gradient(d["disturbance"], period, axis=0) / eta**3


def miss(d, period: float, eta: float):
    """|w + ẇ/η − w_used|/η² [m] per step and axis (K, 2): the distance from the x_u offset (7.3) assumed to the
    bounded solution's (4.17) for a w linear over the horizon."""
    import numpy as np

    return np.abs(d["disturbance"] / eta**2 + rate_term(d, period, eta) - d["compensation"] / eta**2)


def valid(d):
    """Steps up to and including the failure (all if none)."""
    k = int(d["failed_step"])
    return len(d["time"]) if k < 0 else k + 1


def margin(cfg, d):
    """Smallest distance [m] per axis (2,) of the run's x_u to the bounds of the region (7.9), over its valid steps."""
    import numpy as np

    lo, hi = common.region_along(cfg, d)
    n = valid(d)
    return np.min(np.minimum(d["unstable"] - lo, hi - d["unstable"])[:n], axis=0)


def main(argv=None) -> None:
    args = common.parse_args(__doc__.splitlines()[0], argv, quick="3 s runs, no scan over k, no lean run")
    import numpy as np

    from ismpc_jax import lip

    start = time.perf_counter()
    out = common.results_dir(args.out, NAME)
    short = {"simulation.duration": QUICK_DURATION} if args.quick else {}
    scales = () if args.quick else SCALES
    base = common.load("nao_robust_observer_varying", short)
    common.write_config(out / "config.toml", base)
    eta = float(lip.eta(base.robot.com_height, base.robot.gravity))
    T, half = base.mpc.period, np.array([base.robot.zmp_box_x, base.robot.zmp_box_y]) / 2

    # the thesis's setting, k = 1: each variant once, with its diagnosis
    thesis, lines = {}, []
    for run, changes in VARIANTS.items():
        cfg = common.load("nao_robust_observer_varying", changes | short)
        common.write_config(out / f"config_{run}.toml", cfg)
        d, seconds = common.run(cfg)
        n = valid(d)
        thesis[run] = d
        worst = miss(d, T, eta)[:n].max(axis=0)
        lines.append(f"  {run:13s} {common.failure_text(d)}; largest |w + ẇ/η − w_used|/η² before it: "
                     f"x {worst[0] * 1e3:.2f}, y {worst[1] * 1e3:.2f} mm ({seconds:.1f} s)")
    rate = np.abs(rate_term(thesis["known"], T, eta)).max(axis=0)
    # the thesis's force without our fade-in: its sinusoid alone changes w by up to 3.8 · 0.45π / m per second
    sine = np.max(np.abs(np.asarray(base.disturbance.sinusoid_force))) * base.disturbance.sinusoid_frequency / base.robot.mass

    # the gait's own margin: the same walk with no force
    calm_cfg = common.load("nao_robust_observer_varying", {"robust.compensation": "none", "disturbance.force": [0.0, 0.0],
                                                           "disturbance.sinusoid_force": [0.0, 0.0]} | short)
    common.write_config(out / "config_undisturbed.toml", calm_cfg)
    calm, _ = common.run(calm_cfg)
    calm_margin = margin(calm_cfg, calm)

    # a lean beyond d/2 is allowed: the peak force, constant, known, faded in slowly
    lean_text, runs = "  lean run skipped (--quick)", {}
    if not args.quick:
        peak = float(np.max(np.abs(np.asarray(base.disturbance.force) + np.asarray(base.disturbance.sinusoid_force))))
        lean_cfg = common.load("nao_robust_observer_varying", {
            "robust.compensation": "known", "disturbance.seen": "true", "disturbance.force": [peak, peak],
            "disturbance.sinusoid_force": [0.0, 0.0], "disturbance.ramp": LEAN_RAMP})
        common.write_config(out / "config_lean.toml", lean_cfg)
        lean_run, _ = common.run(lean_cfg)
        lean = lean_run["zmp"][-1] - lean_run["com"][-1, :2]
        shown = int(lean_run["failed_step"]) < 0 and abs(lean[0]) > half[0]
        lean_text = (f"  {'a lean beyond d/2 is allowed' if shown else 'lean run (NOT showing a lean beyond d/2)'}: "
                     f"{peak:g} N constant on x and y, known, faded in over {LEAN_RAMP:g} s "
                     f"(ẇ/η³ {peak / base.robot.mass / LEAN_RAMP / eta**3 * 1e3:.2f} mm): {common.failure_text(lean_run)}, "
                     f"final lean x_z − x_c {lean[0] * 1e3:.1f} mm (F/(m η²) = {peak / base.robot.mass / eta**2 * 1e3:.1f} mm, "
                     f"d/2 = {half[0] * 1e3:.0f} mm)")
        runs["lean"] = lean_run

    # extra information: the force scaled by k
    survive, first_fail, trajs, scan = {}, {}, {}, []
    for run, changes in (VARIANTS if scales else {}).items():
        cfg = common.load("nao_robust_observer_varying", changes | short)
        t0 = time.perf_counter()
        traj = scaled_runs(cfg, scales)
        fs = np.asarray(traj.final.failed_step)
        survive[run] = fs < 0
        first_fail[run] = np.where(fs < 0, np.nan, fs * cfg.mpc.period)
        trajs[run] = traj
        cells = ", ".join(f"k={k:g}: " + ("ok" if s else f"fails {f:.2f} s") for k, s, f in zip(scales, survive[run], first_fail[run]))
        scan.append(f"    {run:13s} {cells} ({time.perf_counter() - t0:.1f} s)")
    good = [i for i in range(len(scales)) if survive["observer"][i] and not survive["nominal"][i]]
    pick = good[-1] if good else None
    one = lambda run, i: {f: np.asarray(getattr(trajs[run].steps, f))[i] for f in trajs[run].steps.__dataclass_fields__} | \
        {"failed_step": np.asarray(trajs[run].final.failed_step)[i]}  # noqa: E731
    titles = {}
    if pick is not None:
        runs["nominal"], runs["observer"] = one("nominal", pick), one("observer", pick)
        titles["nominal"] = f"nominal, k = {scales[pick]:g} (scaled force)"
        titles["observer"] = f"observer (ŵ), k = {scales[pick]:g} (scaled force)"
    runs["observer_k1"] = thesis["observer"]
    titles["observer_k1"] = "observer (ŵ), k = 1 (thesis force)"
    titles["lean"] = "peak force, constant, known"
    store = dict(runs) | {f"thesis_{run}": d for run, d in thesis.items()} | {"undisturbed": calm}
    store["scan"] = {"scales": np.asarray(scales)} | {f"{run}_survives": s for run, s in survive.items()} | \
        {f"{run}_fails_at": f for run, f in first_fail.items()}
    common.savez(out / f"{NAME}.npz", store)

    def panel(ax, name, d):
        for a, c in enumerate(("tab:blue", "tab:orange")):
            ax.plot(d["time"], d["disturbance"][:, a], color=c, lw=1.0, label=f"w_{'xy'[a]}")
            ax.plot(d["time"], d["compensation"][:, a], color=c, ls="--", lw=1.0, label=f"ŵ_{'xy'[a]}")
        ax.set_ylabel("w [m/s²]")
        ax.legend(fontsize=7)

    common.plot_runs(out / f"{NAME}.png", runs, titles, "Fig. 7.7 (LIP): F = k (2 + 3.8 sin 0.45πt) N on x and y", panel)
    failures = []
    nominal_fails, observer_holds = int(thesis["nominal"]["failed_step"]) >= 0, int(thesis["observer"]["failed_step"]) < 0
    if not nominal_fails:
        failures.append("nominal IS-MPC stayed feasible at the thesis's force")
    if not observer_holds:
        failures.append(
            f"at the thesis's force observer-based IS-MPC goes {common.failure_text(thesis['observer'])}, and so does the run "
            f"told the true w ({common.failure_text(thesis['known'])}): (7.3) takes w constant over the horizon and misses "
            f"ẇ/η³ up to {rate.max() * 1e3:.1f} mm, while this gait's x_u keeps {calm_margin.min() * 1e3:.1f} mm from the "
            f"region's bound ({'xy'[int(np.argmin(calm_margin))]}) with no force")
    rates = ", ".join(f"k={k:g}: {k * rate.max() * 1e3:.1f}" for k in scales)
    summary = "\n".join(
        [f"{NAME}: {base.simulation.duration:g} s, δ {base.mpc.sampling_time:g} s re-solved every {base.mpc.period:g} s; "
         f"force k (2 + 3.8 sin 0.45πt) N on x and y from 1 s (1 s fade-in), m = {base.robot.mass:g} kg, η = {eta:.3f} /s",
         "  the thesis's force (k = 1):"] + lines +
        [f"  largest ẇ/η³ (what the constant-w conjecture of (7.3) misses): x {rate[0] * 1e3:.2f}, y {rate[1] * 1e3:.2f} mm "
         f"(the sinusoid alone, without the fade-in: {sine / eta**3 * 1e3:.2f} mm)",
         f"  feasibility margin of this gait (undisturbed, x_u to the bound of (7.9)): x {calm_margin[0] * 1e3:.2f}, "
         f"y {calm_margin[1] * 1e3:.2f} mm; {common.failure_text(calm)}",
         lean_text] +
        ([f"  scan over the force's scale k (extra information, not the thesis's setting; ẇ/η³ [mm] {rates}):"] + scan +
         [f"    nominal fails and observer survives for k in {[scales[i] for i in good]}"] if scales else
         ["  scan over k skipped (--quick)"]) +
        [f"  wrote {out}; total {time.perf_counter() - start:.1f} s"])
    common.finish(not failures, summary, failures)


if __name__ == "__main__":
    main()
