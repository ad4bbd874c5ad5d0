"""Fig. 7.2: balancing against a known constant force; the steady state leans by x_z − x_c = F/(m η²).

Config: configs/nao_robust_leaning.toml (nao-robust, both feet on the ground for the whole run,
F = (2.5, 1.5) N from t = 0 known exactly, compensation (7.3)/(7.4), re-solved every δ = 0.05 s,
not every 0.01 s as in Sect. 7.6: see the config and docs/deviations.md#leaning-resolve).
A consistency check, not a reproduction of a physics result: the plant is the same perturbed LIP
the controller uses, whose equilibrium under constant w is x_z − x_c = w/η² = F/(m η²) (Sect. 3.3), so
the check shows that the closed loop (compensation, QP, integration) settles at the LIP's own
identity. It prints CONSISTENT or NOT CONSISTENT.
Checked (exit 1 otherwise): the run stays feasible and at its end x_z − x_c equals F/(m η²) on
both axes to 10 µm, with the CoM velocity below 1 mm/s.

Run: ``python experiments/fig7_2_leaning.py [--out results]``.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import fig7_common as common  # noqa: E402

NAME = "fig7_2_leaning"


def main(argv=None) -> None:
    args = common.parse_args(__doc__.splitlines()[0], argv)
    import numpy as np

    from ismpc_jax import lip

    start = time.perf_counter()
    out = common.results_dir(args.out, NAME)
    cfg = common.load("nao_robust_leaning")
    common.write_config(out / "config.toml", cfg)
    d, seconds = common.run(cfg)
    eta = float(lip.eta(cfg.robot.com_height, cfg.robot.gravity))
    expected = np.asarray(cfg.disturbance.force) / (cfg.robot.mass * eta**2)
    lean = d["zmp"] - d["com"][:, :2]
    err = np.abs(lean[-1] - expected)
    speed = np.abs(d["com_velocity"][-1])
    inside, text = common.confirm(cfg, d)
    common.savez(out / f"{NAME}.npz", {"leaning": dict(d, expected_lean=expected)})

    def extra(ax, name, data):
        for a, c in enumerate(("tab:blue", "tab:orange")):
            ax.plot(data["time"], lean[:, a] * 1e3, color=c, label=f"{'xy'[a]}_z − {'xy'[a]}_c")
            ax.axhline(expected[a] * 1e3, color=c, ls="--", lw=0.8)
        ax.set_ylabel("lean [mm]")
        ax.legend(fontsize=8)

    common.plot_runs(out / f"{NAME}.png", {"leaning": d}, {"leaning": "known constant force, compensation (7.3)"},
                     "Fig. 7.2 (LIP): F = ({:g}, {:g}) N; dashed: F/(m η²)".format(*np.asarray(cfg.disturbance.force)), extra)
    failures = []
    if int(d["failed_step"]) >= 0:
        failures.append(common.failure_text(d))
    if not np.all(err < 1e-5):
        failures.append(f"lean error {err * 1e6} µm")
    if not np.all(speed < 1e-3):
        failures.append(f"CoM still moving at {speed * 1e3} mm/s")
    if not inside:
        failures.append("x_u left the region (7.9)")
    summary = "\n".join([
        f"{NAME} (consistency check of the LIP closed loop): {cfg.simulation.duration:g} s, {common.failure_text(d)}; "
        f"run {seconds:.1f} s (with compile)",
        f"  F/(m η²) = {expected[0] * 1e3:.4f}, {expected[1] * 1e3:.4f} mm; final x_z − x_c, y_z − y_c = "
        f"{lean[-1, 0] * 1e3:.4f}, {lean[-1, 1] * 1e3:.4f} mm (error {err[0] * 1e6:.2f}, {err[1] * 1e6:.2f} µm)",
        f"  final CoM velocity {speed[0] * 1e3:.3f}, {speed[1] * 1e3:.3f} mm/s; {text}",
        f"  wrote {out}; total {time.perf_counter() - start:.1f} s",
    ])
    common.finish(not failures, summary, failures, label="CONSISTENT")


if __name__ == "__main__":
    main()
