"""``ismpc simulate`` and ``ismpc render``: thin sub-commands over ``sim.rollout`` and ``sim.render``.

The main CLI wires them in with ``sim.cli.add_parsers(subparsers)``. Nothing heavy is imported here, so
that ``render`` can choose MuJoCo's GL backend before ``mujoco`` is first imported. ``--config`` is a file
or a preset name (the shipped MJX walks ``mjx_nao_walk``, ``mjx_hrp4_walk``, or a robot preset). Exit
status as ``ismpc --help`` lists it (``ismpc_jax.exit_codes``); ``simulate`` exits 1 when the robot fell
or the MPC failed (the results are written).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

from ismpc_jax.exit_codes import EPILOG, EnvironmentProblem, ExitCode, HelpFormatter, UsageError, prepare_output, subcommand
from ismpc_jax.exit_codes import run as run_command

__all__ = ["add_parsers", "parse_changes", "simulate", "render", "main"]


def parse_changes(items: list[str]) -> dict:
    """``key=value`` pairs (values parsed as TOML values, e.g. 0.1, "com", [1.0, 2.0], true)."""
    import tomllib

    out = {}
    for item in items or []:
        key, sep, value = item.partition("=")
        if not sep or "." not in key:
            raise UsageError(f"--set {item!r}: expected section.key=value, e.g. mjx.push_force=30")
        try:
            out[key.strip()] = tomllib.loads(f"v = {value.strip()}")["v"]
        except tomllib.TOMLDecodeError:
            out[key.strip()] = value.strip()  # a bare string
    return out


def _load(args: argparse.Namespace):
    from ismpc_jax import config
    from ismpc_jax.sim import options

    cfg, opts = options.load(config.find_config(args.config, "mjx"))  # a file, or a preset name
    changes = parse_changes(args.set)
    if getattr(args, "duration", None) is not None:
        changes["simulation.duration"] = args.duration
    if changes:
        cfg, opts = options.override(cfg, opts, changes)
    return cfg, opts


def simulate(args: argparse.Namespace) -> int:
    """Run one rollout; write config.toml, trajectory.npz, summary.json and the figures into --out."""
    if args.dtype == "float64":
        import jax

        jax.config.update("jax_enable_x64", True)
    from ismpc_jax.sim import options, plots, rollout

    cfg, opts = _load(args)
    if not opts.record:
        opts = options.from_dict({"record": True}, base=opts)
    out = prepare_output(args.out)
    (out / "config.toml").write_text(options.to_toml(cfg, opts))
    start = time.perf_counter()
    result = rollout.simulate(cfg, opts)
    arrays = rollout.to_numpy(result)
    elapsed = time.perf_counter() - start
    import numpy as np

    np.savez_compressed(out / "trajectory.npz", **arrays)
    summary = {k: np.asarray(v).tolist() for k, v in arrays.items() if not k.startswith("record_")}
    summary["wall_time_s"] = elapsed
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    title = f"{cfg.robot.name}: {Path(args.config).name}"
    plots.save(plots.top_view(arrays, float(cfg.robot.foot_length), float(cfg.robot.foot_width), title=title), out / "top_view.png")
    plots.save(plots.time_series(arrays, title=title), out / "time_series.png")
    print(plots.summary_text({k: v for k, v in arrays.items() if not k.startswith("record_")}))
    print(f"wall time {elapsed:.1f} s (compile included); wrote {out}/")
    return ExitCode.OK if bool(arrays["survived"]) else ExitCode.RUN_FAILED  # a fall or a failed MPC step


def render(args: argparse.Namespace) -> int:
    """Render a rollout (from --trajectory, or run --config first) to a GIF or MP4 with mujoco.Renderer."""
    os.environ.setdefault("MUJOCO_GL", "egl")
    import numpy as np

    out = Path(args.out)
    if args.strip and out.suffix.lower() != ".png":
        raise UsageError(f"--out {out}: a frame strip (--strip {args.strip}) is a .png")
    if not args.strip and out.suffix.lower() not in (".gif", ".mp4"):
        raise UsageError(f"--out {out}: the video must end in .gif or .mp4 (or give --strip N for a .png frame strip)")
    for flag, value, low in (("--fps", args.fps, 0.0), ("--width", args.width, 0), ("--height", args.height, 0)):
        if not value > low:
            raise UsageError(f"{flag} {value}: must be > {low}")
    if args.strip < 0:
        raise UsageError(f"--strip {args.strip}: must be >= 0")
    prepare_output(out.parent if str(out.parent) else ".")

    from ismpc_jax.sim import render as render_mod

    if args.trajectory:
        if not Path(args.trajectory).is_file():
            raise UsageError(f"--trajectory {args.trajectory}: no such file")
        arrays = np.load(args.trajectory)
        name, scene = args.robot, None
        config_file = Path(args.trajectory).with_name("config.toml")
        if config_file.exists():  # the world it ran in: stairs, a carried pendulum
            from ismpc_jax.sim import options, rollout

            cfg, opts = options.load(config_file)
            if name is None or name == cfg.robot.name:
                name, scene = cfg.robot.name, rollout.scene_mj_model(cfg, opts)
        elif name is None:
            raise UsageError(f"--robot is needed: no config.toml beside {args.trajectory}")
        arrays = {k: arrays[k] for k in arrays.files}
        t, qpos = arrays["record_time"], arrays["record_qpos"]
    elif args.config:
        from ismpc_jax.sim import options, rollout

        cfg, opts = _load(args)
        opts = options.from_dict({"record": True}, base=opts)
        arrays = rollout.to_numpy(rollout.simulate(cfg, opts))
        name, t, qpos = cfg.robot.name, arrays["record_time"], arrays["record_qpos"]
        scene = rollout.scene_mj_model(cfg, opts)
    else:
        raise UsageError("give --config (run and render) or --trajectory (render a saved trajectory.npz)")
    # the markers need the footsteps, the ZMPs and the CoM of the record; a bare posture file renders without them
    drawn = not args.no_markers and all(k in arrays for k in render_mod.MARKER_FIELDS)
    if not args.no_markers and not drawn:
        print(f"note: no markers drawn: the trajectory lacks {', '.join(k for k in render_mod.MARKER_FIELDS if k not in arrays)}",
              file=sys.stderr)
    try:
        path = render_mod.render_rollout(name, t, qpos, args.out, fps=args.fps, height=args.height, width=args.width,
                                         view=args.view, record=arrays if drawn else None, strip=args.strip,
                                         mj_model=scene)
    except render_mod.RenderError as exc:  # no GL backend: the message names EGL/OSMesa
        raise EnvironmentProblem(str(exc)) from None
    print(f"wrote {path}")
    return 0


def add_parsers(subparsers) -> None:
    """Add ``simulate`` and ``render`` to the main CLI's sub-parsers."""
    from ismpc_jax import config

    presets = ", ".join(config.preset_names("mjx") + config.preset_names())
    sim = subcommand(subparsers, "simulate", help="IS-MPC coupled to an MJX humanoid: one rollout, trajectories and plots")
    sim.add_argument("--config", required=True, metavar="FILE|PRESET",
                     help=f"experiment TOML with an [mjx] table (e.g. configs/mjx_hrp4_walk.toml), or a preset: {presets}")
    sim.add_argument("--out", required=True, help="output folder")
    sim.add_argument("--set", action="append", metavar="SECTION.KEY=VALUE", help="override a setting (repeatable)")
    sim.add_argument("--duration", type=float, help="override simulation.duration [s]")
    sim.add_argument("--dtype", choices=("float32", "float64"), default="float32")
    sim.set_defaults(func=simulate)

    ren = subcommand(subparsers, "render", help="video (.mp4), GIF or frame strip of a rollout with mujoco.Renderer (EGL or OSMesa)")
    ren.add_argument("--out", required=True, help="output .gif or .mp4")
    ren.add_argument("--config", metavar="FILE|PRESET", help="run this experiment TOML (or preset), then render it")
    ren.add_argument("--trajectory", help="render a trajectory.npz written by `ismpc simulate`")
    ren.add_argument("--robot", choices=("nao", "hrp4"), help="robot of --trajectory (default: from config.toml beside it)")
    ren.add_argument("--set", action="append", metavar="SECTION.KEY=VALUE", help="override a setting (repeatable)")
    ren.add_argument("--duration", type=float, help="override simulation.duration [s]")
    ren.add_argument("--fps", type=float, default=30.0)
    ren.add_argument("--width", type=int, default=480)
    ren.add_argument("--height", type=int, default=360)
    ren.add_argument("--view", choices=("iso", "side", "front", "rear"), default="iso",
                     help="camera direction; the camera follows the CoM (docs/mjx_models.md#render-colour-key)")
    ren.add_argument("--strip", type=int, default=0, metavar="N",
                     help="write a .png strip of N frames evenly spaced in time instead of a video")
    ren.add_argument("--no-markers", action="store_true",
                     help="the robot only: no footsteps, ZMPs, CoM or force arrow")
    ren.set_defaults(func=render)


def main(argv: list[str] | None = None) -> int:
    """Stand-alone entry point (``python -m ismpc_jax.sim.cli simulate ...``); ``ismpc simulate|render`` is the same."""
    parser = argparse.ArgumentParser(prog="ismpc", epilog=EPILOG, formatter_class=HelpFormatter)
    add_parsers(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(argv)
    return run_command(lambda: args.func(args))


if __name__ == "__main__":
    sys.exit(main())
