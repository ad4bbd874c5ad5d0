"""The README's picture: the NAO-like MJX robot walking through Fig. 7.4's lateral push, as a GIF and a frame strip.

Fig. 7.4's settings (configs/nao_robust_push.toml, docs/parameters.md#nao-robust): 3.2 N along +y from t = 2.5 s
(rising over 0.5 s), robust IS-MPC with the known w and the saturated restriction, r = 0.071 from Prop. 7. In MJX
the push is a world force on the torso (``[mjx] force_constant``, the same onset and ramp); the MJX settings are
those of the MJX NAO walks (configs/mjx_nao_walk.toml: the feed-forward inner loop, kv × 1.8, a 4 cm swing
height). ``CONFIG`` below is the whole experiment: switching the MPC's feedback is its ``feedback = ...`` line
(or ``--set mjx.feedback='"com"'``). The MJX rollout's "known" compensation is the true w of the force
(``rollout.known_disturbance``), not the 90 % of it that the LIP experiment tells the MPC.

Writes, into --out (default docs/img): ``nao_push.gif`` (the walk, 6 s), ``nao_push_strip.png`` (6 frames from
t = 2 s), and beside them nothing else; the trajectory goes to --trajectory (default
results/render_push/trajectory.npz, not committed, with config.toml and summary.json), and a second run renders
from it without simulating again (--from-trajectory). Prints the rollout's outcome; exits 1 when the robot fell
or the MPC failed (the pictures are written all the same).

    MUJOCO_GL=egl python experiments/render_push.py [--view iso] [--fps 8] [--width 320 --height 240]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]

CONFIG = """\
extends = "nao_robust_push.toml"   # Fig. 7.4 at the LIP level: nao-robust, 3.2 N from 2.5 s, r = 0.071

[gait]
step_height = 0.04     # as the MJX NAO walks: with the preset's 0.02 m the swing foot grazes the floor

[mjx]
timestep = 0.002       # 5 physics steps per re-solve (0.01 s)
feedback = "none"      # open loop: the MPC propagates its own LIP; "com" for the measured-state feedback
inner_loop = "feedforward"
kv_scale = 1.8
force_constant = [0.0, 3.2]   # the push of Fig. 7.4 on the torso [N], +y
force_onset = 2.5
force_ramp = 0.5
"""


def load(changes: dict | None = None):
    """(Config, Mjx) of :data:`CONFIG` (``extends`` resolved against configs/), with dotted overrides."""
    from ismpc_jax.sim import options

    cfg, opts = options.loads(CONFIG, origin=ROOT / "configs" / "render_push.toml")
    if changes:
        cfg, opts = options.override(cfg, opts, changes)
    return cfg, opts


def simulate(changes: dict, folder: Path) -> dict:
    """Run the rollout (float64), write trajectory.npz, config.toml and summary.json into ``folder``."""
    import jax

    jax.config.update("jax_enable_x64", True)
    from ismpc_jax.sim import options, rollout

    cfg, opts = load(changes)
    opts = options.from_dict({"record": True}, base=opts)
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "config.toml").write_text(options.to_toml(cfg, opts))
    start = time.perf_counter()
    arrays = rollout.to_numpy(rollout.simulate(cfg, opts))
    wall = time.perf_counter() - start
    np.savez_compressed(folder / "trajectory.npz", **arrays)
    summary = {k: np.asarray(v).tolist() for k, v in arrays.items() if not k.startswith("record_")}
    summary["wall_time_s"] = wall
    (folder / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    print(f"rollout: {wall:.0f} s (compile included)", file=sys.stderr)
    return arrays


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", type=Path, default=ROOT / "docs" / "img")
    p.add_argument("--trajectory", type=Path, default=ROOT / "results" / "render_push")
    p.add_argument("--from-trajectory", action="store_true", help="render the saved trajectory, do not simulate")
    p.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE", help="override a setting")
    p.add_argument("--view", default="iso", choices=("iso", "side", "front", "rear"))
    p.add_argument("--fps", type=float, default=8.0)
    p.add_argument("--width", type=int, default=320)
    p.add_argument("--height", type=int, default=240)
    p.add_argument("--strip-from", type=float, default=2.0, help="the frame strip's first time [s]")
    args = p.parse_args(argv)
    os.environ.setdefault("MUJOCO_GL", "egl")  # before mujoco is imported

    from ismpc_jax.sim import cli, render

    if args.from_trajectory:
        with np.load(args.trajectory / "trajectory.npz") as data:
            arrays = {k: data[k] for k in data.files}
    else:
        arrays = simulate(cli.parse_changes(args.set), args.trajectory)
    survived = bool(arrays["survived"])
    print(f"survived {survived}, fell {bool(arrays['fallen'])} at {float(arrays['fall_time']):.2f} s, MPC failed "
          f"{bool(arrays['mpc_failed'])} at {float(arrays['mpc_failed_time']):.2f} s, ZMP inside the support polygon "
          f"{float(arrays['zmp_inside_fraction']):.1%} of the time")

    t, qpos = arrays["record_time"], arrays["record_qpos"]
    gif = render.render_rollout("nao", t, qpos, args.out / "nao_push.gif", fps=args.fps, height=args.height,
                                width=args.width, view=args.view, record=arrays)
    strip = render.render_rollout("nao", t, qpos, args.out / "nao_push_strip.png", height=args.height, width=args.width,
                                  view=args.view, record=arrays, strip=6, start=args.strip_from)
    for path in (gif, strip):
        print(f"wrote {path} ({path.stat().st_size / 1e6:.2f} MB)")
    return 0 if survived else 1


if __name__ == "__main__":
    sys.exit(main())
