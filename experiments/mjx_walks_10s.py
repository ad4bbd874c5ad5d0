"""Issue 12's targets over 10 s MJX walks: both robots, open loop and feedback "com", one vmapped batch per robot.

Runs configs/mjx_nao_walk.toml and configs/mjx_hrp4_walk.toml (the thesis's ZMP boxes: NAO d_z 0.03 m, Ch. 10;
HRP-4 d_z 0.04 m, its simulation value, Sect. 6.4) with ``mjx.feedback = "com"`` and two instances per robot: feedback
gain 0 (the MPC propagates its own LIP: open loop, the same arithmetic as ``feedback = "none"``) and the config's gain
(0.1: the filtered measured CoM, docs/deviations.md#mjx-feedback-filter). Writes, per robot, summary_<robot>.json
(both instances' summaries, the actuator names, the wall time) and trace_<robot>.npz (the per-MPC-step records), and
summary.md: every target MET or MISSED with its number. Exits 1 when a target is missed.

``--push``: the same walks under Fig. 7.4's lateral push instead (issue 12: "and under Fig. 7.4's lateral push"),
one vmapped batch per robot of four instances, mode (open loop, feedback "com" at the config's gain) × scheme
(nominal, restricted). The push is Fig. 7.4's MJX one (experiments/mjx_fig7_4_push.py): the thesis's 3.2 N on its
4.5 kg NAO along +y, scaled to each model's mass (the thesis's w = 0.711 m/s²), through the whole-body CoM, from
2.5 s (``--push-onset``) rising over 0.5 s and then constant to the end; the MPC is told 90 % of w and compensates
it (robust.compensation = "known"). Nominal: no restriction (r = 0); restricted: the thesis's r = 0.071 m/s,
Δ_max = 0.08 m/s², saturated at d/2 (the ``known`` program of experiments/mjx_fig7_common.py). Writes
push_summary.md, push_summary_<robot>.json and push_trace_<robot>.npz. The thesis's outcome at its own parameters
(Sect. 7.6) is that the nominal scheme loses its MPC and the restricted one survives, so the verdict asserts survival
of the restricted feedback walks only (exit 1 otherwise); everything else is reported. ``--schemes`` picks among
nominal, restricted and restricted_77 ((7.7)'s largest linear r = d/(2 T_c)); ``--push-equivalence zmp`` (a VARIANT)
scales the force to the thesis's ZMP shift F z̄_c/(m g) instead of its w (docs/mjx_models.md#walks-under-push);
``--restriction-slope`` (a VARIANT) gives the restricted scheme another r (docs/mjx_models.md#walks-under-push-why).

Targets (issue 12): tracking error (measured CoP − ideal multibody ZMP of the commanded motion) single-support rms
≤ 3 mm (NAO-like) / ≤ 6 mm (HRP-4-like), its max over single and double support ≤ 10 / ≤ 20 mm, CoM tracking ≤ 5 mm
rms, survives (no fall, every QP solved), no actuator at its force limit.

    python experiments/mjx_walks_10s.py [--robots nao hrp4] [--duration 10] [--dtype float32] [--out results]
                                        [--push [--push-onset 2.5] [--schemes nominal restricted]
                                         [--push-equivalence w] [--restriction-slope 0.071]]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).resolve().parent))
import mjx_fig7_4_push as fig4  # noqa: E402
import mjx_fig7_common as common  # noqa: E402

NAME = "mjx_walks_10s"
CONFIGS = {"nao": "configs/mjx_nao_walk.toml", "hrp4": "configs/mjx_hrp4_walk.toml"}
LABELS = {"nao": "NAO-like", "hrp4": "HRP-4-like"}
TRACKING_SS_RMS = {"nao": 0.003, "hrp4": 0.006}  # [m]
TRACKING_MAX = {"nao": 0.010, "hrp4": 0.020}  # [m]
COM_RMS = 0.005  # [m]
MODES = ("open loop", "feedback com")
SCHEMES = ("nominal", "restricted", "restricted_77")  # --push's: r = 0, the thesis's 0.071 m/s, (7.7)'s d/(2 T_c)


def scheme_slope(scheme: str, cfg, restricted: float = fig4.R_THESIS) -> float:
    """r [m/s] of a --push scheme on the config ``cfg`` (0: no restriction); ``restricted``: the restricted scheme's."""
    return {"nominal": 0.0, "restricted": restricted,
            "restricted_77": float(cfg.robot.zmp_box_y) / (2 * float(cfg.mpc.control_horizon))}[scheme]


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


