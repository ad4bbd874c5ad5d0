"""Fig. 7.4: a constant lateral push of 3.2 N from t = 2.5 s while walking; nominal IS-MPC against the restricted one.

Config: configs/nao_robust_push.toml (nao-robust; δ 0.05 s re-solved every 0.01 s; w = 0.71 m/s²
along +y rising over 0.5 s; the controller knows 90 % of it, so |w − w_m| ≤ 0.071 ≤ Δ_max = 0.08;
r from (7.11) = 0.071 m/s as in the thesis, saturated at d/2 because (7.7) allows 0.025 m/s only;
with restriction_margin 0 that is the thesis's linear R(t) = r t, clipped where the box closes onto
its centre line, identical to ``restriction = "linear"``). The rise over 0.5 s and the 90 % are ours:
the thesis says only that the push is applied from 2.5 s on and that w_m is underestimated
(docs/deviations.md#fig-7-4-push).
Runs: "nominal" (compensation, no restriction), "robust" (the config), and, for the linear vs
saturated question, "linear_max" (linear R at the largest slope (7.7) allows, 0.025 m/s) and
"saturated_margin" (r = 0.071, R saturating 5 mm inside the box edge).
Outcome checked (exit 1 otherwise): nominal goes infeasible, robust stays feasible, and both
outcomes agree with the region (7.9). A table with a "thesis" run (a caller whose config changes a
thesis value, fig7_5_slope.py) also needs that run, the thesis's printed setting, to stay feasible:
a changed setting alone never makes the verdict.

Run: ``python experiments/fig7_4_push.py [--out results]``.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import fig7_common as common  # noqa: E402

NAME = "fig7_4_push"


def runs() -> dict:
    """Run name → config overrides."""
    return {
        "nominal": {"robust.restriction": "none"},
        "robust": {},
        "linear_max": {"robust.restriction": "linear", "robust.slope_rule": "given", "robust.restriction_slope": 0.025},
        "saturated_margin": {"robust.restriction_margin": 0.005},
    }


def main(argv=None, name=NAME, config_name="nao_robust_push", title="Fig. 7.4 (LIP): lateral push 3.2 N from 2.5 s",
         axis=1, table=None) -> None:
    """Run the table of runs on the config; ``axis`` is the one the disturbance acts on."""
    args = common.parse_args(__doc__.splitlines()[0], argv)
    import numpy as np

    from ismpc_jax import lip, robust

    start = time.perf_counter()
    out = common.results_dir(args.out, name)
    base = common.load(config_name)
    common.write_config(out / "config.toml", base)
    eta = lip.eta(base.robot.com_height, base.robot.gravity)
    data, lines, checks, titles = {}, [], {}, {}
    for run, changes in (table or runs()).items():
        cfg = common.load(config_name, changes)
        common.write_config(out / f"config_{run}.toml", cfg)
        d, seconds = common.run(cfg)
        ok, text = common.confirm(cfg, d)
        r = float(robust.restriction_slope(cfg, eta)) if cfg.robust.restriction != "none" else 0.0
        data[run], checks[run] = d, ok
        titles[run] = f"{run}: r = {r:.4f} m/s" + ("" if cfg.robust.restriction == "none" else f" ({cfg.robust.restriction})")
        err = np.abs(d["disturbance"] - d["compensation"])[:, axis].max()
        lines.append(f"  {run:17s} r = {r:.4f} m/s, {cfg.robust.restriction:9s} margin {cfg.robust.restriction_margin:g}: "
                     f"{common.failure_text(d)}; {text}; max |w − w_m| = {err:.3f} m/s²; "
                     f"max |{'xy'[axis]}_c − {'xy'[axis]}_z| = {np.abs(d['com'][:, axis] - d['zmp'][:, axis]).max() * 1e3:.1f} mm "
                     f"({seconds:.1f} s)")
    common.savez(out / f"{name}.npz", data)
    common.plot_runs(out / f"{name}.png", data, titles, title)
    cfg = common.load(config_name)
    bounds = (f"  bounds: (7.11) {float(robust.min_restriction_slope(eta, cfg.mpc.sampling_time, cfg.mpc.control_horizon, cfg.robust.disturbance_range)):.4f}, "
              f"(7.21) {float(robust.min_restriction_slope(eta, cfg.mpc.sampling_time, cfg.mpc.control_horizon, cfg.robust.disturbance_range, 0.0, True)):.4f}, "
              f"(7.7) max {float(robust.max_restriction_slope(cfg.robot.zmp_box_y, cfg.mpc.control_horizon)):.4f} m/s")
    failures = []
    if int(data["nominal"]["failed_step"]) < 0:
        failures.append("nominal IS-MPC stayed feasible")
    if int(data["robust"]["failed_step"]) >= 0:
        failures.append("robust IS-MPC " + common.failure_text(data["robust"]))
    if "thesis" in data and int(data["thesis"]["failed_step"]) >= 0:
        failures.append("with the thesis's printed setting, robust IS-MPC " + common.failure_text(data["thesis"]))
    if not all(checks[run] for run in ("nominal", "robust", "thesis") if run in checks):
        failures.append("an outcome disagrees with the region (7.9)")
    summary = "\n".join([f"{name}: {cfg.simulation.duration:g} s, δ {cfg.mpc.sampling_time:g} s re-solved every "
                         f"{cfg.mpc.period:g} s", bounds] + lines + [f"  wrote {out}; total {time.perf_counter() - start:.1f} s"])
    common.finish(not failures, summary, failures)


if __name__ == "__main__":
    main()
