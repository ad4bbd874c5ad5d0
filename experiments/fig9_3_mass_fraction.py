"""Fig. 9.3 in MJX: the two-mass scheme (AFP) over the secondary-mass fraction, one vmapped batch, NAO-like model.

Reads configs/mjx_nao_two_mass.toml and sweeps two_mass.secondary_mass_fraction (a traced field: one compile, one
``jax.vmap`` over the stacked configs) over 0, 5, …, 45 % (or --fractions). For each fraction, in single and in
double support (rms): (a) measured CoP − the predicted total ZMP (3.32), (b) ideal multibody ZMP of the commanded
motion − the same prediction. Finds the fraction where each is smallest and compares it with the model's actual
swing-leg mass fraction (one leg's bodies over the total, from the MJX model) and with the thesis's 30 %.
Writes results/fig9_3_mass_fraction/{fig9_3_mass_fraction.npz, fig9_3_mass_fraction.png, summary.json,
config.toml}; prints the verdict (CONFIRMED / NOT CONFIRMED with the measured reason). Exits 1 only when an
instance fails (a fall, an MPC failure).

    python experiments/fig9_3_mass_fraction.py [--duration 6] [--fractions 0,0.15,0.3,0.45] [--out results]
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import _common

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / "configs" / "mjx_nao_two_mass.toml"
FRACTIONS = tuple(round(0.05 * i, 2) for i in range(10))  # 0, 5, …, 45 %
THESIS_BEST = 0.30
NEAR = 0.05  # the best fraction "agrees" with a value within one sweep step either side (the grid's 5 %)
LEG_BODIES = ("hip_yaw_link", "hip_roll_link", "thigh", "shank", "ankle_link", "foot")


def swing_leg_fraction(mj_model) -> float:
    """One leg's mass over the robot's (the left leg's bodies; the model is symmetric)."""
    import mujoco

    names = [mujoco.mj_id2name(mj_model, mujoco.mjtObj.mjOBJ_BODY, i) for i in range(mj_model.nbody)]
    leg = sum(float(mj_model.body_mass[i]) for i, n in enumerate(names) if n and n.startswith("left_")
              and n[len("left_"):] in LEG_BODIES)
    return leg / float(mj_model.body_mass.sum())


def foot_equivalent_fraction(mj_model, qpos, support_side, double_support) -> float:
    """The point mass on the swing foot's path that moves the whole-body CoM as the swing leg does, over the total.

    With each swing-leg link i at p_hip + α_i (p_foot − p_hip), Σ m_i p_i = (m_leg − m_eff) p_hip + m_eff p_foot:
    m_eff = Σ m_i α_i sits on the foot's path and the rest moves with the body. α_i by least squares over the
    single-support samples of a walk (``qpos`` (K, nq)), horizontally, relative to the pelvis.
    """
    import mujoco
    import numpy as np

    data = mujoco.MjData(mj_model)
    names = [mujoco.mj_id2name(mj_model, mujoco.mjtObj.mjOBJ_BODY, i) for i in range(mj_model.nbody)]
    pelvis = names.index("pelvis")
    num, den = 0.0, 0.0
    for side, prefix in ((1, "right_"), (-1, "left_")):  # left support: the right leg swings
        legs = [i for i, n in enumerate(names) if n and n.startswith(prefix) and n[len(prefix):] in LEG_BODIES]
        foot = names.index(prefix + "foot")
        rows = np.flatnonzero((np.asarray(support_side) == side) & ~np.asarray(double_support, bool))
        if rows.size < 2:
            continue
        link, tip = [], []
        for k in rows:
            data.qpos[:] = qpos[k]
            mujoco.mj_kinematics(mj_model, data)
            mujoco.mj_comPos(mj_model, data)
            base = data.xpos[pelvis, :2].copy()
            link.append([data.xipos[i, :2] - base for i in legs])
            tip.append(data.xpos[foot, :2] - base)
        link, tip = np.asarray(link), np.asarray(tip)  # (n, links, 2), (n, 2)
        dl, dt = link - link.mean(0), tip - tip.mean(0)
        for j, i in enumerate(legs):
            num += float(mj_model.body_mass[i]) * float(np.sum(dl[:, j] * dt)) / 2  # two sides averaged
        den += float(np.sum(dt * dt)) / 2
    return num / den / float(mj_model.body_mass.sum()) if den > 0 else float("nan")


def verdict(fractions, errors, leg: float) -> tuple[bool, str, float]:
    """CONFIRMED when the fraction of least single-support error lies within ``NEAR`` of the thesis's best fit (30 %,
    Sect. 9.3); the swing leg's mass share is reported beside it, not judged."""
    import numpy as np

    best = float(fractions[int(np.argmin(errors))])
    ok = abs(best - THESIS_BEST) <= NEAR + 1e-9
    near_leg = abs(best - leg) <= NEAR + 1e-9
    why = (f"least single-support rms error (measured CoP - total ZMP) {1e3 * float(np.min(errors)):.2f} mm at "
           f"{100 * best:.0f} % secondary mass (at 0 %: {1e3 * float(errors[0]):.2f} mm); the thesis's best fit "
           f"{100 * THESIS_BEST:.0f} % (within {100 * NEAR:.0f} points: {'yes' if ok else 'no'}); the model's swing "
           f"leg is {100 * leg:.1f} % of its mass (within {100 * NEAR:.0f} points: {'yes' if near_leg else 'no'})")
    return ok, why, best


def figure(fractions, table: dict, leg: float, path: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    fig, ax = plt.subplots(figsize=(7, 4))
    f = 100 * np.asarray(fractions)
    for key, label, style in (("zmp_error_ss_rms", "(a) measured - predicted, single support", "-o"),
                              ("zmp_error_ds_rms", "(a) measured - predicted, double support", "--o"),
                              ("model_error_ss_rms", "(b) ideal - predicted, single support", "-s"),
                              ("model_error_ds_rms", "(b) ideal - predicted, double support", "--s")):
        ax.plot(f, 1e3 * np.asarray(table[key]), style, label=label, ms=4)
    ax.axvline(100 * leg, color="k", lw=0.8, ls=":", label=f"swing leg {100 * leg:.1f} %")
    ax.set_xlabel("secondary mass m/(m + M) [%]")
    ax.set_ylabel("ZMP error rms [mm]")
    ax.set_title(title)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv=None) -> int:
    p = _common.mjx_parser(__doc__.splitlines()[0], CONFIG)
    p.add_argument("--fractions", default=",".join(map(str, FRACTIONS)), help="comma-separated fractions in [0, 1)")
    args = _common.apply_dtype(p.parse_args(argv))
    import jax
    import numpy as np

    from ismpc_jax import config
    from ismpc_jax.sim import model, options, rollout

    fractions = [float(v) for v in args.fractions.split(",") if v.strip()]
    cfg, opts = _common.mjx_load(args)
    batch = config.stack([options.override(cfg, opts, {"two_mass.secondary_mass_fraction": f})[0] for f in fractions])
    out = Path(args.out) / "fig9_3_mass_fraction"
    out.mkdir(parents=True, exist_ok=True)
    (out / "config.toml").write_text(options.to_toml(cfg, opts))
    rb = rollout.robot(cfg.robot.name)
    t0 = time.perf_counter()
    result = jax.block_until_ready(jax.jit(jax.vmap(rollout.rollout, in_axes=(None, 0, None)))(rb, batch, opts))
    wall = time.perf_counter() - t0
    arrays = rollout.to_numpy(result)
    arrays["fractions"] = np.asarray(fractions)
    np.savez_compressed(out / "fig9_3_mass_fraction.npz", **arrays)
    keys = ("zmp_error_ss_rms", "zmp_error_ds_rms", "model_error_ss_rms", "model_error_ds_rms",
            "tracking_error_ss_rms", "tracking_error_ds_rms")
    table = {k: np.asarray(arrays[k]).tolist() for k in keys}
    mj_model = model.load_mj_model(cfg.robot.name)
    leg = swing_leg_fraction(mj_model)
    mid = int(np.argmin(np.abs(np.asarray(fractions) - 0.3)))
    foot_equivalent = foot_equivalent_fraction(mj_model, arrays["record_qpos"][mid], arrays["record_support_side"][mid],
                                               arrays["record_double_support"][mid])
    print(f"batch of {len(fractions)} rollouts of {float(cfg.simulation.duration)} s: wall {wall:.1f} s (compile included)")
    print("| fraction | (a) ss | (a) ds | (b) ss | (b) ds | tracking ss | fallen | MPC failed |\n|---|---|---|---|---|---|---|---|")
    for i, f in enumerate(fractions):
        print(f"| {100 * f:.0f} % | " + " | ".join(f"{1e3 * table[k][i]:.2f}" for k in keys[:5])
              + f" | {bool(arrays['fallen'][i])} | {bool(arrays['mpc_failed'][i])} |")
    failed = [f for i, f in enumerate(fractions) if arrays["fallen"][i] or arrays["mpc_failed"][i]]
    figure(fractions, table, leg, out / "fig9_3_mass_fraction.png",
           f"NAO-like MJX, two-mass IS-MPC with AFP, {float(cfg.simulation.duration)} s")
    print(f"swing leg: {100 * leg:.1f} % of the mass; its foot-equivalent point mass (moves the CoM as the leg does "
          f"when put on the foot's path): {100 * foot_equivalent:.1f} %")
    summary = {"fractions": fractions, **table, "swing_leg_fraction": leg, "foot_equivalent_fraction": foot_equivalent,
               "wall_time_s": wall,
               "fallen": np.asarray(arrays["fallen"]).tolist(), "mpc_failed": np.asarray(arrays["mpc_failed"]).tolist()}
    # the verdict over the instances that walked; a fall or an MPC failure still makes the exit status 1
    alive = [i for i, f in enumerate(fractions) if f not in failed]
    if not alive:
        print("FAILED (the scheme itself) at every fraction")
        (out / "summary.json").write_text(json.dumps({**summary, "failed": failed}, indent=2) + "\n")
        return 1
    kept = [fractions[i] for i in alive]
    ok, why, best = verdict(kept, np.asarray(table["zmp_error_ss_rms"])[alive], leg)
    best_model = float(kept[int(np.argmin(np.asarray(table["model_error_ss_rms"])[alive]))])
    why += (f"; least model error (ideal - total ZMP, single support) at {100 * best_model:.0f} % (the leg's "
            f"foot-equivalent fraction {100 * foot_equivalent:.1f} %)")
    print(("CONFIRMED: " if ok else "NOT CONFIRMED: ") + why)
    (out / "summary.json").write_text(json.dumps({**summary, "best_fraction": best, "best_model_fraction": best_model,
                                                  "failed": failed, "verdict": "CONFIRMED" if ok else "NOT CONFIRMED",
                                                  "reason": why}, indent=2) + "\n")
    print(f"wrote {out}/")
    if failed:
        print("FAILED (the scheme itself) at fractions", failed)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