def push_force(robot: str, com_height: float, equivalence: str = "w") -> float:
    """The walk's push [N] for Fig. 7.4's 3.2 N: "w", the thesis's w = F/m (× model mass / 4.5 kg); "zmp" (a VARIANT),
    the thesis's ZMP shift F z̄_c/(m g) (w/η², 23.9 mm at its z̄_c 0.33 m) at the walk's z̄_c ``com_height`` [m]."""
    from ismpc_jax.sim import options

    force = fig4.FORCE * common.force_scale(robot)
    if equivalence == "w":
        return force
    if equivalence == "zmp":
        return force * options.load(common.CONFIG)[0].robot.com_height / com_height
    raise ValueError(f"equivalence = {equivalence!r}: must be 'w' or 'zmp'")


def push_instances(robot: str, gain: float, onset: float = fig4.ONSET, force_y: float | None = None,
                   schemes: dict[str, float] | None = None) -> list[common.Instance]:
    """--push's instances, '<scheme>/<mode>': Fig. 7.4's push on the walk (``force_y`` [N]; None: scaled to the model's
    mass), in the ``known`` program; mode "open loop" at feedback gain 0, "feedback com" at ``gain``; ``schemes``:
    name → r [m/s] (None: nominal 0 and restricted 0.071)."""
    schemes = {"nominal": 0.0, "restricted": fig4.R_THESIS} if schemes is None else schemes
    force_y = fig4.FORCE * common.force_scale(robot) if force_y is None else force_y
    force = dict(force_constant=[0.0, force_y], force_onset=onset,
                 force_ramp=fig4.RAMP, force_point="com", feedback="com")
    return [common.known(f"{scheme}/{mode}", r, fig4.TOLD, dmax=fig4.DMAX, **force, feedback_gain=g)
            for scheme, r in schemes.items() for mode, g in zip(MODES, (0.0, gain))]


def pushed_tracking(d, onset: float) -> dict[str, float]:
    """Tracking error |measured CoP − ideal ZMP| [m] at the MPC steps t_k ≥ ``onset`` [s] before any fall: single-support
    rms, single- and double-support max (-1 where none); the summary's numbers span the whole walk, every physics step."""
    import numpy as np

    t, valid = d["record_time"], d["record_valid"].astype(bool)
    ds = d["record_double_support"].astype(bool)
    e = np.linalg.norm(d["record_zmp"][:, :2] - d["record_ideal_zmp"][:, :2], axis=1)
    ss, dsv = e[valid & (t >= onset) & ~ds], e[valid & (t >= onset) & ds]
    return {"ss_rms": float(np.sqrt(np.mean(ss**2))) if ss.size else -1.0, "ss_max": float(ss.max()) if ss.size else -1.0,
            "ds_max": float(dsv.max()) if dsv.size else -1.0}


def push_rows(robot: str, d, names: list[str], limits: list[float], onset: float) -> list[tuple[str, str, bool | None]]:
    """(row, measured, met or None: reported only) of one --push instance; ``names``, ``limits`` [N m]: the actuators';
    ``onset`` [s]: the push's."""
    import numpy as np

    tq = np.asarray(d["torque_max"])
    top = np.argsort(-tq / np.asarray(limits))[:2]
    told = np.abs(d["record_compensation"][:, 1])[d["record_valid"].astype(bool)]
    rows = [("outcome", common.outcome(d), None)]
    # the undisturbed walk's tracking targets are reported, not judged: under the push the issue asks for survival
    rows += [(f"{name} (undisturbed walk's target)" if i < 3 else name, text, met if i == 3 else None)
             for i, (name, text, met) in enumerate(targets(robot, d))]
    pushed = pushed_tracking(d, onset)
    mm = {k: f"{v * 1e3:.2f}" if v >= 0 else "none" for k, v in pushed.items()}  # -1: no such sample
    rows += [(f"tracking from the push's onset on (t_k ≥ {onset:g} s, before a fall)",
              f"ss rms {mm['ss_rms']} mm, max ss {mm['ss_max']}, ds {mm['ds_max']} mm", None),
             ("measured ZMP inside the support polygon", f"{float(d['zmp_inside_fraction']):.3f}", None),
             ("w the MPC was told (compensated), largest w_y while measured", f"{told.max():.3f} m/s²" if told.size else "-", None),
             ("largest torques / limit", ", ".join(f"{names[k]} {tq[k]:.2f} / {limits[k]:g} N m" for k in top), None)]
    return rows


