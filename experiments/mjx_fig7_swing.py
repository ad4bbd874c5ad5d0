"""Ch. 7's MJX runs with the swing-sole correction off and on: the CoP jump at the first single support, ŵ_x, the end.

Config: configs/mjx_nao_ch7.toml (Sect. 7.6 on the MJX NAO-like model); the thesis's observer (Sect. 7.5, poles
−20 … −24 1/s, no restriction) or Fig. 7.4's known-w runs, at feedback gain 0.1, with ``mjx.swing_attitude_feedback`` /
``mjx.swing_position_feedback`` set per run (docs/mjx_models.md#swing-landing): "off" 0 / 0 (the inner loop of the
first Ch. 7 runs), "on" 1 / 0.5 (the NAO-like and HRP-4-like walks'). The options are traced, so off and on share one
compiled program. Runs (each off and on):

- undisturbed: no force (Fig. 7.8's control without the pendulum);
- constant: Fig. 7.6's force, 3.8 N × 5.3 / 4.5 along +x through the CoM, fading in over 1 s from 1 s (the thesis's
  timing, mjx_fig7_6_observer_constant.py);
- varying: Fig. 7.7's force from 1 s (mjx_fig7_7_observer_varying.py);
- pendulum: Fig. 7.8's 0.2 kg pendulum on the arm (mjx_fig7_8_pendulum.py), in a second compiled program (the
  model carrying it);
- push_nominal, push_robust: Fig. 7.4's nominal and restricted (r = 0.071) runs in the ``known`` program (a third),
  the push from ``--push-onset`` (default 0.5 s, the reduced size's; the thesis's 2.5 s);
- slope_nominal, slope_robust: Fig. 7.5's nominal and restricted (r of (7.21)) runs on the 2.3° ramp (``known``).

``--scenarios`` picks (default the first three: one compiled program).

Per run: the measured CoP minus the MPC's x_z on the sagittal axis at the first single support (its largest value
over the first 0.1 s of it), the peak ŵ_x while the MPC holds (the known-w runs: the w they are told) and its ZMP shift ŵ_x / η² (beside the box's margin
ahead of the MPC's x_z at that time), the first failure. A diagnosis, not a figure: no verdict, exit 0. Writes
results/mjx_fig7_swing/{mjx_fig7_swing.md, .npz, config_*.toml}; the .npz reads with mjx_fig7_8_diagnose.py's
``load``/``table``.

    python experiments/mjx_fig7_swing.py [--out results] [--duration 3] [--scenarios undisturbed constant varying pendulum]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import mjx_fig7_4_push as fig4  # noqa: E402
import mjx_fig7_5_slope as fig5  # noqa: E402
import mjx_fig7_6_observer_constant as fig6  # noqa: E402
import mjx_fig7_7_observer_varying as fig7  # noqa: E402
import mjx_fig7_8_diagnose as diagnose  # noqa: E402
import mjx_fig7_8_pendulum as fig8  # noqa: E402
import mjx_fig7_common as common  # noqa: E402

NAME = "mjx_fig7_swing"
SWING = {"off": dict(swing_attitude_feedback=0.0, swing_position_feedback=0.0),
         "on": dict(swing_attitude_feedback=1.0, swing_position_feedback=0.5)}
WINDOW = 0.1  # [s] of the first single support over which the CoP error is taken


SCENARIOS = ("undisturbed", "constant", "varying", "pendulum", "push_nominal", "push_robust", "slope_nominal",
             "slope_robust")
PUSH_ONSET = 0.5  # [s] of the push scenarios by default: the reduced size's (mjx_fig7_all.py --reduced)


# the runs made with the correction off too: the constant force starts at 1 s, so up to then its run is the
# undisturbed one (the off runs' failure, 0.59 s, is before it); the pendulum is its own program
BASELINE = ("constant", "pendulum")


def instances(scale: float, scenarios=SCENARIOS[:3], baseline=BASELINE, step_height: float | None = None,
              push_onset: float = PUSH_ONSET) -> list[common.Instance]:
    """The runs of ``scenarios`` (the observer undisturbed, under Fig. 7.6's, 7.7's force, with Fig. 7.8's pendulum;
    Fig. 7.4's push) with the
    correction on, and those also in ``baseline`` with it off, named '<setting>_<scenario>/com' (feedback gain 0.1);
    ``step_height`` [m]: gait.step_height of every run (None: the config's); ``push_onset`` [s]: the push's start."""
    config = {} if step_height is None else {"gait.step_height": step_height}
    push = {i.name.split("/")[0]: i for i in fig4.instances(scale, onset=push_onset) + fig5.instances()}
    made = {"undisturbed": common.observer("undisturbed"),
            "constant": next(i for i in fig6.instances(scale) if i.program == "observer"),
            "varying": next(i for i in fig7.instances(scale) if i.program == "observer"),
            "pendulum": common.observer("pendulum", pendulum_mass=fig8.MASS, pendulum_length=fig8.LENGTH),
            **{name: push[name] for name in SCENARIOS[4:]}}
    runs = []
    for setting, swing in SWING.items():
        for scenario in scenarios:
            if setting == "off" and scenario not in baseline:
                continue
            i = made[scenario]
            mjx = {k: v for k, v in i.mjx.items() if k != "feedback_gain"}
            runs.append(common.Instance(f"{setting}_{scenario}/{common.VERDICT}", i.program, {**i.config, **config},
                                        {**mjx, **swing, "feedback_gain": common.FEEDBACK[common.VERDICT]}))
    return runs


def first_support(d, eta2: float) -> dict[str, float]:
    """The first single support's CoP error [m] (its largest over WINDOW), the peak ŵ_x [m/s²] while the MPC holds,
    its time [s], ŵ_x / η² [m] and the box's margin [m] ahead of the MPC's x_z then."""
    t = np.asarray(d["record_time"])
    start = diagnose.first_single_support(d)
    error = d["record_measured_state"][:, 0, 2] - d["record_mpc_state"][:, 0, 2]
    near = (t >= start) & (t < start + WINDOW) & d["record_valid"].astype(bool)
    held = d["record_valid"].astype(bool) & ~d["record_mpc_failed"].astype(bool)
    w = np.where(held, d["record_compensation"][:, 0], -np.inf)
    k = int(np.argmax(w))
    margin = d["record_box_center"][k, 0] + d["record_box_half"][k, 0] - d["record_mpc_state"][k, 0, 2]
    return dict(start=start, cop_error=float(error[near].max()) if near.any() else np.nan,
                w_peak=float(w[k]), w_time=float(t[k]), shift=float(w[k] / eta2), margin=float(margin))


def point_mass_zmp(d, robot: str = "nao", gravity: float = 9.81) -> dict[str, np.ndarray]:
    """The ZMP of the recorded motion with every body a point mass, Σ m_i ((z̈_i + g) x_i − ẍ_i z_i) / Σ m_i (z̈_i + g)
    (accelerations: central differences of the recorded postures, 10 ms apart; the links' rotational inertia left
    out; g vertical, so on a tilted-gravity ramp run only approximate), and per body its part minus its static share
    m_i x_i / M: ``time`` (K,) [s], ``zmp`` (K,) [m] on x,
    ``excess`` (K, nbody) [m], ``body_accel`` (K, nbody, 3) [m/s²], ``com_accel`` (K, 3) [m/s²], ``names``."""
    import mujoco

    from ismpc_jax.sim import mjcf

    m = mujoco.MjModel.from_xml_string(mjcf.mjcf(robot))
    data = mujoco.MjData(m)
    qpos = np.asarray(d["record_qpos"])[:, :m.nq]  # the robot's own joints (a carried pendulum's hinges are last)
    t = np.asarray(d["record_time"]) + (d["record_time"][1] - d["record_time"][0])  # qpos is at the period's end
    pos = np.empty((len(qpos), m.nbody, 3))
    for k, q in enumerate(qpos):
        data.qpos[:] = q
        mujoco.mj_kinematics(m, data)
        pos[k] = data.xipos
    accel = np.gradient(np.gradient(pos, t, axis=0), t, axis=0)
    mass = np.asarray(m.body_mass)
    load = (mass * (accel[..., 2] + gravity)).sum(axis=1, keepdims=True)
    part = mass * ((accel[..., 2] + gravity) * pos[..., 0] - accel[..., 0] * pos[..., 2]) / load
    static = mass * pos[..., 0] / mass.sum()
    names = [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, i) for i in range(m.nbody)]
    return dict(time=t, zmp=part.sum(axis=1), excess=part - static, body_accel=accel,
                com_accel=(mass[:, None] * accel).sum(axis=1) / mass.sum(), names=names)


def lift_off(name: str, d) -> list[str]:
    """Markdown: at the largest CoP error of the first single support, the measured CoP, the ideal ZMP of the commanded
    motion, the point-mass ZMP of the recorded motion and the bodies that move it most."""
    t = np.asarray(d["record_time"])
    start = diagnose.first_single_support(d)
    error = d["record_measured_state"][:, 0, 2] - d["record_mpc_state"][:, 0, 2]
    near = np.flatnonzero((t >= start) & (t < start + WINDOW))
    k = int(near[np.argmax(error[near])])
    pm = point_mass_zmp(d)
    j = int(np.argmin(abs(pm["time"] - t[k])))
    top = np.argsort(-abs(pm["excess"][j]))[:3]
    parts = ", ".join(f"{pm['names'][i]} {pm['excess'][j, i] * 1e3:+.1f} mm (ẍ {pm['body_accel'][j, i, 0]:+.2f} m/s²)"
                      for i in top)
    return [f"- {name}, t = {t[k]:.2f} s: measured CoP x {d['record_zmp'][k, 0] * 1e3:.1f} mm, the commanded motion's "
            f"ideal ZMP {d['record_ideal_zmp'][k, 0] * 1e3:.1f} mm, the MPC's x_z {d['record_mpc_state'][k, 0, 2] * 1e3:.1f}"
            f" mm; point-mass ZMP of the recorded motion at {pm['time'][j]:.2f} s {pm['zmp'][j] * 1e3:.1f} mm, the CoM's"
            f" ẍ {pm['com_accel'][j, 0]:+.2f} m/s²; beyond their static share: {parts}"]


def write(runs, walls, out: Path, start: float, duration: float, step_height: float, com_height: float = 0.33) -> str:
    """The comparison table, the lift-off's decomposition and, per run, the diagnosis table around its first single
    support; (text)."""
    eta2 = 9.81 / com_height
    lines = ["# Ch. 7's MJX runs (feedback gain 0.1) with the swing-sole correction off and on", "",
             "The observer runs: Sect. 7.5's observer, poles −20 … −24, no restriction; the push_* and slope_* runs: "
             "their figure's known-w runs (the 'ŵ_x' columns are then the w they are told).", "",
             f"{duration:g} s per run, swing apex gait.step_height {step_height:g} m; off: swing_attitude_feedback 0, swing_position_feedback 0; on: 1, 0.5 "
             "(docs/mjx_models.md#swing-landing). CoP error = measured CoP x − the MPC's x_z, its largest over the "
             f"first {WINDOW:g} s of the first single support; ŵ_x peak while the MPC holds; its ZMP shift ŵ_x/η² "
             "beside the box's front margin ahead of the MPC's x_z at that time.", "",
             "| run | first SS from [s] | CoP error there [mm] | ŵ_x peak [m/s²] (at [s]) | ŵ_x/η² [mm] | margin [mm] "
             "| outcome |", "|---|---:|---:|---:|---:|---:|---|"]
    for name, d in runs.items():
        f = first_support(d, eta2)
        lines.append(f"| {name} | {f['start']:.2f} | {f['cop_error'] * 1e3:+.1f} | {f['w_peak']:+.3f} "
                     f"({f['w_time']:.2f}) | {f['shift'] * 1e3:+.1f} | {f['margin'] * 1e3:.1f} | "
                     f"{common.outcome(d)} |")
    lines += [""] + [f"- program {p}: {w:.0f} s (compile included)" for p, w in walls.items()]
    lines += ([f"- total {time.perf_counter() - start:.0f} s; wrote {out}"] if walls else
              [f"- written again from a saved .npz (--from-npz) into {out}: the run's wall times are in its log"])
    lines += ["",
              "## Where the CoP error comes from", ""]
    for name, d in runs.items():
        lines += lift_off(name, d)
    lines += ["", "## Around the first single support (mjx_fig7_8_diagnose.py's table)", ""]
    for name, d in runs.items():
        lines += diagnose.table(name, d, eta2) + [""]
    text = "\n".join(lines) + "\n"
    common.save(out, NAME, runs, text)
    return text


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", type=Path, default=common.ROOT / "results")
    p.add_argument("--duration", type=float, default=3.0, help="simulated time [s] (default 3)")
    p.add_argument("--baseline", nargs="*", choices=SCENARIOS, default=list(BASELINE),
                   help="the scenarios also run with the correction off (default constant pendulum)")
    p.add_argument("--step-height", type=float, default=None,
                   help="gait.step_height [m] of every run (default the config's 0.04; the preset nao's 0.02)")
    p.add_argument("--scenarios", nargs="+", choices=SCENARIOS, default=list(SCENARIOS[:3]),
                   help="which runs (default undisturbed constant varying; pendulum: a second compiled program)")
    p.add_argument("--push-onset", type=float, default=PUSH_ONSET, help="the push's start [s] (default 0.5; thesis 2.5)")
    p.add_argument("--from-npz", type=Path, default=None,
                   help="write the text again from a saved .npz (its config_*.toml beside it) instead of running")
    args = p.parse_args(argv)
    import jax

    from ismpc_jax.sim import options

    jax.config.update("jax_enable_x64", True)
    start = time.perf_counter()
    if args.from_npz is None:
        runs, walls = common.run(instances(common.force_scale(), args.scenarios, args.baseline, args.step_height,
                                           args.push_onset),
                                 duration=args.duration)
    else:
        runs, walls = diagnose.load(args.from_npz), {}
        for name, d in runs.items():
            d["config"] = (args.from_npz.parent / f"config_{name.replace('/', '_')}.toml").read_text()

    height = args.step_height if args.step_height is not None else options.load(common.CONFIG)[0].gait.step_height
    print(write(runs, walls, common.results_dir(args.out, NAME), start, args.duration, float(height)))


if __name__ == "__main__":
    main()
