"""Fig. 9.2 in MJX: basic IS-MPC with automatic footstep placement (LIP) against the two-mass scheme (AFP), NAO-like.

Reads configs/mjx_nao_two_mass.toml (Sect. 9.3's parameters; the values changed for the MJX NAO are printed beside
the thesis's); the LIP run is the same config with two_mass.enabled = false. For each scheme, in single and in
double support (rms over the physics steps):

  (a) measured CoP − the MPC's predicted ZMP (the LIP's ZMP, or the two-mass total ZMP (3.32));
  (b) the model error: ideal multibody ZMP of the commanded motion (inverse dynamics) − the same prediction.

The thesis (DART, NAO) reports about 35 % less error in single support with the two-mass model. Writes
results/fig9_2_two_mass/{fig9_2_two_mass.npz, fig9_2_two_mass.png, summary.json, config_*.toml} and prints the
verdict (CONFIRMED / NOT CONFIRMED with the measured reduction). Exits 1 only when a scheme fails (a fall, an MPC
failure), not when the physics disagrees with the thesis.

    python experiments/fig9_2_two_mass.py [--duration 6] [--fraction 0.3] [--dtype float32] [--out results]
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import _common

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / "configs" / "mjx_nao_two_mass.toml"
CLAIM = 0.35  # the thesis's single-support reduction (Sect. 9.3)
CLOSE = 0.10  # "about 35 %": within 10 points
# value in the run | the thesis's (Sect. 9.3 / issue table), for the printout
CHANGED = (
    ("robot.com_height (z_M)", "robot.com_height", "not given (NAO preset 0.23 m)"),
    ("gait.step_height", "gait.step_height", "not given (NAO preset 0.02 m)"),
    ("two_mass.swing_apex (z_m^max)", "two_mass.swing_apex", "not given"),
    ("reference.vx", "reference.vx", "not given"),
    ("mpc.preview_horizon", "mpc.preview_horizon", "not given (T_c = 1 s)"),
)
THESIS = (("gait.step_duration", 0.5), ("gait.single_support_fraction", 0.6), ("robot.zmp_box_x", 0.03),
          ("robot.zmp_box_y", 0.03), ("gait.kinematic_box_x", 0.05), ("gait.kinematic_box_y", 0.025),
          ("gait.coronal_distance", 0.125), ("mpc.control_horizon", 1.0), ("mpc.sampling_time", 0.01),
          ("two_mass.velocity_gain", 10.0), ("mpc.tail", "periodic"), ("two_mass.secondary_mass_fraction", 0.3))
METRICS = ("zmp_error_ss_rms", "zmp_error_ds_rms", "model_error_ss_rms", "model_error_ds_rms",
           "tracking_error_ss_rms", "tracking_error_ds_rms")


def _value(cfg, dotted):
    import numpy as np

    section, key = dotted.split(".")
    v = getattr(getattr(cfg, section), key)
    return v if isinstance(v, str) else np.asarray(v).tolist()


def parameter_lines(cfg) -> list[str]:
    """The Sect. 9.3 parameters as run, and the values the thesis does not give or that were changed."""
    lines = ["Sect. 9.3 parameters (run = thesis unless marked):"]
    for dotted, thesis in THESIS:
        run = _value(cfg, dotted)
        mark = "" if run == thesis or (isinstance(run, float) and abs(run - thesis) < 1e-12) else f"   CHANGED (thesis {thesis})"
        lines.append(f"  {dotted} = {run}{mark}")
    for label, dotted, thesis in CHANGED:
        lines.append(f"  {label} = {_value(cfg, dotted)}   (thesis: {thesis})")
    return lines


def change(drop: float) -> str:
    """``drop`` (1 − new/old) in words: "a 35.0 % reduction", or "a 37.4 % rise" when the error grew."""
    return f"a {100 * abs(drop):.1f} % {'reduction' if drop >= 0 else 'rise'}"


def verdict(lip: dict, two: dict) -> tuple[bool, str]:
    """CONFIRMED when the single-support error (measured CoP − predicted ZMP) falls by about 35 % (±10 points)."""
    drop = 1 - two["zmp_error_ss_rms"] / lip["zmp_error_ss_rms"]
    model_drop = 1 - two["model_error_ss_rms"] / lip["model_error_ss_rms"]
    ok = abs(drop - CLAIM) <= CLOSE or drop > CLAIM
    why = (f"single-support rms error (measured CoP - predicted ZMP) {1e3 * lip['zmp_error_ss_rms']:.2f} mm (LIP) -> "
           f"{1e3 * two['zmp_error_ss_rms']:.2f} mm (two-mass), {change(drop)} (thesis: about a "
           f"{100 * CLAIM:.0f} % reduction); model error (ideal multibody ZMP - "
           f"predicted) {1e3 * lip['model_error_ss_rms']:.2f} -> {1e3 * two['model_error_ss_rms']:.2f} mm "
           f"({change(model_drop)})")
    return ok, why


def first_single_support_errors(arrays: dict, run: str) -> tuple[float, float]:
    """rms (measured CoP − predicted, ideal − predicted) [m] over the first single support, per MPC step (the record).

    The first single support follows the initial double support, where the secondary mass rests on the foot that
    swings first: no relabelling of the legs at lift-off (docs/deviations.md#two-mass-relabel) has happened yet.
    """
    import numpy as np

    ds = arrays[f"{run}__record_double_support"].astype(bool)
    single = ~ds & (arrays[f"{run}__record_support_side"] != 0)
    start = int(np.argmax(single))
    stop = start + int(np.argmax(~single[start:])) if not single[start:].all() else single.size
    pred = arrays[f"{run}__record_zmp_reference"][start:stop]
    rms = lambda e: float(np.sqrt(np.mean(np.sum(e**2, axis=-1))))  # noqa: E731
    return (rms(arrays[f"{run}__record_zmp"][start:stop, :2] - pred),
            rms(arrays[f"{run}__record_ideal_zmp"][start:stop, :2] - pred))


def figure(arrays: dict, path: Path, title: str) -> None:
    """y component of the measured and predicted ZMP (and the ideal multibody ZMP) over time, one panel per scheme."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    fig, axes = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    for ax, (run, label) in zip(axes, (("lip", "IS-MPC with AFP (LIP)"), ("two_mass", "two-mass IS-MPC with AFP"))):
        t = arrays[f"{run}__record_time"]
        ds = arrays[f"{run}__record_double_support"].astype(bool)
        ax.plot(t, 1e3 * arrays[f"{run}__record_zmp"][:, 1], label="measured ZMP (CoP)", lw=1.2)
        ax.plot(t, 1e3 * arrays[f"{run}__record_zmp_reference"][:, 1], label="predicted ZMP", lw=1.2)
        ax.plot(t, 1e3 * arrays[f"{run}__record_ideal_zmp"][:, 1], label="ideal multibody ZMP", lw=0.8, ls="--")
        ax.fill_between(t, 0, 1, where=ds, transform=ax.get_xaxis_transform(), color="0.9", label="double support")
        ax.set_ylabel("y [mm]")
        ax.set_title(label)
    axes[0].legend(loc="upper right", fontsize=8, ncol=2)
    axes[-1].set_xlabel("t [s]")
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv=None) -> int:
    p = _common.mjx_parser(__doc__.splitlines()[0], CONFIG)
    p.add_argument("--fraction", type=float, default=None, help="secondary-mass fraction (default: the config's)")
    args = _common.apply_dtype(p.parse_args(argv))
    import jax
    import numpy as np

    from ismpc_jax.sim import options, rollout

    cfg, opts = _common.mjx_load(args, {"two_mass.secondary_mass_fraction": args.fraction})
    lip_cfg, _ = options.override(cfg, opts, {"two_mass.enabled": False})
    out = Path(args.out) / "fig9_2_two_mass"
    out.mkdir(parents=True, exist_ok=True)
    print("\n".join(parameter_lines(cfg)))
    rb = rollout.robot(cfg.robot.name)
    run = jax.jit(rollout.rollout)
    arrays, summaries, failed = {}, {}, []
    for name, c in (("lip", lip_cfg), ("two_mass", cfg)):
        (out / f"config_{name}.toml").write_text(options.to_toml(c, opts))
        t0 = time.perf_counter()
        result = jax.block_until_ready(run(rb, c, opts))
        wall = time.perf_counter() - t0
        a = rollout.to_numpy(result)
        arrays.update({f"{name}__{k}": v for k, v in a.items()})
        s = {k: np.asarray(v).tolist() for k, v in a.items() if not k.startswith("record_")}
        s["wall_time_s"] = wall
        summaries[name] = s
        if s["fallen"] or s["mpc_failed"]:
            failed.append(f"{name}: fallen {s['fallen']}, MPC failed {s['mpc_failed']} (status {s['status']})")
        print(f"{name}: wall {wall:.1f} s (compile included); " + ", ".join(
            f"{k} {1e3 * s[k]:.2f} mm" for k in METRICS) + f"; ZMP inside {100 * s['zmp_inside_fraction']:.1f} %")
    np.savez_compressed(out / "fig9_2_two_mass.npz", **arrays)
    fraction = float(np.asarray(cfg.two_mass.secondary_mass_fraction))
    figure(arrays, out / "fig9_2_two_mass.png",
           f"NAO-like MJX, {float(np.asarray(cfg.reference.vx)[0])} m/s, secondary mass {100 * fraction:.0f} %")
    print("| error rms [mm] | LIP ss | two-mass ss | LIP ds | two-mass ds |\n|---|---|---|---|---|")
    for label, key in (("(a) measured CoP − predicted ZMP", "zmp_error"), ("(b) ideal multibody ZMP − predicted", "model_error"),
                       ("tracking: measured CoP − ideal", "tracking_error")):
        l, t = summaries["lip"], summaries["two_mass"]
        print(f"| {label} | {1e3 * l[key + '_ss_rms']:.2f} | {1e3 * t[key + '_ss_rms']:.2f} | "
              f"{1e3 * l[key + '_ds_rms']:.2f} | {1e3 * t[key + '_ds_rms']:.2f} |")
    first = {run: first_single_support_errors(arrays, run) for run in ("lip", "two_mass")}
    print(f"| first single support only (per MPC step) | (a) {1e3 * first['lip'][0]:.2f}, (b) {1e3 * first['lip'][1]:.2f} "
          f"| (a) {1e3 * first['two_mass'][0]:.2f}, (b) {1e3 * first['two_mass'][1]:.2f} | – | – |")
    for name in summaries:
        summaries[name]["first_single_support_rms"] = list(first[name])
    if failed:
        print("FAILED (the scheme itself):", "; ".join(failed))
        (out / "summary.json").write_text(json.dumps({"runs": summaries, "failed": failed}, indent=2) + "\n")
        return 1
    ok, why = verdict(summaries["lip"], summaries["two_mass"])
    drop = 1 - first["two_mass"][0] / first["lip"][0]
    why += (f"; over the first single support alone (before the first relabelling of the legs at lift-off) "
            f"{1e3 * first['lip'][0]:.2f} -> {1e3 * first['two_mass'][0]:.2f} mm, {change(drop)}")
    print(("CONFIRMED: " if ok else "NOT CONFIRMED: ") + why)
    (out / "summary.json").write_text(json.dumps({"runs": summaries, "verdict": "CONFIRMED" if ok else "NOT CONFIRMED",
                                                  "reason": why}, indent=2) + "\n")
    print(f"wrote {out}/")
    return 0


if __name__ == "__main__":
    sys.exit(main())