def run_push(args) -> int:
    """--push: per robot one vmapped batch of push_instances; push_summary.md and files; exit status."""
    import jax
    import mujoco
    import numpy as np

    from ismpc_jax.sim import model, options

    out = args.out / NAME
    out.mkdir(parents=True, exist_ok=True)
    names = [f"{s}/{m}" for s in args.schemes for m in MODES]
    lines = [f"# MJX walks under Fig. 7.4's lateral push (issue 12): {args.duration:g} s, {args.dtype}, "
             f"{jax.devices()[0].platform}", "",
             f"Fig. 7.4's push (experiments/mjx_fig7_4_push.py): the thesis's {fig4.FORCE} N on its {common.THESIS_MASS} kg "
             f"NAO (w = {fig4.FORCE / common.THESIS_MASS:.3f} m/s²) " + ("scaled to each model's mass" if args.push_equivalence == "w" else
             "(VARIANT) scaled to each model's mass and by the thesis's z̄_c 0.33 m / the walk's (the thesis's ZMP shift "
             "w/η²)") + ", along +y through the "
             f"whole-body CoM, from {args.push_onset:g} s rising over {fig4.RAMP} s, then constant to the end; the MPC is "
             f"told {fig4.TOLD:.0%} of w (robust.compensation \"known\"). Nominal: r = 0; restricted: "
             + ("the thesis's " if args.restriction_slope == fig4.R_THESIS else "(VARIANT, --restriction-slope) ")
             + f"r = {args.restriction_slope:g} m/s, Δ_max = {fig4.DMAX} m/s², saturated at d/2; restricted_77: (7.7)'s largest linear "
             "r = d/(2 T_c). The walk configs' own parameters "
             "(ZMP box, timing, z̄_c, footsteps generated from the reference velocity), not Sect. 7.6's: an analogue of Fig. 7.4, not a "
             "reproduction. Verdict: the restricted feedback walks survive; the rest reported.", ""]
    failed = []
    for robot in args.robots:
        cfg, opts = options.load(ROOT / CONFIGS[robot])
        gain = float(opts.feedback_gain)
        mass = common.model_mass(robot)
        mj = model.load_mj_model(robot)
        actuators = [mujoco.mj_id2name(mj, mujoco.mjtObj.mjOBJ_ACTUATOR, i) for i in range(mj.nu)]
        limits = [float(abs(mj.actuator_forcerange[i, 1])) if mj.actuator_forcelimited[i] else float("inf")
                  for i in range(mj.nu)]
        force_y = push_force(robot, float(cfg.robot.com_height), args.push_equivalence)
        slopes = {s: scheme_slope(s, cfg, args.restriction_slope) for s in args.schemes}
        runs, walls = common.run(push_instances(robot, gain, args.push_onset, force_y, slopes), ROOT / CONFIGS[robot],
                                 args.duration)
        wall = sum(walls.values())
        np.savez_compressed(out / f"push_trace_{robot}.npz", **{f"{n.replace('/', '_')}__{k}": np.asarray(v)
                                                                 for n, d in runs.items() for k, v in d.items()
                                                                 if k.startswith("record_")})
        summaries = {n: {k: np.asarray(v).tolist() for k, v in d.items() if not k.startswith("record_") and k != "config"}
                     for n, d in runs.items()}
        record = {"robot": robot, "config": CONFIGS[robot], "duration_s": args.duration, "dtype": args.dtype,
                  "model_mass_kg": mass, "force_y_N": force_y,
                  "push_equivalence": args.push_equivalence, "w_true_m_s2": force_y / mass, "onset_s": args.push_onset,
                  "ramp_s": fig4.RAMP, "told": fig4.TOLD, "delta_max": fig4.DMAX, "schemes_r": slopes,
                  "feedback_gains": [0.0, gain], "wall_time_s_compile_included": wall, "instances": names,
                  "summaries": summaries, "tracking_from_onset": {n: pushed_tracking(runs[n], args.push_onset) for n in names},
                  "configs": {n: runs[n]["config"] for n in names}}
        (out / f"push_summary_{robot}.json").write_text(json.dumps(record, indent=1) + "\n")
        lines += [f"## {LABELS[robot]} ({CONFIGS[robot]}, model {mass:.2f} kg: {force_y:.2f} N, w "
                  f"{force_y / mass:.3f} m/s², ZMP shift w/η² {force_y / mass * cfg.robot.com_height / cfg.robot.gravity * 1e3:.1f} mm; "
                  f"d_z {cfg.robot.zmp_box_x:g} × {cfg.robot.zmp_box_y:g} m, z̄_c {cfg.robot.com_height:g} m, "
                  f"feedback gain {gain:g}; wall {wall:.0f} s with compile)", "",
                  "| | " + " | ".join(f"{s} (r {slopes[s]:.4g}), {m}" for s in args.schemes for m in MODES) + " |", "|---" * (len(names) + 1) + "|"]
        rows = [push_rows(robot, runs[n], actuators, limits, args.push_onset) for n in names]
        for j in range(len(rows[0])):
            cells = [r[j][1] + ("" if r[j][2] is None else f", **{'MET' if r[j][2] else 'MISSED'}**") for r in rows]
            lines.append(f"| {rows[0][j][0]} | " + " | ".join(cells) + " |")
        lines.append("")
        failed += [f"{robot} {n}: {common.outcome(runs[n])}" for n in names
                   if n.startswith("restricted") and n.endswith(MODES[1]) and not common.survived(runs[n])]
        print("\n".join(lines[-(len(rows[0]) + 4):]), flush=True)
    lines.append("Verdict (the restricted feedback walks survive): " + ("MET" if not failed else "MISSED: " + "; ".join(failed)))
    (out / "push_summary.md").write_text("\n".join(lines) + "\n")
    print(lines[-1])
    return 0 if not failed else 1


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--robots", nargs="+", choices=tuple(CONFIGS), default=list(CONFIGS))
    p.add_argument("--duration", type=float, default=10.0, help="simulated time [s] (issue 12: 10)")
    p.add_argument("--dtype", choices=("float32", "float64"), default="float32")
    p.add_argument("--out", type=Path, default=ROOT / "results")
    p.add_argument("--push", action="store_true", help="under Fig. 7.4's lateral push, nominal and restricted")
    p.add_argument("--push-onset", type=float, default=fig4.ONSET, help="--push: the push's start [s] (Fig. 7.4: 2.5)")
    p.add_argument("--schemes", nargs="+", choices=SCHEMES, default=list(SCHEMES[:2]),
                   help="--push: nominal (r = 0), restricted (the thesis's r = 0.071), restricted_77 ((7.7)'s d/(2 T_c))")
    p.add_argument("--push-equivalence", choices=("w", "zmp"), default="w",
                   help="--push: keep the thesis's w = F/m (default) or, a VARIANT, its ZMP shift F z̄_c/(m g)")
    p.add_argument("--restriction-slope", type=float, default=fig4.R_THESIS,
                   help="--push: the restricted scheme's r [m/s] (default the thesis's 0.071; another is a VARIANT)")
    args = p.parse_args(argv)
    if not 0 < args.restriction_slope < float("inf"):
        p.error(f"--restriction-slope = {args.restriction_slope}: must be > 0 and finite [m/s]")
    import jax

    if args.dtype == "float64":
        jax.config.update("jax_enable_x64", True)
    if args.push:
        return run_push(args)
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
