"""Default MJX walk (issues 7, 12): HRP-4-like, 0.2 m/s forward for 10 s; no fall, measured ZMP in the support polygon >= 95 %.

Reads configs/mjx_hrp4_walk.toml (or --config), writes results/mjx_default_walk/{config.toml, trajectory.npz,
summary.json, top_view.png, time_series.png}, prints the summary, exits 1 when the outcome is not met.
time_series.png plots the measured ZMP, the ideal multibody ZMP of the commanded motion and the nominal ZMP with
the MPC's ZMP box; the summary splits their difference into tracking and model error (docs/mjx_models.md).

    python experiments/mjx_default_walk.py [--config FILE] [--set mjx.kv_scale=1.5] [--out results]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--config", type=Path, default=ROOT / "configs" / "mjx_hrp4_walk.toml")
    p.add_argument("--set", action="append", metavar="SECTION.KEY=VALUE", help="override a setting (repeatable)")
    p.add_argument("--out", type=Path, default=ROOT / "results")
    p.add_argument("--name", default="mjx_default_walk", help="results sub-folder")
    p.add_argument("--min-inside", type=float, default=0.95, help="required fraction of the ZMP inside the polygon")
    args = p.parse_args(argv)

    import numpy as np

    from ismpc_jax.sim import cli, options, plots, rollout

    cfg, opts = options.load(args.config)
    changes = cli.parse_changes(args.set)
    if changes:
        cfg, opts = options.override(cfg, opts, changes)
    out = args.out / args.name
    out.mkdir(parents=True, exist_ok=True)
    (out / "config.toml").write_text(options.to_toml(cfg, opts))
    t0 = time.perf_counter()
    result = rollout.simulate(cfg, opts)
    arrays = rollout.to_numpy(result)
    wall = time.perf_counter() - t0
    np.savez_compressed(out / "trajectory.npz", **arrays)
    summary = {k: np.asarray(v).tolist() for k, v in arrays.items() if not k.startswith("record_")}
    summary["wall_time_s"] = wall
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    title = f"{cfg.robot.name}, v_x = {float(np.asarray(cfg.reference.vx)[0])} m/s, feedback {opts.feedback}"
    plots.save(plots.top_view(arrays, float(cfg.robot.foot_length), float(cfg.robot.foot_width), title=title), out / "top_view.png")
    plots.save(plots.time_series(arrays, title=title), out / "time_series.png")
    print(plots.summary_text({k: v for k, v in arrays.items() if not k.startswith("record_")}))
    print(f"wall time {wall:.1f} s (compile included); wrote {out}/")
    ok = (not summary["fallen"]) and (not summary["mpc_failed"]) and summary["zmp_inside_fraction"] >= args.min_inside
    print("outcome:", "met" if ok else "NOT met", f"(no fall, no MPC failure, ZMP inside >= {args.min_inside:.0%})")
    if summary["tracking_error_ss_rms"] >= 0:
        print(f"tracking error (measured CoP - ideal ZMP): single support rms {1e3 * summary['tracking_error_ss_rms']:.2f} mm, "
              f"max {1e3 * max(summary['tracking_error_ss_max'], summary['tracking_error_ds_max']):.2f} mm; model error "
              f"(ideal - nominal ZMP): single support rms {1e3 * summary['model_error_ss_rms']:.2f} mm; CoM "
              f"{1e3 * summary['com_error_rms']:.2f} mm rms; largest torque {max(summary['torque_max']):.1f} N m")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
