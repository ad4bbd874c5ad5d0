"""Sims 1, 2 and 2bis (Sect. 5.6.4, Figs 5.8-5.10): IS-MPC against the standard MPC (no stability constraint, CoM jerk cost).

Configs: configs/sim1_stability.toml (T_c 1.5 s), sim2_stability.toml (T_c 1.0 s), sim2bis_stability.toml
(T_c 1.5 s, z̄_c 1.6 m), each run as is (IS-MPC, periodic tail) and with ``mpc.scheme = "standard"``.

Outcome the thesis reports, checked here (exit 1 otherwise):
* IS-MPC is bounded in all three: the run stays feasible and, per axis, max_k |x_c − x_z| ≤ D/η, the
  bound (5.53), with D = max_k |ẋ_z| over the run (the applied ZMP velocities of that axis);
* the standard MPC is bounded in Sim 1 (its QP solves at every step, and its deviation stays within
  10× the IS-MPC deviation on both axes) and diverges in Sims 2 and 2bis. *Divergence* is measured
  growth of the deviation: on some axis max_k |x_c − x_z| over the steps that solved exceeds 10× the
  IS-MPC value of the same simulation. A *solver failure* (the closed loop flags the run failed: its
  QP returned a status other than SOLVED/SOLVED_INACCURATE) is reported separately, with its status
  and time, and never counts as divergence.
Also reported: the largest ZMP-constraint violation (the thesis: the standard MPC's ZMP stays
feasible while its CoM diverges), solver iterations and runtimes.

dtype: float32 (JAX's default) unless --dtype float64. The outcome is the same in float64 (checked
on this CPU), but the standard MPC's dense-cost solve is about 10× slower there.

Run: ``python experiments/sim1_2_stability.py [--dtype float64] [--out results]``.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _common  # noqa: E402

NAME = "sim1_2_stability"
SIMS = {"sim1": ("sim1_stability", "Sim. 1 (Fig. 5.8), T_c 1.5 s"),
        "sim2": ("sim2_stability", "Sim. 2 (Fig. 5.9), T_c 1.0 s"),
        "sim2bis": ("sim2bis_stability", "Sim. 2bis (Fig. 5.10), T_c 1.5 s, z̄_c 1.6 m")}
SCHEMES = ("ismpc", "standard")
DIVERGENCE_FACTOR = 10.0


def metrics(data, cfg):
    """Deviation, (5.53) bound, ZMP violation and solver figures of one run (valid steps only)."""
    import numpy as np

    from ismpc_jax import plots
    from ismpc_jax.qp import Status

    k_fail = int(data["failed_step"])
    n = len(data["time"]) if k_fail < 0 else k_fail + 1
    dev = np.abs(data["com"][:n, :2] - data["zmp"][:n])
    eta = float(np.sqrt(cfg.robot.gravity / cfg.robot.com_height))
    D = np.max(np.abs(data["zmp_velocity"][:n]), axis=0)
    lo, hi = plots.zmp_bounds_xy(data)
    zmp_violation = float(np.max(np.maximum(lo[:n] - data["zmp"][:n], data["zmp"][:n] - hi[:n])))
    it = data["iterations"][: n if k_fail < 0 else k_fail]
    return dict(dev=dev, max_dev=dev.max(axis=0), bound=D / eta, D=D, eta=eta, failed=k_fail >= 0,
                fail_time=None if k_fail < 0 else float(data["time"][k_fail]),
                fail_status=None if k_fail < 0 else Status(int(data["status"][k_fail])).name, zmp_violation=max(zmp_violation, 0.0),
                iter_mean=float(np.mean(it)) if it.size else 0.0, iter_max=int(np.max(it)) if it.size else 0,
                final_dev=dev[-1])


def main(argv=None) -> None:
    args = _common.parse_args(__doc__.splitlines()[0], "float32", argv)
    import numpy as np

    from ismpc_jax import plots

    out = _common.results_dir(args.out, NAME)
    start = time.perf_counter()
    data, results, cfgs, timing = {}, {}, {}, {}
    for sim, (cfg_name, _) in SIMS.items():
        for scheme in SCHEMES:
            run = f"{sim}_{scheme}"
            cfg = _common.load(cfg_name, {"mpc.scheme": scheme})
            _common.write_config(out / f"config_{run}.toml", cfg)
            if run == "sim1_ismpc":
                _common.write_config(out / "config.toml", cfg)
            _, d, tm = _common.run(cfg)
            data[run], cfgs[run], timing[run] = d, cfg, tm
            results[run] = metrics(d, cfg)
    _common.savez(out / f"{NAME}.npz", data)

    failures, lines = [], []
    for sim, (_, title) in SIMS.items():
        r_is, r_st = results[f"{sim}_ismpc"], results[f"{sim}_standard"]
        is_ok = (not r_is["failed"]) and bool(np.all(r_is["max_dev"] <= r_is["bound"]))
        ratio = r_st["max_dev"] / np.maximum(r_is["max_dev"], 1e-12)
        diverged_axes = [ax for ax, q in zip("xy", ratio) if q > DIVERGENCE_FACTOR]
        st_diverged = bool(diverged_axes)  # measured growth only; a solver failure is reported on its own
        if not is_ok:
            failures.append(f"{sim}: IS-MPC not bounded (failed {r_is['failed']}, max dev {r_is['max_dev']}, bound {r_is['bound']})")
        want_diverge = sim != "sim1"
        if st_diverged != want_diverge:
            failures.append(f"{sim}: standard MPC {'diverged' if st_diverged else 'did not diverge'} (measured deviation "
                            f"{ratio.max():.3g}× IS-MPC's), the thesis reports {'divergence' if want_diverge else 'boundedness'}")
        if not want_diverge and r_st["failed"]:
            failures.append(f"{sim}: standard MPC's solver failed ({r_st['fail_status']} at t = {r_st['fail_time']:.2f} s), "
                            f"so it is not shown bounded over the run")
        parts = []
        for ax in diverged_axes:
            i = "xy".index(ax)
            onset = float(data[f"{sim}_standard"]["time"][np.argmax(r_st["dev"][:, i] > DIVERGENCE_FACTOR * r_is["max_dev"][i])])
            parts.append(f"on {ax}: max |{ax}_c − {ax}_z| {r_st['max_dev'][i]:.3g} m = {ratio[i]:.3g}× IS-MPC's, "
                         f"past {DIVERGENCE_FACTOR:g}× from t = {onset:.2f} s")
        how = "; ".join(parts) or f"bounded (largest deviation {ratio.max():.3g}× IS-MPC's)"
        solver = (f"solver failure {r_st['fail_status']} at t = {r_st['fail_time']:.2f} s" if r_st["failed"]
                  else "solver: every step solved")
        lines.append(
            f"{title}: IS-MPC max |x_c − x_z| {r_is['max_dev'][0]:.4f} m, |y_c − y_z| {r_is['max_dev'][1]:.4f} m "
            f"≤ D/η = ({r_is['bound'][0]:.3f}, {r_is['bound'][1]:.3f}) m [D = ({r_is['D'][0]:.3f}, {r_is['D'][1]:.3f}) m/s, "
            f"η = {r_is['eta']:.3f}/s] {'yes' if is_ok else 'NO'}, feasible throughout {not r_is['failed']}, "
            f"{r_is['iter_mean']:.1f}/{r_is['iter_max']} iterations (mean/max); standard MPC max deviations "
            f"({r_st['max_dev'][0]:.4g}, {r_st['max_dev'][1]:.4g}) m: {'DIVERGES (' + how + ')' if st_diverged else how}, {solver}, "
            f"ZMP-constraint violation {r_st['zmp_violation']:.1e} m, {r_st['iter_mean']:.1f}/{r_st['iter_max']} iterations")
        fig = plots.gait_figure([(f"{title}: IS-MPC", data[f"{sim}_ismpc"]), (f"{title}: standard MPC", data[f"{sim}_standard"])],
                                [cfgs[f"{sim}_ismpc"], cfgs[f"{sim}_standard"]])
        plots.save(fig, out / f"{sim}.png")
    runs = [(f"{SIMS[r.rsplit('_', 1)[0]][1].split(' (')[0]}: {'IS-MPC' if r.endswith('ismpc') else 'standard MPC'}", data[r])
            for r in data]
    plots.save(plots.gait_figure(runs, [cfgs[r] for r in data]), out / f"{NAME}.png")
    elapsed = time.perf_counter() - start
    times = ", ".join(f"{r} {t['compile_s']:.1f}+{t['run_s']:.1f} s" for r, t in timing.items())
    summary = (f"Sect. 5.6.4, {args.dtype}, divergence = measured max deviation > {DIVERGENCE_FACTOR:g}× IS-MPC's on an axis "
               f"(solver failures reported apart). " + " ".join(l + "." for l in lines)
               + f" Runtimes (compile+run): {times}; total {elapsed:.1f} s. Wrote {out}/.")
    _common.finish(not failures, summary, failures)


if __name__ == "__main__":
    main()
