"""Issue 12's targets over 10 s MJX walks: both robots, open loop and feedback "com", one vmapped batch per robot.

Runs configs/mjx_nao_walk.toml and configs/mjx_hrp4_walk.toml (the thesis's ZMP boxes: NAO d_z 0.03 m, Ch. 10;
HRP-4 d_z 0.04 m, its simulation value, Sect. 6.4) with ``mjx.feedback = "com"`` and two instances per robot: feedback
gain 0 (the MPC propagates its own LIP: open loop, the same arithmetic as ``feedback = "none"``) and the config's gain
(0.1: the filtered measured CoM, docs/deviations.md#mjx-feedback-filter). Writes, per robot, summary_<robot>.json
(both instances' summaries, the actuator names, the wall time) and trace_<robot>.npz (the per-MPC-step records), and
summary.md: every target MET or MISSED with its number. Exits 1 when a target is missed.

Targets (issue 12): tracking error (measured CoP − ideal multibody ZMP of the commanded motion) single-support rms
≤ 3 mm (NAO-like) / ≤ 6 mm (HRP-4-like), its max over single and double support ≤ 10 / ≤ 20 mm, CoM tracking ≤ 5 mm
rms, survives (no fall, every QP solved), no actuator at its force limit.

    python experiments/mjx_walks_10s.py [--robots nao hrp4] [--duration 10] [--dtype float32] [--out results]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
NAME = "mjx_walks_10s"
CONFIGS = {"nao": "configs/mjx_nao_walk.toml", "hrp4": "configs/mjx_hrp4_walk.toml"}
LABELS = {"nao": "NAO-like", "hrp4": "HRP-4-like"}
TRACKING_SS_RMS = {"nao": 0.003, "hrp4": 0.006}  # [m]
TRACKING_MAX = {"nao": 0.010, "hrp4": 0.020}  # [m]
COM_RMS = 0.005  # [m]
MODES = ("open loop", "feedback com")


def targets(robot: str, s: dict) -> list[tuple[str, str, bool]]:
    """(target, measured, met) rows of one instance's summary ``s`` (floats, lists)."""
    worst = max(s["tracking_error_ss_max"], s["tracking_error_ds_max"])
    where = "ss" if s["tracking_error_ss_max"] >= s["tracking_error_ds_max"] else "ds"
    return [
        (f"tracking ss rms ≤ {TRACKING_SS_RMS[robot] * 1e3:.0f} mm", f"{s['tracking_error_ss_rms'] * 1e3:.2f} mm",
         0 <= s["tracking_error_ss_rms"] <= TRACKING_SS_RMS[robot]),
        (f"tracking max ≤ {TRACKING_MAX[robot] * 1e3:.0f} mm",
         f"{worst * 1e3:.2f} mm ({where}; ss {s['tracking_error_ss_max'] * 1e3:.2f}, ds {s['tracking_error_ds_max'] * 1e3:.2f})",
         0 <= worst <= TRACKING_MAX[robot]),
        (f"CoM tracking ≤ {COM_RMS * 1e3:.0f} mm rms", f"{s['com_error_rms'] * 1e3:.2f} mm", s["com_error_rms"] <= COM_RMS),
        ("survives (no fall, every QP solved)",
         f"status {s['status']}, fell {bool(s['fallen'])} (t {s['fall_time']:.2f}), MPC failed {bool(s['mpc_failed'])} "
         f"(t {s['mpc_failed_time']:.2f}), simulated {s['duration']:.2f} s", bool(s["survived"])),
        ("torques within limits (no actuator saturated)", f"saturated fraction {s['torque_saturated_fraction']:.4f}",
         s["torque_saturated_fraction"] == 0.0),
    ]


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--robots", nargs="+", choices=tuple(CONFIGS), default=list(CONFIGS))
    p.add_argument("--duration", type=float, default=10.0, help="simulated time [s] (issue 12: 10)")
    p.add_argument("--dtype", choices=("float32", "float64"), default="float32")
    p.add_argument("--out", type=Path, default=ROOT / "results")
    args = p.parse_args(argv)
    import jax

    if args.dtype == "float64":
        jax.config.update("jax_enable_x64", True)
    import mujoco
    import numpy as np

    from ismpc_jax.sim import model, options, rollout

    out = args.out / NAME
    out.mkdir(parents=True, exist_ok=True)
    lines = [f"# 10 s MJX walks (issue 12): {args.duration:g} s, {args.dtype}, {jax.devices()[0].platform}", ""]
    missed = []
    for robot in args.robots:
        cfg, opts = options.load(ROOT / CONFIGS[robot])
        gain = float(opts.feedback_gain)
        cfg, opts = options.override(cfg, opts, {"simulation.duration": args.duration, "mjx.feedback": "com"})
        batch = options.stack([options.from_dict({"feedback_gain": 0.0}, base=opts), opts])
        mj = model.load_mj_model(robot)
        names = [mujoco.mj_id2name(mj, mujoco.mjtObj.mjOBJ_ACTUATOR, i) for i in range(mj.nu)]
        limits = [float(abs(mj.actuator_forcerange[i, 1])) if mj.actuator_forcelimited[i] else float("inf") for i in range(mj.nu)]
        t0 = time.perf_counter()
        result = jax.block_until_ready(jax.jit(jax.vmap(rollout.rollout, in_axes=(None, None, 0)))(rollout.robot(robot), cfg, batch))
        wall = time.perf_counter() - t0
        flat = rollout.to_numpy(result)
        np.savez_compressed(out / f"trace_{robot}.npz", **{k: v for k, v in flat.items() if k.startswith("record_")})
        summaries = []
        for i in range(len(MODES)):
            s = {k: np.asarray(v[i]).tolist() for k, v in flat.items() if not k.startswith("record_")}
            summaries.append(s)
        record = {"robot": robot, "config": CONFIGS[robot], "duration_s": args.duration, "dtype": args.dtype,
                  "zmp_box": [float(cfg.robot.zmp_box_x), float(cfg.robot.zmp_box_y)], "modes": list(MODES),
                  "feedback_gains": [0.0, gain], "actuators": names, "force_limits": limits,
                  "wall_time_s_compile_included": wall, "summaries": summaries}
        (out / f"summary_{robot}.json").write_text(json.dumps(record, indent=1) + "\n")
        lines += [f"## {LABELS[robot]} ({CONFIGS[robot]}, d_z {cfg.robot.zmp_box_x:g} × {cfg.robot.zmp_box_y:g} m, "
                  f"wall {wall:.0f} s with compile)", "", "| target | " + " | ".join(MODES) + " |", "|---|---|---|"]
        rows = [targets(robot, s) for s in summaries]
        for j in range(len(rows[0])):
            cells = [f"{r[j][1]}, **{'MET' if r[j][2] else 'MISSED'}**" for r in rows]
            lines.append(f"| {rows[0][j][0]} | " + " | ".join(cells) + " |")
            missed += [f"{robot} {m}: {r[j][0]} ({r[j][1]})" for m, r in zip(MODES, rows) if not r[j][2]]
        for m, s in zip(MODES, summaries):
            tq = np.asarray(s["torque_max"])
            top = np.argsort(-tq / np.asarray(limits))[:3]
            lines.append(f"| largest torques / limit, {m} | " + ", ".join(
                f"{names[k]} {tq[k]:.2f} / {limits[k]:g} N m" for k in top) + " | |")
        for m, s in zip(MODES, summaries):
            lines.append(f"| model error ss rms (what the LIP neglects), {m} | {s['model_error_ss_rms'] * 1e3:.1f} mm | |")
        lines.append("")
        print("\n".join(lines[-(len(rows[0]) + 9):]), flush=True)
    (out / "summary.md").write_text("\n".join(lines) + "\n")
    print("ALL TARGETS MET" if not missed else "MISSED: " + "; ".join(missed))
    return 0 if not missed else 1


if __name__ == "__main__":
    sys.exit(main())
