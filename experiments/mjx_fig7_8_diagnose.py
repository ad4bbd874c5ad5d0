"""Why Fig. 7.8's observer loses its MPC: ŵ against the disturbance and the CoP error around the first single support.

Reads the .npz that ``experiments/mjx_fig7_8_pendulum.py`` saves (``results/mjx_fig7_8_pendulum/``) and prints, per
observer run, a markdown table over the sampled times around the first single support (up to the QP's failure):

- the measured CoP (ZMP) and the MPC's x_z on the sagittal axis and their difference, the CoP error;
- the observer's ŵ (the w the MPC compensated in (7.3));
- the w that the measured state itself implies in the LIP of (7.4), ẍ_c − η² (x_c − x_z), with ẍ_c the central
  difference of the measured CoM velocity: what the robot's own dynamics (the multibody beside the LIP) look like
  as a disturbance to the LIP;
- the true external disturbance: the pendulum's force on the hand as the LIP's w (``pendulum_motion``), 0 on the
  robot without the pendulum;
- ŵ_x / η², the ZMP shift that compensating ŵ asks of the stability constraint (7.3), beside the box's d/2.

    python experiments/mjx_fig7_8_diagnose.py results/mjx_fig7_8_pendulum/mjx_fig7_8_pendulum.npz [--runs A B …]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import mjx_fig7_8_pendulum as fig8  # noqa: E402

RUNS = ["pendulum_observer/com", "pendulum_0kg_observer/com", "pendulum_observer/open", "pendulum_0kg_observer/open",
        "pendulum_observer_slow/com", "pendulum_0kg_observer_slow/com"]


def load(path: Path) -> dict[str, dict[str, np.ndarray]]:
    """The runs of a figure's .npz ('<run with / as _>__<field>' keys) as {run name with '/': {field: array}}."""
    runs: dict[str, dict[str, np.ndarray]] = {}
    with np.load(path) as z:
        for key in z.files:
            run, field = key.split("__", 1)
            head, _, feedback = run.rpartition("_")  # '<instance>_<feedback>': the feedback label has no '_'
            runs.setdefault(f"{head}/{feedback}", {})[field] = z[key]
    return runs


def implied_w(d, eta2: float) -> np.ndarray:
    """(K, 2) [m/s²] the w of (7.4) that the measured state implies, ẍ_c − η² (x_c − x_z) (ẍ_c: central differences)."""
    t = np.asarray(d["record_time"])
    s = np.asarray(d["record_measured_state"])  # (K, 2, 3) per axis (x_c, ẋ_c, x_z)
    accel = np.gradient(s[:, :, 1], t, axis=0)
    return accel - eta2 * (s[:, :, 0] - s[:, :, 2])


def first_single_support(d) -> float:
    """Start [s] of the first planned single support."""
    t, ds = np.asarray(d["record_time"]), np.asarray(d["record_double_support"]).astype(bool)
    return float(t[np.argmax(~ds)])


def carries_pendulum(d, robot: str = "nao") -> bool:
    """Whether the run carried the pendulum: its recorded posture has the two hinges more than the bare robot's."""
    import mujoco

    from ismpc_jax.sim import mjcf

    return np.asarray(d["record_qpos"]).shape[1] > mujoco.MjModel.from_xml_string(mjcf.mjcf(robot)).nq


def snapshot(d, eta2: float, times) -> list[dict[str, float]]:
    """Per sampled time nearest each of ``times`` [s]: t, CoP x measured and the MPC's, ŵ, implied w, true w."""
    t = np.asarray(d["record_time"])
    w_imp = implied_w(d, eta2)
    if carries_pendulum(d):
        motion = fig8.pendulum_motion(d)
        true = np.stack([np.interp(t, motion["time"], motion["w"][:, i]) for i in range(2)], axis=1)
    else:
        true = np.zeros((len(t), 2))
    rows = []
    for k in sorted({int(np.argmin(abs(t - x))) for x in times}):
        meas, mpc = d["record_measured_state"][k], d["record_mpc_state"][k]
        rows.append(dict(t=t[k], cop=meas[0, 2], mpc_zmp=mpc[0, 2], w_hat=d["record_compensation"][k],
                         box=(d["record_box_center"][k, 0], d["record_box_half"][k, 0]),
                         implied=w_imp[k], true=true[k], failed=bool(d["record_mpc_failed"][k])))
    return rows


def table(name: str, d, eta2: float) -> list[str]:
    """Markdown: the run's rows from 0.05 s before the first single support to 0.15 s after it (to a failure within
    0.3 s of it, and one period beyond)."""
    start = first_single_support(d)
    failed = float(d["mpc_failed_time"])
    end = failed + 0.011 if 0 <= failed < start + 0.3 else start + 0.15
    rows = snapshot(d, eta2, np.arange(start - 0.05, end, 0.01))
    lines = [f"**{name}** (first single support from {start:.2f} s; "
             f"{'MPC failed at %.2f s' % failed if failed >= 0 else 'MPC feasible'}; "
             f"{'with' if carries_pendulum(d) else 'without'} the pendulum)", "",
             "| t [s] | MPC's box x [mm] | CoP x measured [mm] | MPC's x_z [mm] | CoP error x [mm] | ŵ_x | ŵ_y "
             "| implied w_x | implied w_y | true w_x | true w_y | ŵ_x/η² [mm] |",
             "|---:|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for r in rows:
        lines.append(f"| {r['t']:.2f}{' (failed)' if r['failed'] else ''} | {r['box'][0] * 1e3:.0f} ± "
                     f"{r['box'][1] * 1e3:.0f} | {r['cop'] * 1e3:.1f} | "
                     f"{r['mpc_zmp'] * 1e3:.1f} | {(r['cop'] - r['mpc_zmp']) * 1e3:+.1f} | {r['w_hat'][0]:+.3f} | "
                     f"{r['w_hat'][1]:+.3f} | {r['implied'][0]:+.3f} | {r['implied'][1]:+.3f} | {r['true'][0]:+.3f} | "
                     f"{r['true'][1]:+.3f} | {r['w_hat'][0] / eta2 * 1e3:+.1f} |")
    return lines


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("npz", type=Path)
    p.add_argument("--runs", nargs="*", default=RUNS)
    p.add_argument("--com-height", type=float, default=0.33)
    args = p.parse_args(argv)
    runs = load(args.npz)
    eta2 = 9.81 / args.com_height
    out = [f"w in m/s²; η² = g / z̄_c = {eta2:.2f} 1/s²; 'implied' = ẍ_c − η² (x_c − x_z) of the measured state; "
           "'true' = the pendulum's force on the hand as the LIP's w (0 without it).", ""]
    for name in args.runs:
        if name in runs:
            out += table(name, runs[name], eta2) + [""]
    print("\n".join(out))


if __name__ == "__main__":
    main()
