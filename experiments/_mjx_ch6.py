"""Shared plumbing of the Ch. 6 MJX scripts (Figs 6.4-6.6): run one walk with automatic footstep placement on an MJX
humanoid, check the thesis's outcome on the physics, and label the run.

Each figure's MJX config extends the LIP config of the thesis's parameter set (configs/hrp4_afp*.toml,
configs/nao_walkto.toml) and adds an ``[mjx]`` table. :func:`changed_parameters` compares the two at the thesis's
parameters, so that a run is labelled REPRODUCED only at the thesis's values and full duration; any other run
prints its changed values beside the thesis's and is never labelled REPRODUCED. A few of the compared values are
the set's config's, not printed in the thesis (the durations, Fig. 6.4's speed-change time, Fig. 6.6's goal:
docs/deviations.md#hrp4-afp-timing, #nao-walkto), hence the label "thesis set".

The checks (:func:`common_checks`): the walk stays feasible (every QP solved) and balanced (no fall, the measured
ZMP inside the support polygon at least ``MIN_INSIDE`` of the time), and the footsteps the MPC chose satisfy the
kinematic constraint (5.3) (exact rotated boxes) and |Δθ| ≤ θ_max.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
MIN_INSIDE = 0.95  # measured ZMP inside the support polygon, fraction of the time (the MJX walks' criterion)
KINEMATIC_TOL = 2e-4  # [m] (5.3) to the QP solver's tolerance
ROTATION_TOL = 5e-4  # [rad] θ_max likewise
ZMP_BOX_TOL = 2e-4  # [m] a ZMP on the MPC's box edge counts as inside
# the thesis's parameters of the Ch. 6 sets (docs/parameters.md#hrp4-afp, #nao-walkto): dotted config keys
THESIS_KEYS = ("robot.com_height", "robot.zmp_box_x", "robot.zmp_box_y", "mpc.sampling_time", "mpc.control_horizon",
               "mpc.preview_horizon", "mpc.tail", "gait.timing", "gait.cruise_velocity", "gait.cruise_step_duration",
               "gait.cruise_step_length", "gait.timing_alpha", "gait.step_duration", "gait.single_support_fraction",
               "gait.coronal_distance", "gait.kinematic_box_x", "gait.kinematic_box_y", "gait.max_step_rotation",
               "footstep_placement.automatic", "footstep_placement.orientations", "footstep_placement.objective",
               "footstep_placement.weight", "footstep_placement.reduced_kinematic_box_x",
               "footstep_placement.reduced_kinematic_box_y", "footstep_placement.reduced_zmp_box_x",
               "footstep_placement.reduced_zmp_box_y", "footstep_placement.goal", "reference.times", "reference.vx",
               "reference.vy", "reference.omega", "simulation.duration")


def parse_args(doc: str, argv=None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=doc.splitlines()[0])
    p.add_argument("--duration", type=float, default=None, help="simulated time [s] (default: the thesis set's); "
                   "a shorter run is never labelled REPRODUCED")
    p.add_argument("--set", action="append", metavar="SECTION.KEY=VALUE", help="override a setting (repeatable); "
                   "a thesis parameter changed so is printed beside the thesis's value")
    p.add_argument("--dtype", choices=("float32", "float64"), default="float32")
    p.add_argument("--out", type=Path, default=ROOT / "results")
    args = p.parse_args(argv)
    if args.dtype == "float64":
        import jax

        jax.config.update("jax_enable_x64", True)
    return args


def _value(cfg, key: str):
    import numpy as np

    section, name = key.split(".")
    v = getattr(getattr(cfg, section), name)
    return np.asarray(v).tolist() if not isinstance(v, str) else v


def changed_parameters(cfg, thesis_cfg) -> list[tuple[str, object, object]]:
    """(key, thesis value, this run's value) for every thesis parameter this run does not use."""
    import numpy as np

    out = []
    for key in THESIS_KEYS:
        a, b = _value(thesis_cfg, key), _value(cfg, key)
        same = a == b if isinstance(a, str) or isinstance(b, str) else (
            np.shape(a) == np.shape(b) and np.allclose(a, b, rtol=1e-9, atol=1e-12))
        if not same:
            out.append((key, a, b))
    return out


def load(mjx_config: str, thesis_config: str, args: argparse.Namespace):
    """(cfg, opts, thesis cfg): the MJX run's config with ``--duration`` and ``--set`` applied, and the thesis set's."""
    from ismpc_jax import config
    from ismpc_jax.sim import cli, options

    cfg, opts = options.load(ROOT / "configs" / mjx_config)
    changes = cli.parse_changes(args.set)
    if args.duration is not None:
        changes["simulation.duration"] = args.duration
    if changes:
        cfg, opts = options.override(cfg, opts, changes)
    return cfg, opts, config.load(ROOT / "configs" / thesis_config)


def run(cfg, opts) -> tuple[dict, float]:
    """Compile and run one MJX rollout; (flat NumPy dict of the summary and ``record_*`` fields, wall time [s])."""
    import jax

    from ismpc_jax.sim import rollout

    t0 = time.perf_counter()
    result = jax.block_until_ready(rollout.simulate(cfg, opts))
    return rollout.to_numpy(result), time.perf_counter() - t0


def supports(flat: dict):
    """The support footsteps of the run in order: (S, 3) (x, y, θ), their sides (S,) and the times they began (S,)."""
    import numpy as np

    valid = flat["record_valid"].astype(bool)
    sup, side, t = flat["record_support"][valid], flat["record_support_side"][valid], flat["record_time"][valid]
    keep = np.concatenate([[True], np.any(np.abs(np.diff(sup, axis=0)) > 1e-9, axis=1)])
    return sup[keep], side[keep], t[keep]


def kinematic_excess(sup, side, cfg) -> float:
    """Largest violation [m] of (5.3) between consecutive chosen footsteps (exact rotated boxes); 0 when none."""
    import numpy as np

    g = cfg.gait
    box, ell, worst = np.array([g.kinematic_box_x, g.kinematic_box_y]), float(g.coronal_distance), 0.0
    for j in range(2, len(sup)):  # support 0 is the initial double support's
        c, s = np.cos(sup[j - 1, 2]), np.sin(sup[j - 1, 2])
        local = np.array([[c, s], [-s, c]]) @ (sup[j, :2] - sup[j - 1, :2])
        worst = max(worst, float(np.max(np.abs(local - np.array([0.0, side[j] * ell])) - box / 2)))
    return worst


def rotation_max(sup) -> float:
    """Largest |Δθ| [rad] between consecutive chosen footsteps."""
    import numpy as np

    from ismpc_jax.timeline import wrap_angle

    return float(np.max(np.abs(wrap_angle(np.diff(sup[1:, 2]))))) if len(sup) > 2 else 0.0


def zmp_in_mpc_box(flat: dict, key: str = "record_zmp") -> tuple[float, float]:
    """(fraction of the time, of single support) that ``flat[key]``'s ZMP lies inside the MPC's ZMP box (rotated).

    A stricter reading than the support polygon of :func:`common_checks`: the box is d_z wide around the MPC's
    support (the constraint the MPC imposed on its nominal ZMP); printed beside the verdict, not part of it."""
    import numpy as np

    valid = flat["record_valid"].astype(bool)
    r = flat[key][valid, :2] - flat["record_box_center"][valid]
    a, half = flat["record_box_angle"][valid], flat["record_box_half"][valid]
    local = np.stack([np.cos(a) * r[:, 0] + np.sin(a) * r[:, 1], -np.sin(a) * r[:, 0] + np.cos(a) * r[:, 1]], -1)
    inside = np.all(np.abs(local) <= half + ZMP_BOX_TOL, axis=1)
    single = ~flat["record_double_support"][valid].astype(bool)
    return float(inside.mean()) if inside.size else 0.0, float(inside[single].mean()) if single.any() else 0.0


def common_checks(flat: dict, cfg) -> tuple[list[str], list[str]]:
    """(summary lines, failures) of the checks every Ch. 6 walk must pass: feasible, balanced, (5.3), θ_max."""
    sup, side, _ = supports(flat)
    excess, dtheta = kinematic_excess(sup, side, cfg), rotation_max(sup)
    inside = float(flat["zmp_inside_fraction"])
    lines = [f"status {int(flat['status'])} (bits: fell 1, MPC failed 2, IK unreachable 4, torque saturated 8); "
             f"simulated {float(flat['duration']):.2f} s",
             f"feasible (every QP solved): {not bool(flat['mpc_failed'])}"
             + (f" (failed at {float(flat['mpc_failed_time']):.2f} s)" if bool(flat["mpc_failed"]) else ""),
             f"balanced: fell {bool(flat['fallen'])}" + (f" at {float(flat['fall_time']):.2f} s" if bool(flat["fallen"]) else "")
             + f", measured ZMP inside the support polygon {inside:.1%} (≥ {MIN_INSIDE:.0%} required)",
             f"{len(sup) - 1} supports; (5.3) largest excess {excess * 1e3:.3f} mm (tolerance {KINEMATIC_TOL * 1e3:.1f}); "
             f"max |Δθ| {dtheta:.4f} rad (θ_max {float(cfg.gait.max_step_rotation):.4f})",
             f"ZMP error ss rms {float(flat['zmp_error_ss_rms']) * 1e3:.1f} mm (tracking {float(flat['tracking_error_ss_rms']) * 1e3:.1f}, "
             f"model {float(flat['model_error_ss_rms']) * 1e3:.1f}); CoM tracking rms {float(flat['com_error_rms']) * 1e3:.2f} mm; "
             f"largest torque {float(flat['torque_max'].max()):.1f} N m, saturated fraction {float(flat['torque_saturated_fraction']):.4f}"]
    box_all, box_ss = zmp_in_mpc_box(flat)
    lines.append(f"measured ZMP inside the MPC's ZMP box (d_z, not part of the verdict) {box_all:.1%} of the time, "
                 f"{box_ss:.1%} of single support")
    failures = []
    if bool(flat["mpc_failed"]):
        failures.append(f"the MPC lost feasibility at t = {float(flat['mpc_failed_time']):.2f} s")
    if bool(flat["fallen"]):
        failures.append(f"the robot fell at t = {float(flat['fall_time']):.2f} s")
    if inside < MIN_INSIDE:
        failures.append(f"measured ZMP inside the support polygon {inside:.1%} < {MIN_INSIDE:.0%}")
    if excess > KINEMATIC_TOL:
        failures.append(f"kinematic constraint (5.3) exceeded by {excess * 1e3:.2f} mm")
    if dtheta > float(cfg.gait.max_step_rotation) + ROTATION_TOL:
        failures.append(f"|Δθ| = {dtheta:.4f} rad > θ_max")
    return lines, failures


def write(out: Path, cfg, opts, flat: dict, numbers: dict) -> None:
    """out/{config.toml, trajectory.npz, summary.json}."""
    import numpy as np

    from ismpc_jax.sim import options

    out.mkdir(parents=True, exist_ok=True)
    (out / "config.toml").write_text(options.to_toml(cfg, opts))
    np.savez_compressed(out / "trajectory.npz", **flat)
    summary = {k: np.asarray(v).tolist() for k, v in flat.items() if not k.startswith("record_")}
    summary.update(numbers)
    (out / "summary.json").write_text(json.dumps(summary, indent=1) + "\n")


def finish(title: str, lines: list[str], failures: list[str], changed: list[tuple[str, object, object]]) -> None:
    """Print the summary and the verdict; exit 0 when the outcome holds, 1 otherwise.

    REPRODUCED: the outcome holds at the thesis's parameters. A run with ``changed`` parameters prints them beside
    the thesis's and says OUTCOME MET (not REPRODUCED) or NOT REPRODUCED."""
    print(title)
    for line in lines:
        print("  " + line)
    for key, thesis, ours in changed:
        print(f"  changed: {key} = {ours} (thesis set {thesis})")
    if failures:
        print("NOT REPRODUCED: " + "; ".join(failures))
        sys.exit(1)
    if changed:
        print("OUTCOME MET at changed parameters (not labelled REPRODUCED): " + ", ".join(k for k, _, _ in changed))
    else:
        print("REPRODUCED")
    sys.exit(0)
