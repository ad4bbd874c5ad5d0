"""MJX analogues of Figs 7.4–7.7: push, slope, unknown constant force, sinusoidal force; nominal vs robust and observer.

Config: configs/mjx_nao_robust.toml (the NAO walk of mjx_nao_walk.toml with d_z = 0.06 m, 6 s, open loop).
The four scenarios (``SCENARIOS``, [mjx] overrides) act laterally (+y), where the MJX NAO's support is
narrowest relative to the planned ZMP:

- push (Fig. 7.4): a constant lateral push of 6.5 N (w = 1.23 m/s²) from 2 s, rising over 2 s;
- slope (Fig. 7.5): gravity tilted by 0.09 rad, downhill towards +y (w = g sin 0.09 = 0.88 m/s²);
- constant (Fig. 7.6): an unknown constant lateral force of 6.5 N from 1 s, rising over 2 s;
- sinusoid (Fig. 7.7): the thesis's F = 2 + 3.8 sin 0.45πt N scaled by 1.5, on x and y, from 1 s, rising over 2 s.

Schemes (``SCHEMES``, config overrides): nominal (no compensation), robust (the known w of the force or slope in
(7.3)/(7.4) with the saturated ZMP restriction (7.8), r from Prop. 7 with Δ_max = 0.12 m/s²: the w told at t_k
is held over the prediction while the true one ramps), observer (ŵ of Sect. 7.5 from the measured CoM and ZMP,
with the same restriction), and observer_unrestricted (as in the thesis, no restriction: reported, not
asserted; in MJX its MPC fails as ŵ rises, see results). Each scheme is one compiled rollout vmapped over the four
scenarios. Outcome (exit 1 otherwise), the thesis's qualitative outcome under settings of our own (the forces,
the 0.06 m box, the restriction on the observer scheme and the MJX robot differ from Sect. 7.6, so this is an
analogue, and it prints "outcome: met", never REPRODUCED): nominal loses balance or its MPC in every scenario;
robust survives push and slope; observer survives the constant and the sinusoidal force, and its ŵ tracks
the constant force's LIP-equivalent w (mean over the last 2 s within 25 %): the force acts at the torso's
centre of mass, h_torso above the floor, so its moment moves the ZMP as w = (F/m) h_torso / z̄_c would
(h_torso / z̄_c ≈ 1.43 for the MJX NAO).

Writes results/mjx_robust/{mjx_robust.png, mjx_robust.npz, mjx_robust.md, config_<scheme>.toml}.

    python experiments/mjx_robust.py [--out results]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / "configs" / "mjx_nao_robust.toml"
NAME = "mjx_robust"

SCENARIOS = {
    "push": dict(force_constant=[0.0, 6.5], force_onset=2.0, force_ramp=2.0),
    "slope": dict(slope=0.09, slope_direction=np.pi / 2),
    "constant": dict(force_constant=[0.0, 6.5], force_onset=1.0, force_ramp=2.0),
    "sinusoid": dict(force_constant=[3.0, 3.0], force_amplitude=[5.7, 5.7], force_frequency=0.45 * np.pi,
                     force_onset=1.0, force_ramp=2.0),
}
# robust: the known w with the saturated restriction of Fig. 7.4's config (r from Prop. 7); the w it is told is
# held over the prediction while the true one ramps, so Δ_max is about 10 % of w (as in the thesis: 0.08 of 0.71)
SCHEMES = {
    "nominal": {"robust.compensation": "none"},
    "robust": {"robust.compensation": "known", "robust.restriction": "saturated", "robust.slope_rule": "prop7",
               "robust.disturbance_range": 0.12, "robust.tail_velocity_max": 0.5},
    "observer": {"robust.compensation": "observer", "robust.restriction": "saturated", "robust.slope_rule": "prop7",
                 "robust.disturbance_range": 0.12, "robust.tail_velocity_max": 0.5},
    # the thesis's observer runs without restriction; in MJX it loses its MPC so (reported, not asserted)
    "observer_unrestricted": {"robust.compensation": "observer"},
}
MUST_SURVIVE = {"robust": ("push", "slope"), "observer": ("constant", "sinusoid")}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--config", type=Path, default=CONFIG)
    p.add_argument("--out", type=Path, default=ROOT / "results")
    args = p.parse_args(argv)

    import jax

    jax.config.update("jax_enable_x64", True)
    from ismpc_jax import config
    from ismpc_jax.sim import options, plots, rollout

    base_cfg, base_opts = options.load(args.config)
    out = args.out / NAME
    out.mkdir(parents=True, exist_ok=True)
    rb = rollout.robot(base_cfg.robot.name)
    mass = float(np.sum(np.asarray(rb.model.body_mass)))
    names = list(SCENARIOS)
    batch = options.stack([options.from_dict(SCENARIOS[n], base=base_opts) for n in names])
    arrays, results, log = {}, {}, []
    for scheme, changes in SCHEMES.items():
        cfg = config.override(base_cfg, changes)
        (out / f"config_{scheme}.toml").write_text(options.to_toml(cfg, base_opts))
        t0 = time.perf_counter()
        run = jax.jit(jax.vmap(lambda o, cfg=cfg: rollout.rollout(rb, cfg, o)))
        result = jax.block_until_ready(run(batch))
        wall = time.perf_counter() - t0
        log.append(f"{scheme}: {len(names)} scenarios in {wall:.0f} s (compile included)")
        print(log[-1], file=sys.stderr, flush=True)
        results[scheme] = result
        for k, v in rollout.to_numpy(result).items():
            arrays[f"{scheme}__{k}"] = v

    def outcome(scheme, k):
        s = results[scheme].summary
        return dict(survived=bool(s.survived[k]), fallen=bool(s.fallen[k]), fall_time=float(s.fall_time[k]),
                    mpc_failed=bool(s.mpc_failed[k]), mpc_failed_time=float(s.mpc_failed_time[k]),
                    inside=float(s.zmp_inside_fraction[k]))

    # ŵ against the true w of the constant force, over the last 2 s
    k_const = names.index("constant")
    rec = results["observer"].record
    t = np.asarray(rec.time)[k_const]
    late = t >= t[-1] - 2.0
    w_hat = np.asarray(rec.compensation)[k_const][late].mean(axis=0)
    # the force acts at the torso's centre of mass, above the robot's: its moment shifts the ZMP as a LIP
    # disturbance w = (F/m) h_torso / z_c would (the observer sees that); h from the run's own posture
    lever = lever_ratio(base_cfg.robot.name, np.asarray(rec.qpos)[k_const][len(t) // 2])
    w_true = lever * np.asarray(SCENARIOS["constant"]["force_constant"]) / mass
    tracking = float(np.linalg.norm(w_hat - w_true) / np.linalg.norm(w_true))

    checks = []
    for k, n in enumerate(names):
        checks.append((f"nominal loses balance or its MPC ({n})", not outcome("nominal", k)["survived"]))
    for scheme, must in MUST_SURVIVE.items():
        for n in must:
            checks.append((f"{scheme} survives ({n})", outcome(scheme, names.index(n))["survived"]))
    checks.append((f"observer's ŵ tracks the constant force's LIP-equivalent w within 25 % ({tracking:.1%})", tracking <= 0.25))

    poles = ", ".join(f"{p:g}" for p in np.asarray(base_cfg.robust.observer_poles))
    lines = ["# MJX analogues of Figs 7.4–7.7 (NAO-like, 6 s, open loop)", "",
             f"Config {args.config.name}; model mass {mass:.2f} kg; observer poles [{poles}] 1/s; scenarios "
             + "; ".join(f"{n}: {SCENARIOS[n]}" for n in names) + ".",
             "", "| scenario | scheme | survived | fall [s] | MPC failed [s] | ZMP inside |", "|---|---|---|---:|---:|---:|"]
    for k, n in enumerate(names):
        for scheme in SCHEMES:
            o = outcome(scheme, k)
            lines.append(f"| {n} | {scheme} | {'yes' if o['survived'] else 'no'} | "
                         f"{o['fall_time']:.2f} | {o['mpc_failed_time']:.2f} | {o['inside']:.3f} |".replace("-1.00", "–"))
    lines += ["", f"Observer, constant force: mean ŵ over the last 2 s = ({w_hat[0]:.3f}, {w_hat[1]:.3f}) m/s², "
              f"LIP-equivalent w of the torso force = ({w_true[0]:.3f}, {w_true[1]:.3f}) m/s² "
              f"(F/m × h_torso/z_c, lever ratio {lever:.3f}).", ""]
    lines += [f"- {'met' if ok else 'NOT met'}: {text}" for text, ok in checks]
    lines += [""] + [f"- {x}" for x in log]
    text = "\n".join(lines) + "\n"
    (out / f"{NAME}.md").write_text(text)
    np.savez_compressed(out / f"{NAME}.npz", scenarios=np.array(names), mass=mass, **arrays)
    plots.save(_figure(results, names, mass), out / f"{NAME}.png")
    print(text)
    ok = all(c for _, c in checks)
    print("outcome:", "met" if ok else "NOT met")
    return 0 if ok else 1


def lever_ratio(robot: str, qpos: np.ndarray) -> float:
    """Height of the torso's (pelvis body's) centre of mass over the whole-body CoM height at posture qpos."""
    import mujoco

    from ismpc_jax.sim import model

    m = model.load_mj_model(robot)
    d = mujoco.MjData(m)
    d.qpos[:] = qpos
    mujoco.mj_kinematics(m, d)
    mujoco.mj_comPos(m, d)
    pelvis = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "pelvis")
    return float(d.xipos[pelvis][2] / d.subtree_com[0][2])


def _figure(results, names, mass):
    """Per scenario: the measured lateral CoM of each scheme (top) and the compensated w against the true one (bottom)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(4 * len(names), 6), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(2, len(names), squeeze=False)
    colors = {"nominal": "tab:red", "robust": "tab:blue", "observer": "tab:green", "observer_unrestricted": "tab:olive"}
    for k, n in enumerate(names):
        top, bottom = axes[0, k], axes[1, k]
        for scheme, result in results.items():
            rec = result.record
            t, valid = np.asarray(rec.time)[k], np.asarray(rec.valid)[k].astype(bool)
            top.plot(t[valid], np.asarray(rec.com)[k][valid, 1], color=colors[scheme], lw=1.0, label=scheme)
            fall = float(result.summary.fall_time[k])
            if fall >= 0:
                top.axvline(fall, color=colors[scheme], ls=":", lw=1.0)
            if scheme != "nominal":
                bottom.plot(t, np.asarray(rec.compensation)[k][:, 1], color=colors[scheme], lw=1.0, label=f"{scheme}: w used (y)")
        rec = results["nominal"].record
        bottom.plot(np.asarray(rec.time)[k], np.asarray(rec.force)[k][:, 1] / mass, color="k", ls="--", lw=0.8,
                    label="force / m (y)")
        top.set_title(n)
        top.set_xlabel("t [s]")
        top.set_ylabel("measured CoM y [m]")
        bottom.set_xlabel("t [s]")
        bottom.set_ylabel("w [m/s²]")
        top.legend(fontsize=7)
        bottom.legend(fontsize=7)
    return fig


if __name__ == "__main__":
    sys.exit(main())
