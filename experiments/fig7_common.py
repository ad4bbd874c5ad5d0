"""Shared plumbing of the Ch. 7 experiment scripts (fig7_*.py, prop7_check.py).

Each script reads its config from configs/, writes results/<name>/{config.toml, <name>.npz,
<name>.png} (scripts with several runs also write config_<run>.toml and store run r's field f
as ``r__f``), prints a summary and exits 1 when the thesis's outcome is not reproduced. All runs
are float64 on the CPU.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any, Mapping

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = ROOT / "configs"
TOL = 1e-6  # [m] x_u inside/outside the feasibility region

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import finish, load, results_dir, write_config  # noqa: E402,F401  (shared with the Ch. 5 scripts)


def parse_args(description: str, argv: list[str] | None = None, quick: str | None = None) -> argparse.Namespace:
    """--out (default results/), and --quick when ``quick`` (its help text) is given; turns x64 on."""
    parser = argparse.ArgumentParser(description=description)
    parser.add_argument("--out", type=Path, default=ROOT / "results", help="results root (default results/)")
    if quick:
        parser.add_argument("--quick", action="store_true", help=quick)
    args = parser.parse_args(argv)
    import jax

    jax.config.update("jax_enable_x64", True)
    return args


_SIM = None


def run(cfg, scenario=None):
    """Run the closed loop with the config's disturbance scenario. Returns (NumPy dict, seconds)."""
    import jax

    from ismpc_jax import disturbances, ismpc

    global _SIM
    if _SIM is None:
        _SIM = jax.jit(ismpc.simulate, static_argnames=("steps", "differentiable"))
    ismpc.validate(cfg)
    scenario = disturbances.from_config(cfg) if scenario is None else scenario
    t0 = time.perf_counter()
    traj = _SIM(cfg, scenario)
    jax.block_until_ready(traj)
    return ismpc.to_numpy(traj), time.perf_counter() - t0


def region_along(cfg, data):
    """The modified feasibility region (7.9) at every step of a run, exact for the discrete QP (θ = 0).

    Uses the run's ZMP x_z^k, the w the controller compensated and the restriction of the config.
    Returns (lo, hi), each (K, 2).
    """
    import jax
    import jax.numpy as jnp

    from ismpc_jax import config, feasibility, footsteps, lip, timeline, zmp_geometry

    def fn(c, zmp, comp):
        m = c.mpc
        C, P, delta = m.control_samples, m.preview_samples, m.sampling_time
        eta = lip.eta(c.robot.com_height, c.robot.gravity)
        given = footsteps.given_sequence(c) if c.footsteps.mode == "given" else None
        tol = timeline.switch_tolerance(delta, m.period)  # as ismpc.mpc_step

        def body(gait, inputs):
            t, z, w = inputs
            plan = footsteps.plan(c, gait, t, given=given, tolerance=tol)
            tl = timeline.timeline(plan, t, delta, P, tol)
            shrink = zmp_geometry.restriction(c, tl, eta, C)
            w = None if c.robust.compensation == "none" else w
            lo, hi = feasibility.region(tl, z, eta, delta, C, P, m.tail, m.residual_tail, w, shrink)
            return footsteps.advance(gait, plan, t + m.period, tol), (lo, hi)

        times = m.period * jnp.arange(zmp.shape[0], dtype=zmp.dtype)
        _, out = jax.lax.scan(body, footsteps.initial_gait_state(c), (times, zmp, comp))
        return out

    c = config.cast(cfg)
    lo, hi = jax.jit(fn)(c, jnp.asarray(data["zmp"]), jnp.asarray(data["compensation"]))
    return jax.device_get(lo), jax.device_get(hi)


def confirm(cfg, data) -> tuple[bool, str]:
    """Check a run's outcome against the region (7.9): x_u inside before a failure, outside at it."""
    import numpy as np

    lo, hi = region_along(cfg, data)
    outside = np.maximum(lo - data["unstable"], data["unstable"] - hi)
    k = int(data["failed_step"])
    n = len(data["time"]) if k < 0 else k
    inside = bool(np.all(outside[:n] <= TOL))
    if k < 0:
        return inside, f"x_u inside (7.9) throughout: {'yes' if inside else 'NO'} (margin {-outside.max() * 1e3:.2f} mm)"
    out = bool(outside[k].max() > TOL)
    return inside and out, (f"(7.9): x_u inside before the failure {'yes' if inside else 'NO'}, "
                            f"{outside[k].max() * 1e3:.2f} mm outside at it on {'xy'[int(np.argmax(outside[k]))]}")


def savez(path: Path, runs: Mapping[str, Mapping[str, Any]]) -> None:
    import numpy as np

    flat = {f"{run}__{key}": np.asarray(value) for run, data in runs.items() for key, value in data.items()}
    np.savez(path, **flat)


def failure_text(data) -> str:
    from ismpc_jax.qp import Status

    k = int(data["failed_step"])
    if k < 0:
        return "feasible throughout"
    return f"infeasible at t = {data['time'][k]:.2f} s ({Status(int(data['status'][k])).name})"


def plot_runs(path: Path, runs: Mapping[str, Mapping[str, Any]], titles: Mapping[str, str], suptitle: str,
              extra=None) -> None:
    """CoM (red) and ZMP (black) against time for x and y, one column per run, with the ZMP box (magenta)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    names = list(runs)
    rows = 3 if extra else 2
    fig, axes = plt.subplots(rows, len(names), figsize=(4.2 * len(names), 2.6 * rows), squeeze=False, sharex=True)
    for j, name in enumerate(names):
        d = runs[name]
        t = d["time"]
        k = int(d["failed_step"])
        n = len(t) if k < 0 else k + 1
        for a in range(2):
            ax = axes[a, j]
            ax.plot(t[:n], d["box_center"][:n, a] - d["box_half"][:n, a], color="m", lw=0.8)
            ax.plot(t[:n], d["box_center"][:n, a] + d["box_half"][:n, a], color="m", lw=0.8)
            ax.plot(t[:n], d["zmp"][:n, a], color="k", lw=1.0, label="ZMP")
            ax.plot(t[:n], d["com"][:n, a], color="r", lw=1.2, label="CoM")
            if k >= 0:
                ax.axvline(t[k], color="0.4", ls="--", lw=0.8)
                ax.text(t[k], ax.get_ylim()[1], " infeasible", va="top", fontsize=8, color="0.3")
            ax.set_ylabel(f"{'xy'[a]} [m]")
            if a == 0:
                ax.set_title(titles.get(name, name), fontsize=9)
        if extra:
            extra(axes[2, j], name, d)
        axes[-1, j].set_xlabel("t [s]")
    axes[0, 0].legend(fontsize=8, loc="lower right")
    fig.suptitle(suptitle, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)
