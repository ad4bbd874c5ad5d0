"""Issue 12: why the MJX observer run of tests/test_sim_robust.py loses its MPC under a 3 N lateral force.

The test's scenario (configs/mjx_nao_robust.toml, ``robust.compensation = "observer"``, fixed footsteps, open loop,
a lateral force on the torso from 0.2 s rising over 0.5 s), vmapped over variants (config overrides: observer
poles, ZMP box) × force {0, F} in ONE compiled program (the poles and the box are traced fields). Prints per run:

- fall, MPC failure time and the QP status at the failure (3: primal infeasible);
- the test's statistics: samples from 1.5 s while the MPC runs, mean ŵ there, ŵ_y / (F/m);
- per 0.3 s window: the w that the measured state implies in the LIP of (7.4), ẍ_c − η² (x_c − x_z) with the
  measured CoP as x_z (ẍ_c: central differences of the measured CoM velocity), the observer's ŵ_y, the measured
  minus the MPC's x_z, and ŵ_y / η², the shift of x_u that compensating ŵ asks of (7.3), beside d_z/2.

Writes <out>/mjx_observer_issue12_<observer_zmp>.{md,npz}.

    python experiments/mjx_observer_issue12.py [--duration 2.5] [--force 3.0] [--observer-zmp measured] [--out results] \
        [--variant '{"robust.observer_poles": [-2, -2.5, -3, -3.5, -20]}' ...]
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import jax
import numpy as np

jax.config.update("jax_enable_x64", True)  # as the test suite runs

from ismpc_jax import config, lip  # noqa: E402
from ismpc_jax.sim import options, rollout  # noqa: E402

import mjx_robust  # noqa: E402  (experiments/ is the script's folder: the torso's lever)

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / "configs" / "mjx_nao_robust.toml"
# the config's poles, slower and faster ones, the LIP experiments' (thesis-scale) ones
VARIANTS = [{"robust.observer_poles": p} for p in (
    [-2.0, -2.5, -3.0, -3.5, -20.0], [-1.0, -1.25, -1.5, -1.75, -20.0], [-1.5, -1.75, -2.0, -2.25, -20.0],
    [-3.0, -3.5, -4.0, -4.5, -20.0], [-6.0, -6.5, -7.0, -7.5, -20.0], [-20.0, -21.0, -22.0, -23.0, -24.0],
    [-2.0, -2.5, -3.0, -3.5, -5.0], [-2.0, -2.5, -3.0, -3.5, -60.0])]
WINDOWS = [(0.2, 0.5), (0.5, 0.8), (0.8, 1.1), (1.1, 1.4), (1.4, 1.7), (1.7, 2.0), (2.0, 2.3), (2.3, 2.6),
           (2.6, 2.9), (2.9, 3.2), (3.2, 3.5), (3.5, 3.8), (3.8, 4.1)]


def run(variants: list[dict], force: float, duration: float, observer_zmp: str):
    """(mass [kg], η² [1/s²], per-run d_z [m] (R,), records as numpy) for variants × force {0, F}, one program."""
    cfg0, opts = options.load(str(CONFIG))
    opts = options.from_dict({"observer_zmp": observer_zmp}, base=opts)
    base = config.override(cfg0, {"simulation.duration": duration, "robust.compensation": "observer",
                                  "footstep_placement.automatic": False})
    rb = rollout.robot("nao")
    cfgs, ops = [], []
    for v in variants:
        for f in (0.0, force):
            cfgs.append(config.override(base, v))
            ops.append(options.from_dict({"force_constant": [0.0, f], "force_onset": 0.2, "force_ramp": 0.5}, base=opts))
    fn = jax.jit(jax.vmap(lambda c, o: rollout.rollout(rb, c, o)))
    t0 = time.time()
    res = jax.tree.map(np.asarray, fn(config.stack(cfgs), options.stack(ops)))
    print(f"{len(cfgs)} rollouts of {duration:g} s, compile + run {time.time() - t0:.0f} s wall", flush=True)
    eta2 = float(lip.eta(base.robot.com_height, base.robot.gravity)) ** 2
    box = np.array([float(c.robot.zmp_box_y) for c in cfgs])
    return float(np.sum(np.asarray(rb.model.body_mass))), eta2, box, res


def implied_w(t: np.ndarray, s: np.ndarray, eta2: float) -> np.ndarray:
    """(K, 2) [m/s²] ẍ_c − η² (x_c − x_z) of the measured (x_c, ẋ_c, x_z) per axis s (K, 2, 3)."""
    return np.gradient(s[:, :, 1], t, axis=0) - eta2 * (s[:, :, 0] - s[:, :, 2])


def report(variants, force, mass, eta2, box, res) -> list[str]:
    """Markdown lines: one block per run."""
    r, s = res.record, res.summary
    lever = mjx_robust.lever_ratio("nao", r.qpos[1, r.time.shape[1] // 4])  # the first forced run, at a quarter of its duration
    lines = [f"m = {mass:.3f} kg, F = {force:g} N, F/m = {force / mass:.3f} m/s², η² = {eta2:.2f} 1/s²; the torso's "
             f"CoM is {lever:.2f} times as high as the robot's: the LIP-equivalent w of the force, (F/m) h_torso/z_c, "
             f"is {lever * force / mass:.3f} m/s²", ""]
    for n in range(r.time.shape[0]):
        v, f = variants[n // 2], (0.0, force)[n % 2]
        t, ok = r.time[n], ~r.mpc_failed[n]
        fail = int(np.argmax(~ok)) if (~ok).any() else None
        status = int(r.mpc_status[n, fail]) if fail is not None else None
        win = (t >= 1.5) & ok
        wh = r.compensation[n, win].mean(axis=0) if win.any() else np.full(2, np.nan)
        ratio = f" ŵ_y/(F/m) {wh[1] / (f / mass):.2f}" if f else ""
        lines.append(f"### {json.dumps(v)}, F = {f:g} N")
        lines.append(f"fallen {bool(s.fallen[n])}, MPC failed at {float(s.mpc_failed_time[n]):.2f} s (status {status}); "
                     f"from 1.5 s: {int(win.sum())} samples, mean ŵ ({wh[0]:.3f}, {wh[1]:.3f}) m/s²{ratio}; "
                     f"d_z/2 η² = {box[n] / 2 * eta2:.2f} m/s²")
        lines.append("")
        lines.append("| window [s] | implied w_y [m/s²] | ŵ_y [m/s²] | ŵ_y/η² [mm] | CoP − MPC x_z, y [mm] |")
        lines.append("|---|---|---|---|---|")
        imp = implied_w(t, r.measured_state[n], eta2)
        off = r.measured_state[n, :, 1, 2] - r.mpc_state[n, :, 1, 2]
        for a, b in WINDOWS:
            m = (t >= a) & (t < b) & ok
            if m.sum() < 5:
                continue
            wy = r.compensation[n, m, 1].mean()
            lines.append(f"| {a:.1f}–{b:.1f} | {imp[m, 1].mean():.3f} | {wy:.3f} | {1e3 * wy / eta2:.1f} | {1e3 * off[m].mean():.1f} |")
        lines.append("")
    return lines


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=2.5)
    ap.add_argument("--force", type=float, default=3.0)
    ap.add_argument("--observer-zmp", default="measured", choices=options.OBSERVER_ZMPS, help="mjx.observer_zmp")
    ap.add_argument("--variant", action="append", type=json.loads, help="config overrides (JSON); repeatable")
    ap.add_argument("--out", type=Path, default=ROOT / "experiments" / "results")
    a = ap.parse_args()
    variants = a.variant or VARIANTS
    mass, eta2, box, res = run(variants, a.force, a.duration, a.observer_zmp)
    lines = report(variants, a.force, mass, eta2, box, res)
    print("\n".join(lines))
    a.out.mkdir(parents=True, exist_ok=True)
    name = f"mjx_observer_issue12_{a.observer_zmp}"
    (a.out / f"{name}.md").write_text(f"# Issue 12: the MJX observer under the test's force, mjx.observer_zmp = {a.observer_zmp}\n\n"
                                      "`python experiments/mjx_observer_issue12.py "
                                      f"--duration {a.duration:g} --force {a.force:g} --observer-zmp {a.observer_zmp}`"
                                      "\n\n" + "\n".join(lines) + "\n")
    np.savez_compressed(a.out / f"{name}.npz", variants=np.array([json.dumps(v) for v in variants]),
                        time=res.record.time, compensation=res.record.compensation, zmp=res.record.zmp,
                        measured_state=res.record.measured_state, mpc_state=res.record.mpc_state,
                        mpc_status=res.record.mpc_status, mpc_failed=res.record.mpc_failed,
                        fallen=res.summary.fallen, mpc_failed_time=res.summary.mpc_failed_time)


if __name__ == "__main__":
    main()
