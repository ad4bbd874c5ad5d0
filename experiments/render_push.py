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

``--figure 7.4``: the reproduced Fig. 7.4 in MJX instead, the runs of its verdict exactly as
``experiments/mjx_fig7_all.py --verdict-only --figures 7.4`` makes them (the instances of mjx_fig7_all.instances,
configs/mjx_nao_ch7.toml, feedback "com" 0.1, 6 s, one compiled program; docs/deviations.md#mjx-ch7-swing). Each run's
trajectory.npz, config.toml and summary.json go to --trajectory/<run>/ (default results/render_fig7_4/, as ``ismpc
render --trajectory`` reads them); writes ``nao_fig7_4.gif`` (r = 0.071), ``nao_fig7_4_nominal.gif`` (nominal, r = 0)
and ``nao_fig7_4_strip.png`` (both, one row each, 6 frames from --strip-from), with the renderer of ``ismpc render``
and the world of each run's config.toml. Prints the verdict; exits 1 when it is not the thesis's outcome.

    MUJOCO_GL=egl python experiments/render_push.py --figure 7.4 [--from-trajectory]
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
sys.path.insert(0, str(ROOT / "experiments"))
import mjx_fig7_4_push as fig4  # noqa: E402  (these three import neither jax nor mujoco: MUJOCO_GL is set later)
import mjx_fig7_all as fig_all  # noqa: E402
import mjx_fig7_common as common  # noqa: E402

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


FIGURE_GIFS = {"push_robust": "nao_fig7_4.gif", "push_nominal": "nao_fig7_4_nominal.gif"}  # the run → its GIF
FIGURE_STRIP = "nao_fig7_4_strip.png"


def figure_instances():
    """(instances, duration [s]) of the Fig. 7.4 verdict, as ``mjx_fig7_all.py --verdict-only --figures 7.4`` runs it."""
    return fig_all.instances(verdict_only=True, figures=(fig_all.figure("7.4"),)), fig_all.DURATION


def figure_runs() -> dict[str, str]:
    """{run name: its folder name} of the runs the pictures show (the verdict's feedback), robust first."""
    return {f"{run}/{common.VERDICT}": f"{run}_{common.VERDICT}" for run in FIGURE_GIFS}


def save_run(d: dict, folder: Path) -> None:
    """One run of ``mjx_fig7_common.run`` as ``ismpc simulate`` writes it: trajectory.npz, config.toml, summary.json."""
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "config.toml").write_text(d["config"])
    arrays = {k: np.asarray(v) for k, v in d.items() if k != "config"}
    np.savez_compressed(folder / "trajectory.npz", **arrays)
    summary = {k: v.tolist() for k, v in arrays.items() if not k.startswith("record_")}
    (folder / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")


def simulate_figure(folder: Path) -> list[str]:
    """Run the Fig. 7.4 verdict's instances, save each under ``folder``/<run>; the verdict's failures (none: REPRODUCED)."""
    import jax

    jax.config.update("jax_enable_x64", True)  # as mjx_fig7_all.py
    instances, duration = figure_instances()
    start = time.perf_counter()
    runs, _ = common.run(instances, duration=duration)
    print(f"rollouts: {time.perf_counter() - start:.0f} s (compile included)", file=sys.stderr)
    for name, d in runs.items():
        save_run(d, folder / name.replace("/", "_"))
        print(f"{name}: {common.outcome(d)}, measured ZMP inside the polygon {float(d['zmp_inside_fraction']):.1%}")
    failures = fig4.verdict(runs)
    (folder / "verdict.txt").write_text("REPRODUCED\n" if not failures else "NOT REPRODUCED: " + "; ".join(failures) + "\n")
    return failures


def render_figure(args) -> int:
    """Render the saved Fig. 7.4 runs (``args.trajectory``/<run>/) as ``ismpc render --trajectory`` does: GIFs, a strip."""
    import tempfile

    from PIL import Image, ImageDraw

    from ismpc_jax.sim import options, render, rollout

    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for (run, folder), gif in zip(figure_runs().items(), FIGURE_GIFS.values()):
            cfg, opts = options.load(args.trajectory / folder / "config.toml")
            with np.load(args.trajectory / folder / "trajectory.npz") as data:
                arrays = {k: data[k] for k in data.files}
            scene = rollout.scene_mj_model(cfg, opts)
            t, qpos = arrays["record_time"], arrays["record_qpos"]
            kw = dict(height=args.height, width=args.width, view=args.view, record=arrays, mj_model=scene)
            path = render.render_rollout(cfg.robot.name, t, qpos, args.out / gif, fps=args.fps, **kw)
            print(f"{run}: {common.outcome(arrays)}; wrote {path} ({path.stat().st_size / 1e6:.2f} MB)")
            strip = render.render_rollout(cfg.robot.name, t, qpos, Path(tmp) / f"{folder}.png", strip=6,
                                          start=args.strip_from, **kw)
            text = (f"Fig. 7.4 in MJX, {run}: r = {float(cfg.robust.restriction_slope):g} m/s, feedback gain "
                    f"{float(opts.feedback_gain):g}: {common.outcome(arrays)}")
            rows.append((text, Image.open(strip).convert("RGB")))
        title = 14  # [px] of each row's title line
        width = max(im.width for _, im in rows)
        sheet = Image.new("RGB", (width, sum(title + im.height for _, im in rows)), "white")
        draw, y = ImageDraw.Draw(sheet), 0
        for text, im in rows:
            draw.text((6, y + 1), text, fill=(0, 0, 0))
            sheet.paste(im, (0, y + title))
            y += title + im.height
        path = args.out / FIGURE_STRIP
        sheet.save(path, optimize=True)
        print(f"wrote {path} ({path.stat().st_size / 1e6:.2f} MB)")
    verdict = (args.trajectory / "verdict.txt").read_text().strip()
    print(f"Fig. 7.4 verdict of these runs: {verdict}")
    return 0 if verdict == "REPRODUCED" else 1


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", type=Path, default=ROOT / "docs" / "img")
    p.add_argument("--figure", choices=("7.4",), default=None,
                   help="the reproduced Fig. 7.4 in MJX (its verdict's runs) instead of the open-loop picture")
    p.add_argument("--trajectory", type=Path, default=None,
                   help="trajectory folder (default results/render_push, with --figure results/render_fig7_4)")
    p.add_argument("--from-trajectory", action="store_true", help="render the saved trajectory, do not simulate")
    p.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE", help="override a setting")
    p.add_argument("--view", default="iso", choices=("iso", "side", "front", "rear"))
    p.add_argument("--fps", type=float, default=8.0)
    p.add_argument("--width", type=int, default=320)
    p.add_argument("--height", type=int, default=240)
    p.add_argument("--strip-from", type=float, default=2.0, help="the frame strip's first time [s]")
    args = p.parse_args(argv)
    os.environ.setdefault("MUJOCO_GL", "egl")  # before mujoco is imported
    if args.trajectory is None:
        args.trajectory = ROOT / "results" / ("render_push" if args.figure is None else "render_fig7_4")
    if args.figure is not None:
        if args.set:
            p.error("--set changes the run: --figure renders the verdict's runs as they are")
        if not args.from_trajectory:
            simulate_figure(args.trajectory)
        return render_figure(args)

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
