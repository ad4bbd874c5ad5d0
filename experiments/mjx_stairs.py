"""MJX stairs (Ch. 8 on a humanoid model): the HRP-4-like robot plans, then walks up and down the staircase of the
stairs world of Sect. 8.3, the staircase's boxes as box geoms of the MJX scene.

Config: configs/mjx_hrp4_stairs.toml (its departures from the thesis's setting are listed there and in
docs/deviations.md#mjx-stairs). The planner (Algorithm 1) plans 16 seeds in one vmapped call on the [terrain]
boxes, the lowest solved seed is checked by the independent R1–R3 checker and walked: the 3-D IS-MPC (ismpc3d)
gives z_c, the controller's swing foot follows the plan's polynomial between the footstep heights with the plan's
apex (the path R3 checked), and the MJX scene's ground is the same boxes (``sim.rollout.scene_robot``).

Reports: fell or not, the MPC's QPs, the tracking error (measured CoP − ideal multibody ZMP of the commanded motion,
both on the stance sole's plane) and the model error (that ideal ZMP − the MPC's nominal ZMP), the CoM tracking
in x, y and in height, the largest torques, and how high the robot climbed.

Checks (exit 1 otherwise): a plan meeting R1–R3; no fall; every QP solved; the measured CoM reached the landing
height (within 20 mm of 0.18 m + z̄_c) and came back down (within 20 mm of z̄_c at the end) past the staircase; the
measured ZMP inside the support polygon ≥ 95 % of the time.

Run: ``python experiments/mjx_stairs.py [--dtype float64] [--out results]`` (CPU: about 5 min of compile, 1 min of run).
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _common  # noqa: E402
import _terrain_plans  # noqa: E402

NAME = "mjx_stairs"
CONFIG = _common.CONFIGS / "mjx_hrp4_stairs.toml"
LANDING = 0.18  # [m], the top of the staircase


def summary_numbers(result, walk_cfg) -> dict:
    """Scalars of the run: the rollout's summary, the CoM tracking in height, the climb."""
    import numpy as np

    from ismpc_jax.sim import rollout

    flat = rollout.to_numpy(result)
    out = {k: (v.tolist() if np.ndim(v) else float(v)) for k, v in flat.items() if not k.startswith("record_")}
    valid = flat["record_valid"].astype(bool)
    com, ref = flat["record_com"][valid], flat["record_com_reference"][valid]
    dz = com[:, 2] - ref[:, 2]
    out.update(com_height_error_rms=float(np.sqrt(np.mean(dz**2))), com_height_error_max=float(np.max(np.abs(dz))),
               com_height_max=float(com[:, 2].max()), com_height_final=float(com[-1, 2]),
               com_height_nominal=float(walk_cfg.robot.com_height))
    return out


def draw(path: Path, plan: dict, result) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from ismpc_jax.planner.checker import terrain_height

    r = result.record
    t = np.asarray(r.time)
    com, ref = np.asarray(r.com), np.asarray(r.com_reference)
    zmp, nominal = np.asarray(r.zmp), np.asarray(r.zmp_reference)
    soles = np.asarray(r.soles)
    fig, axes = plt.subplots(2, 1, figsize=(11, 8))
    ax = axes[0]
    ax.fill_between(t, 0.0, terrain_height(plan["boxes"], ref[:, :2]), color="0.85", step="mid", label="terrain under p_c*")
    ax.plot(t, ref[:, 2] - ref[0, 2], color="tab:blue", lw=1.5, label="z_c* − z̄_c (3-D LIP)")
    ax.plot(t, com[:, 2] - ref[0, 2], color="k", lw=0.8, ls="--", label="measured z_c − z̄_c")
    ax.plot(t, soles[:, 0, 2], color="magenta", lw=0.8, label="left sole z")
    ax.plot(t, soles[:, 1, 2], color="cyan", lw=0.8, label="right sole z")
    ax.plot(t, zmp[:, 2], color="tab:red", lw=0.8, label="measured CoP z")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("z [m]")
    ax.legend(fontsize=7, ncol=3)
    ax.set_title("MJX HRP-4-like on the stairs: heights")
    ax = axes[1]
    ax.plot(ref[:, 0], ref[:, 1], color="tab:blue", lw=1.5, label="p_c* (x, y)")
    ax.plot(com[:, 0], com[:, 1], color="k", lw=0.8, ls="--", label="measured CoM")
    ax.plot(nominal[:, 0], nominal[:, 1], color="tab:orange", lw=0.8, label="nominal ZMP")
    ax.plot(zmp[:, 0], zmp[:, 1], color="tab:red", lw=0.5, alpha=0.6, label="measured CoP")
    for x0, _, x1, _, top in plan["boxes"]:
        ax.axvspan(x0, x1, color="0.5", alpha=0.08 + top)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=150)


