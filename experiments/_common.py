"""Shared plumbing of the experiment scripts: arguments, dtype, running a config, writing results.

Each script in experiments/ reads its config(s) from configs/, writes
results/<name>/{config.toml, <name>.npz, <name>.png} (a script with several runs also writes
config_<run>.toml per run, resolved, and stores run ``r``'s field ``f`` as ``r__f`` in the .npz),
prints a summary and exits 1 when the thesis's outcome is not reproduced.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any, Mapping

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = ROOT / "configs"


def parser(description: str, default_dtype: str) -> argparse.ArgumentParser:
    """An argument parser with --dtype and --out (default results/); a script adds its own before parsing."""
    parser = argparse.ArgumentParser(description=description)
    parser.add_argument("--dtype", choices=("float32", "float64"), default=default_dtype,
                        help=f"floating dtype of the runs (default {default_dtype})")
    parser.add_argument("--out", type=Path, default=ROOT / "results", help="results root (default results/)")
    return parser


def apply_dtype(args: argparse.Namespace) -> argparse.Namespace:
    """Turn x64 on for --dtype float64 (before any array is made)."""
    if args.dtype == "float64":
        import jax

        jax.config.update("jax_enable_x64", True)
    return args


def parse_args(description: str, default_dtype: str, argv: list[str] | None = None) -> argparse.Namespace:
    """--dtype (float32: JAX's default; float64: x64 on) and --out (default results/)."""
    return apply_dtype(parser(description, default_dtype).parse_args(argv))


def mjx_parser(description: str, config: Path) -> argparse.ArgumentParser:
    """``parser`` (float32) with an MJX config (--config, default ``config``) and --duration [s]."""
    p = parser(description, "float32")
    p.add_argument("--config", type=Path, default=config)
    p.add_argument("--duration", type=float, default=None, help="simulated time [s] (default: the config's)")
    return p


def mjx_load(args: argparse.Namespace, changes: Mapping[str, Any] | None = None):
    """(Config, Mjx) of --config with --duration and dotted-key ``changes`` (None values skipped) applied."""
    from ismpc_jax.sim import options

    cfg, opts = options.load(args.config)
    changes = {"simulation.duration": args.duration, **(changes or {})}
    changes = {k: v for k, v in changes.items() if v is not None}
    return options.override(cfg, opts, changes) if changes else (cfg, opts)


def results_dir(out: Path, name: str) -> Path:
    path = Path(out) / name
    path.mkdir(parents=True, exist_ok=True)
    return path


def load(name: str, changes: Mapping[str, Any] | None = None):
    """configs/<name>.toml, with dotted-key overrides."""
    from ismpc_jax import config

    cfg = config.load(CONFIGS / f"{name}.toml")
    return config.override(cfg, dict(changes)) if changes else cfg


def write_config(path: Path, cfg) -> None:
    from ismpc_jax import config

    Path(path).write_text(config.to_toml(cfg))


_COMPILED: dict = {}


def run(cfg):
    """Validate, compile and run the closed loop. Returns (trajectory, NumPy dict, {compile_s, run_s, steps_per_s})."""
    import jax
    import numpy as np

    from ismpc_jax import ismpc

    ismpc.validate(cfg)
    t0 = time.perf_counter()
    leaves, treedef = jax.tree_util.tree_flatten(cfg)
    key = (treedef, tuple((np.shape(x), np.asarray(x).dtype.kind) for x in leaves), jax.config.jax_enable_x64)
    if key not in _COMPILED:  # configs that differ only in traced values share one executable
        _COMPILED[key] = jax.jit(ismpc.simulate).lower(cfg).compile()
    compiled = _COMPILED[key]
    t1 = time.perf_counter()
    traj = compiled(cfg)
    jax.block_until_ready(traj)
    t2 = time.perf_counter()
    data = ismpc.to_numpy(traj)
    K = len(data["time"])
    return traj, data, {"compile_s": t1 - t0, "run_s": t2 - t1, "steps_per_s": K / max(t2 - t1, 1e-9)}


def savez(path: Path, runs: Mapping[str, Mapping[str, Any]]) -> None:
    """One .npz for several runs: key '<run>__<field>'."""
    import numpy as np

    flat = {f"{run}__{key}": np.asarray(value) for run, data in runs.items() for key, value in data.items()}
    np.savez(path, **flat)


def region_along(cfg, zmp):
    """Feasibility region of Prop. 4 at every MPC step of a run (exact for the discrete QP, θ = 0).

    The footstep plan does not depend on the MPC state, so the gait is replayed (plan, advance) and at
    step k the region is computed from the timeline and the run's ZMP x_z^k (which enters through
    the share of the current sample). Returns (lo, hi), each (K, 2) with columns x and y.
    """
    import jax
    import jax.numpy as jnp

    from ismpc_jax import config, feasibility, footsteps, lip, timeline

    def fn(c, zmp):
        m = c.mpc
        C, P, delta = m.control_samples, m.preview_samples, m.sampling_time
        eta = lip.eta(c.robot.com_height, c.robot.gravity)
        given = footsteps.given_sequence(c) if c.footsteps.mode == "given" else None

        def body(gait, inputs):
            t, z = inputs
            plan = footsteps.plan(c, gait, t, given=given)
            tl = timeline.timeline(plan, t, delta, P)
            lo, hi = feasibility.region(tl, z, eta, delta, C, P, m.tail, m.residual_tail)
            return footsteps.advance(gait, plan, t + m.period), (lo, hi)

        times = m.period * jnp.arange(zmp.shape[0], dtype=zmp.dtype)
        _, (lo, hi) = jax.lax.scan(body, footsteps.initial_gait_state(c), (times, zmp))
        return lo, hi

    c = config.cast(cfg)
    z = jnp.asarray(zmp, dtype=jnp.zeros(()).dtype)
    lo, hi = jax.jit(fn)(c, z)
    return jax.device_get(lo), jax.device_get(hi)


def finish(ok: bool, summary: str, failures: list[str], label: str = "REPRODUCED") -> None:
    """Print the summary, then ``label`` and exit 0 if the checks hold, else "NOT <label>: reasons" and exit 1.

    ``label`` is REPRODUCED for an outcome the thesis reports, CONSISTENT for a check that the model
    agrees with itself (an identity of the LIP, not a physics result)."""
    print(summary)
    if ok:
        print(label)
        sys.exit(0)
    print(f"NOT {label}: " + "; ".join(failures))
    sys.exit(1)