"""Where the MJX walks' touchdown spike comes from, and what the touchdown options do (issue 12): one robot, open
loop and feedback "com", one vmapped batch over the touchdown options ``mjx.feedback_hold``,
``mjx.swing_landing_delay``, ``mjx.swing_attitude_feedback`` and ``mjx.swing_position_feedback``.

Runs configs/mjx_<robot>_walk.toml with ``mjx.feedback = "com"``, one instance per ``--case MODE,HOLD,DELAY,ATT,POS``:
MODE ``ol`` (feedback gain 0: open loop) or ``fb`` (the config's gain, 0.1, docs/deviations.md#mjx-feedback-filter),
HOLD ``mjx.feedback_hold`` [s], DELAY ``mjx.swing_landing_delay`` [s], ATT ``mjx.swing_attitude_feedback`` and POS
``mjx.swing_position_feedback`` (docs/mjx_models.md#swing-landing); ``-`` or a missing field keeps the config's
value. Per planned touchdown (the double support's start, rollout.step_schedule) it reads the per-MPC-step record:
when the landing sole is first loaded (> mjx.min_foot_force) against the plan, its largest force in the 10 ms after
that (the impact), the landing sole's measured height minus the commanded one and the stance sole's height at the
last samples before touchdown, and the largest sampled tracking error (measured CoP − ideal ZMP) around it. Writes
touchdown_<robot>.json, touchdown_<robot>.md and trace_<robot>.npz; issue 12's targets per instance
(mjx_walks_10s.targets). Exits 1 when a target is missed.

    python experiments/mjx_touchdown.py --robot hrp4 --duration 2 --case ol,0,0,0,0 --case fb,0,0,0,0 --case fb,0,0,1,0.5
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import mjx_walks_10s as walks  # noqa: E402  (experiments/ is on sys.path when a script runs)

ROOT = Path(__file__).resolve().parents[1]
NAME = "mjx_touchdown"
WINDOW = 0.06  # [s] either side of a planned touchdown where the landing sole's first load is looked for
IMPACT = 0.010  # [s] after the first load: the impact's window


def commanded_height(t, t0, t1, height, delay):
    """Commanded swing sole height [m] at times t (numpy) of the swing from t0 planned to land at t1 (swing.swing_height)."""
    import numpy as np

    from ismpc_jax import swing

    return np.asarray(swing.swing_height(np.asarray(t, float), t0, t1, height, delay)[0], float)


def touchdowns(rec: dict, i: int, schedule: dict, period: float, height: float, delay: float, weight: float,
               min_force: float) -> list[dict]:
    """One row per planned touchdown inside the record of instance ``i``: timing, impact, sole heights, tracking."""
    import numpy as np

    time_, force = rec["record_time"][i], rec["record_foot_force"][i]
    soles, err = rec["record_soles"][i], np.linalg.norm(rec["record_zmp"][i][:, :2] - rec["record_ideal_zmp"][i][:, :2], axis=1)
    rows = []
    for j in range(1, len(schedule["side"])):
        t_td, t0, side = float(schedule["ds_start"][j]), float(schedule["start"][j]), float(schedule["side"][j])
        if side == 0 or t_td + WINDOW > time_[-1]:
            continue
        land, stance = (1, 0) if side > 0 else (0, 1)  # the left sole supports (+1): the right one lands
        near = np.flatnonzero(np.abs(time_ - t_td) <= WINDOW + 1e-6)
        loaded = near[force[near, land] > min_force]
        first = int(loaded[0]) if loaded.size else -1
        row = dict(step=j, planned=t_td, contact=float(time_[first]) if first >= 0 else None,
                   early_ms=float((t_td - time_[first]) * 1e3) if first >= 0 else None)
        if first >= 0:
            after = np.flatnonzero((time_ >= time_[first] - 1e-6) & (time_ <= time_[first] + IMPACT + 1e-6))
            row["impact_N"] = float(force[after, land].max())
            row["impact_weight"] = row["impact_N"] / weight
        before = np.flatnonzero((time_ < t_td - 1e-6) & (time_ >= t_td - 3 * period - 1e-6))
        cmd = commanded_height(time_[before], t0, t_td, height, delay)
        row["before_ms"] = [float((time_[k] - t_td) * 1e3) for k in before]
        row["commanded_mm"] = [float(c * 1e3) for c in cmd]
        row["sole_error_mm"] = [float((soles[k, land, 2] - c) * 1e3) for k, c in zip(before, cmd)]
        row["stance_z_mm"] = [float(soles[k, stance, 2] * 1e3) for k in before]
        around = np.flatnonzero((time_ >= t_td - 0.02) & (time_ <= t_td + 0.04))
        row["tracking_max_mm"] = float(err[around].max() * 1e3)
        row["tracking_at_ms"] = float((time_[around[np.argmax(err[around])]] - t_td) * 1e3)
        rows.append(row)
    return rows


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--robot", choices=tuple(walks.CONFIGS), default="hrp4")
    p.add_argument("--duration", type=float, default=2.0, help="simulated time [s]")
    p.add_argument("--case", action="append", default=None,
                   help="MODE,HOLD,DELAY,ATT,POS: ol|fb, mjx.feedback_hold [s], mjx.swing_landing_delay [s], "
                        "mjx.swing_attitude_feedback, mjx.swing_position_feedback; - keeps the config's (repeat)")
    p.add_argument("--dtype", choices=("float32", "float64"), default="float32")
    p.add_argument("--out", type=Path, default=ROOT / "results")
    args = p.parse_args(argv)
    import jax

    if args.dtype == "float64":
        jax.config.update("jax_enable_x64", True)
    import mujoco
    import numpy as np

    from ismpc_jax.sim import model, options, rollout

    robot = args.robot
    cfg, opts = options.load(ROOT / walks.CONFIGS[robot])
    gain = float(opts.feedback_gain)
    cfg, opts = options.override(cfg, opts, {"simulation.duration": args.duration, "mjx.feedback": "com"})
    cases = []
    fields = ("feedback_hold", "swing_landing_delay", "swing_attitude_feedback", "swing_position_feedback")
    for text in args.case or ["ol", "fb"]:
        mode, *values = (text.split(",") + ["-"] * 4)[:5]
        if mode not in ("ol", "fb"):
            p.error(f"--case {text!r}: MODE must be ol or fb")
        values = {n: float(getattr(opts, n)) if v == "-" else float(v) for n, v in zip(fields, values)}
        cases.append((walks.MODES[mode == "fb"], 0.0 if mode == "ol" else gain, values))
    batch = options.stack([options.from_dict({"feedback_gain": g, **v}, base=opts) for _, g, v in cases])
    mj = model.load_mj_model(robot)
    names = [mujoco.mj_id2name(mj, mujoco.mjtObj.mjOBJ_ACTUATOR, i) for i in range(mj.nu)]
    limits = [float(abs(mj.actuator_forcerange[i, 1])) if mj.actuator_forcelimited[i] else float("inf") for i in range(mj.nu)]
    weight = float(mj.body_mass.sum() * np.linalg.norm(mj.opt.gravity))
    t_start = time.perf_counter()
    result = jax.block_until_ready(jax.jit(jax.vmap(rollout.rollout, in_axes=(None, None, 0)))(rollout.robot(robot), cfg, batch))
    wall = time.perf_counter() - t_start
    flat = rollout.to_numpy(result)
    out = args.out / NAME
    out.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(out / f"trace_{robot}.npz", **flat)  # before the analysis: a failing analysis keeps the run
    schedule = rollout.step_schedule(cfg, int(args.duration / 0.3) + 3)
    label = walks.LABELS[robot]
    lines = [f"# Touchdowns of the {label} walk ({walks.CONFIGS[robot]}), {args.duration:g} s, {args.dtype}, "
             f"{jax.devices()[0].platform}, wall {wall:.0f} s with compile", "",
             f"weight {weight:.1f} N; step height {float(cfg.gait.step_height):g} m; touchdown = the planned double "
             f"support's start; records sampled every {float(cfg.mpc.period) * 1e3:g} ms", ""]
    records, missed = [], []
    for i, (mode, g, values) in enumerate(cases):
        delay = values["swing_landing_delay"]
        s = {k: np.asarray(val[i]).tolist() for k, val in flat.items() if not k.startswith("record_")}
        rows = touchdowns(flat, i, schedule, float(cfg.mpc.period), float(cfg.gait.step_height), delay, weight,
                          float(opts.min_foot_force))
        tq = np.asarray(s["torque_max"])
        top = int(np.argmax(tq / np.asarray(limits)))
        records.append(dict(mode=mode, feedback_gain=g, **values, summary=s, touchdowns=rows))
        label_case = ", ".join(f"{n} {v:g}" for n, v in values.items())
        lines += [f"## {mode}: {label_case}", "",
                  "| touchdown (planned) | first load vs plan | impact (10 ms) | landing sole − commanded, last samples | "
                  "stance sole z | tracking max near it |", "|---|---|---|---|---|---|"]
        for r in rows:
            when = "not loaded" if r["contact"] is None else (f"{r['early_ms']:+.0f} ms early" if r["early_ms"] > 0
                                                              else f"{-r['early_ms']:.0f} ms late" if r["early_ms"] < 0 else "on time")
            impact = "—" if r["contact"] is None else f"{r['impact_N']:.0f} N ({100 * r['impact_weight']:.0f} %)"
            errs = ", ".join(f"{e:+.2f} @ {b:.0f} ms (cmd {c:.2f})" for e, b, c in zip(r["sole_error_mm"], r["before_ms"], r["commanded_mm"]))
            stance = ", ".join(f"{z:+.2f}" for z in r["stance_z_mm"])
            lines.append(f"| {r['planned']:.3f} s | {when} | {impact} | {errs} mm | {stance} mm | "
                         f"{r['tracking_max_mm']:.1f} mm @ {r['tracking_at_ms']:+.0f} ms |")
        lines += ["", "| target | measured |", "|---|---|"]
        for name, measured, met in walks.targets(robot, s):
            lines.append(f"| {name} | {measured}, **{'MET' if met else 'MISSED'}** |")
            if not met:
                missed.append(f"{mode} ({label_case}): {name} ({measured})")
        lines += [f"| largest torque / limit | {names[top]} {tq[top]:.2f} / {limits[top]:g} N m |", ""]
        print("\n".join(lines[-(len(rows) + 14):]), flush=True)
    record = dict(robot=robot, config=walks.CONFIGS[robot], duration_s=args.duration, dtype=args.dtype, weight_N=weight,
                  actuators=names, force_limits=limits, wall_time_s_compile_included=wall, cases=records)
    (out / f"touchdown_{robot}.json").write_text(json.dumps(record, indent=1) + "\n")
    (out / f"touchdown_{robot}.md").write_text("\n".join(lines) + "\n")
    print("ALL TARGETS MET" if not missed else "MISSED: " + "; ".join(missed))
    return 0 if not missed else 1


if __name__ == "__main__":
    sys.exit(main())