def main(argv=None) -> None:
    args = _common.parse_args(__doc__.splitlines()[0], "float32", argv)
    import jax
    import numpy as np

    from ismpc_jax import terrain_walk
    from ismpc_jax.sim import options, rollout

    out = _common.results_dir(args.out, NAME)
    cfg, opts = options.load(CONFIG)
    world = terrain_walk.world_from_config(cfg)
    data, settings, info = _terrain_plans.solve(world, cfg)
    lines = [_terrain_plans.describe("mjx stairs", data, info)]
    if data is None:
        _common.finish(False, "\n".join(lines), ["no plan"], label="MET")
    problems = _terrain_plans.check(data, settings)
    if problems:
        _common.finish(False, "\n".join(lines), [f"R1–R3: {p}" for p in problems], label="MET")
    walk_cfg = terrain_walk.walk_config(cfg, data["footsteps"], data["is_left"], len(data["footsteps"]), data["apex"])
    (out / "config.toml").write_text(options.to_toml(walk_cfg, opts))
    t0 = time.perf_counter()
    result = jax.block_until_ready(rollout.simulate(walk_cfg, opts))
    wall = time.perf_counter() - t0
    numbers = summary_numbers(result, walk_cfg)
    numbers["wall_s"] = wall
    (out / "summary.json").write_text(json.dumps(numbers, indent=1))
    np.savez(out / f"{NAME}.npz", **{f"plan__{k}": np.asarray(v) for k, v in data.items()},
             **rollout.to_numpy(result))
    draw(out / f"{NAME}.png", data, result)
    z0 = numbers["com_height_nominal"]
    s = result.summary
    torque = np.asarray(s.torque_max)
    lines += [
        f"walk: {walk_cfg.simulation.duration:g} s, {len(data['footsteps']) - 2} steps (compile + run {wall:.0f} s); "
        f"status {int(s.status)}, fell: {bool(s.fallen)}, MPC failed: {bool(s.mpc_failed)}",
        f"tracking error (measured CoP − ideal ZMP, stance sole's plane): ss rms {numbers['tracking_error_ss_rms'] * 1e3:.2f} mm, "
        f"ss max {numbers['tracking_error_ss_max'] * 1e3:.1f} mm, ds rms {numbers['tracking_error_ds_rms'] * 1e3:.2f} mm, "
        f"ds max {numbers['tracking_error_ds_max'] * 1e3:.1f} mm",
        f"model error (ideal − nominal ZMP): ss rms {numbers['model_error_ss_rms'] * 1e3:.1f} mm, ds rms "
        f"{numbers['model_error_ds_rms'] * 1e3:.1f} mm; total ZMP error ss rms {numbers['zmp_error_ss_rms'] * 1e3:.1f} mm",
        f"CoM tracking: xy rms {numbers['com_error_rms'] * 1e3:.2f} mm; height rms {numbers['com_height_error_rms'] * 1e3:.2f} mm, "
        f"max {numbers['com_height_error_max'] * 1e3:.2f} mm; highest CoM {numbers['com_height_max']:.3f} m "
        f"(z̄_c + landing {z0 + LANDING:.3f}), final {numbers['com_height_final']:.3f} m, final x {float(s.final_com[0]):.2f} m",
        f"ZMP in the support polygon {float(s.zmp_inside_fraction) * 100:.1f} %; largest torque {torque.max():.1f} N m "
        f"(actuator {int(torque.argmax())}), saturated {float(s.torque_saturated_fraction) * 100:.2f} % of steps, "
        f"IK out of reach {float(s.ik_unreachable_fraction) * 100:.2f} %",
    ]
    failures = []
    if bool(s.fallen):
        failures.append(f"fell at {float(s.fall_time):.2f} s")
    if bool(s.mpc_failed):
        failures.append(f"a QP failed at {float(s.mpc_failed_time):.2f} s")
    if abs(numbers["com_height_max"] - (z0 + LANDING)) > 0.02:
        failures.append(f"the CoM peaked at {numbers['com_height_max']:.3f} m, not at the landing's {z0 + LANDING:.3f} m")
    if abs(numbers["com_height_final"] - z0) > 0.02 or float(s.final_com[0]) < world.boxes[:, 2].max():
        failures.append("the robot did not come down past the staircase")
    if float(s.zmp_inside_fraction) < 0.95:
        failures.append(f"the measured ZMP is in the support polygon {float(s.zmp_inside_fraction) * 100:.1f} % of the time")
    _common.finish(not failures, "\n".join(lines), failures, label="MET")  # an analogue, not a reproduction (docs/deviations.md#mjx-robots)


if __name__ == "__main__":
    main()
