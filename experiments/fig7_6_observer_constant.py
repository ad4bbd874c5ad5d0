"""Fig. 7.6: an unknown constant sagittal force of 3.8 N; nominal IS-MPC against observer-based IS-MPC.

Config: configs/nao_robust_observer_constant.toml (nao-robust; δ 0.05 s re-solved every 0.01 s;
F = 3.8 N along +x from t = 1 s, faded in over 1 s; the controller is told nothing; the observer
(7.23)-(7.24) runs at 0.01 s with poles −20…−24 /s and its ŵ enters (7.3); no restriction).
The thesis does not say how the force starts; a step fails at the LIP level even with w known (w
jumps, and the bounded solution's x_u with it by w/η² = 28 mm), hence the fade-in (docs/deviations.md).
Runs: "nominal" (robust.compensation = none) and "observer".
Outcome checked (exit 1 otherwise): nominal goes infeasible, observer-based stays feasible, and
both agree with the region (7.9). Consistency check (also exit 1 if it fails): ŵ converges to the
true F/m (to 1e-6 m/s² at the end). That is an identity at the LIP level, not a physics result: the
plant is the observer's own model, so its estimate of a constant w must be exact (Sect. 7.5); the
thesis's point that ŵ also picks up unmodelled dynamics cannot show here.

Run: ``python experiments/fig7_6_observer_constant.py [--out results]``.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import fig7_common as common  # noqa: E402

NAME = "fig7_6_observer_constant"


def estimate_panel(ax, name, d):
    """ŵ against w on both axes."""
    for a, c in enumerate(("tab:blue", "tab:orange")):
        ax.plot(d["time"], d["disturbance"][:, a], color=c, lw=1.0, label=f"w_{'xy'[a]}")
        ax.plot(d["time"], d["compensation"][:, a], color=c, ls="--", lw=1.0, label=f"used in (7.3), {'xy'[a]}")
    ax.set_ylabel("w [m/s²]")
    ax.legend(fontsize=7)


def main(argv=None) -> None:
    args = common.parse_args(__doc__.splitlines()[0], argv)
    import numpy as np

    start = time.perf_counter()
    out = common.results_dir(args.out, NAME)
    base = common.load("nao_robust_observer_constant")
    common.write_config(out / "config.toml", base)
    data, lines, checks = {}, [], {}
    for run, changes in {"nominal": {"robust.compensation": "none"}, "observer": {}}.items():
        cfg = common.load("nao_robust_observer_constant", changes)
        common.write_config(out / f"config_{run}.toml", cfg)
        d, seconds = common.run(cfg)
        ok, text = common.confirm(cfg, d)
        data[run], checks[run] = d, ok
        lines.append(f"  {run:9s}: {common.failure_text(d)}; {text} ({seconds:.1f} s)")
    d = data["observer"]
    truth = np.asarray(base.disturbance.force) / base.robot.mass
    final_err = np.abs(d["compensation"][-1] - truth)
    # settling: last time the estimate error exceeds 1 % of |F/m|
    err = np.abs(d["compensation"] - d["disturbance"])[:, 0]
    late = d["time"][np.flatnonzero(err > 0.01 * truth[0])]
    lines.append(f"  consistency check (the plant is the observer's model): ŵ at the end: {d['compensation'][-1, 0]:.9f}, {d['compensation'][-1, 1]:.2e} m/s² against F/m = "
                 f"{truth[0]:.9f}, 0 (error {final_err.max():.2e}); largest lag while the force fades in "
                 f"{err.max():.3f} m/s²; within 1 % from t = {late.max() if late.size else 0.0:.2f} s on")
    common.savez(out / f"{NAME}.npz", data)
    common.plot_runs(out / f"{NAME}.png", data, {"nominal": "nominal IS-MPC", "observer": "observer-based IS-MPC"},
                     "Fig. 7.6 (LIP): unknown 3.8 N sagittal force from 1 s", estimate_panel)
    failures = []
    if int(data["nominal"]["failed_step"]) < 0:
        failures.append("nominal IS-MPC stayed feasible")
    if int(d["failed_step"]) >= 0:
        failures.append("observer-based IS-MPC " + common.failure_text(d))
    if not all(checks.values()):
        failures.append("an outcome disagrees with the region (7.9)")
    if not final_err.max() < 1e-6:
        failures.append(f"consistency check: ŵ did not converge to F/m (error {final_err.max():.2e})")
    summary = "\n".join([f"{NAME}: {base.simulation.duration:g} s, δ {base.mpc.sampling_time:g} s re-solved every "
                         f"{base.mpc.period:g} s, observer poles {np.asarray(base.robust.observer_poles).tolist()} /s"]
                        + lines + [f"  wrote {out}; total {time.perf_counter() - start:.1f} s"])
    common.finish(not failures, summary, failures)


if __name__ == "__main__":
    main()
