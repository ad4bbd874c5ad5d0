"""Shared plumbing of the MJX Ch. 7 figure scripts (mjx_fig7_4_push.py … mjx_fig7_7_observer_varying.py).

Config: configs/mjx_nao_ch7.toml (Sect. 7.6's nao-robust set on the MJX NAO-like model). Every run of a figure is an
:class:`Instance` of one of two compiled programs, each one ``jax.vmap`` of ``rollout.rollout`` over stacked configs
and MJX options (only traced values differ inside a program):

- ``known``: robust.compensation = "known" with the saturated restriction (7.8) at a given r, and the w the MPC is
  told being ``seen_gain ⊙ w + seen_bias`` of the true w (disturbance.seen = "affine"). r = 0 is no restriction
  (R(t) = min(0 t, d/2) = 0), and gain = bias = 0 tells the MPC w = 0, which is nominal IS-MPC: so the nominal runs
  of every figure, the push's 90 % and the slope's fixed mid-range w_m all share this one program;
- ``observer``: robust.compensation = "observer" (Sect. 7.5, ŵ from the measured CoM and ZMP), no restriction.

The MJX model weighs 5.3 kg, the thesis's NAO 4.5 kg (3.2 N ↔ 0.71 m/s²): the thesis's forces are scaled by
5.3 / 4.5 so that w = F/m is the thesis's, and they act through the whole-body CoM (``mjx.force_point = "com"``),
as the LIP's w assumes (docs/deviations.md#mjx-ch7). ``mjx.feedback_gain`` is traced, so every instance runs at
gain 0.1 (the config's measured-state feedback, the verdict) and at gain 0 (open loop), in the same program.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path
from typing import Any, Mapping

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / "configs" / "mjx_nao_ch7.toml"
THESIS_MASS = 4.5  # [kg] of the thesis's NAO: 3.2 N ↔ 0.71 m/s² in Sect. 7.6
FEEDBACK = {"com": 0.1, "open": 0.0}  # run label → mjx.feedback_gain (0: open loop); "com" is the verdict's
VERDICT = "com"
PROGRAMS = {
    "known": {"robust.compensation": "known", "robust.restriction": "saturated", "robust.slope_rule": "given",
              "robust.restriction_margin": 0.0, "disturbance.seen": "affine"},
    "observer": {"robust.compensation": "observer", "robust.restriction": "none"},
}

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import finish, results_dir  # noqa: E402,F401


@dataclasses.dataclass(frozen=True)
class Instance:
    """One run of a figure: its program, the traced config changes and the MJX options (forces, slope)."""

    name: str
    program: str
    config: Mapping[str, Any]
    mjx: Mapping[str, Any]


def parse_args(description: str, argv=None) -> argparse.Namespace:
    """--out (default results/), --duration (default the figure's) and --config; turns x64 on."""
    p = argparse.ArgumentParser(description=description)
    p.add_argument("--out", type=Path, default=ROOT / "results", help="results root (default results/)")
    p.add_argument("--config", type=Path, default=CONFIG)
    p.add_argument("--duration", type=float, default=None, help="simulated time [s] (default: the figure's)")
    args = p.parse_args(argv)
    import jax

    jax.config.update("jax_enable_x64", True)
    return args


def model_mass(robot: str = "nao") -> float:
    """Total mass [kg] of the MJX model."""
    from ismpc_jax.sim import rollout

    return float(np.sum(np.asarray(rollout.robot(robot).model.body_mass)))


def force_scale(robot: str = "nao") -> float:
    """MJX force per thesis force: model mass / the thesis's 4.5 kg (same w = F/m)."""
    return model_mass(robot) / THESIS_MASS


def known(name: str, r: float, gain: float = 0.0, bias=(0.0, 0.0), dmax: float = 0.0, **mjx) -> Instance:
    """A run of the ``known`` program: r [m/s] (0: no restriction), told w = gain w + bias (gain = bias = 0: nominal)."""
    cfg = {"robust.restriction_slope": r, "disturbance.seen_gain": [gain, gain], "disturbance.seen_bias": list(bias),
           "robust.disturbance_range": dmax}
    return Instance(name, "known", cfg, mjx)


def observer(name: str, **mjx) -> Instance:
    """A run of the ``observer`` program (Sect. 7.5, no restriction)."""
    return Instance(name, "observer", {}, mjx)


def with_feedback(instances: list[Instance]) -> list[Instance]:
    """Each instance at every FEEDBACK gain, named '<name>/<feedback>'."""
    return [dataclasses.replace(i, name=f"{i.name}/{fb}", mjx={**i.mjx, "feedback_gain": g})
            for i in instances for fb, g in FEEDBACK.items()]


def figure_main(doc: str, name: str, instances, write, argv=None, duration: float | None = None) -> None:
    """A figure script's main: parse, run ``instances()`` (a callable, after any checks in it), ``write`` the results
    under results_dir(out, name), and exit with the verdict; ``duration`` [s]: the figure's default."""
    args = parse_args(doc.splitlines()[0], argv)
    start = time.perf_counter()
    runs, walls = run(instances(), args.config, args.duration or duration)
    failures, text = write(runs, walls, results_dir(args.out, name), start)
    finish(not failures, text, failures)


def run(instances: list[Instance], config_path: Path = CONFIG, duration: float | None = None,
        record: bool = True) -> tuple[dict[str, dict], dict[str, float]]:
    """Run the instances, one compiled program per program name. Returns ({name: NumPy outcome}, {program: wall s})."""
    import jax

    from ismpc_jax import config
    from ismpc_jax.sim import options, rollout

    base_cfg, base_opts = options.load(config_path)
    if duration is not None:
        base_cfg = config.override(base_cfg, {"simulation.duration": duration})
    if not record:
        base_opts = options.from_dict({"record": False}, base=base_opts)
    out, walls = {}, {}
    # one compiled program per program name and carried pendulum (a static option: it is the model's structure)
    for program in dict.fromkeys(program_key(i) for i in instances):
        batch = [i for i in instances if program_key(i) == program]
        cfgs, opts = [], []
        for i in batch:
            c, o = options.override(base_cfg, base_opts, {**PROGRAMS[i.program], **i.config,
                                                           **{f"mjx.{k}": v for k, v in i.mjx.items()}})
            cfgs.append(c)
            opts.append(o)
        rb = rollout.robot_for(cfgs[0], opts[0])
        t0 = time.perf_counter()
        fn = jax.jit(jax.vmap(lambda c, o: rollout.rollout(rb, c, o)))
        result = jax.block_until_ready(fn(config.stack(cfgs), options.stack(opts)))
        walls[program] = time.perf_counter() - t0
        print(f"{program}: {len(batch)} instances, {base_cfg.simulation.duration:g} s each, in {walls[program]:.0f} s "
              "(compile included)", file=sys.stderr, flush=True)
        arrays = rollout.to_numpy(result)
        for k, i in enumerate(batch):
            out[i.name] = {key: value[k] for key, value in arrays.items()}
            out[i.name]["config"] = options.to_toml(cfgs[k], opts[k])
    return out, walls


def program_key(i: Instance) -> str:
    """The compiled program an instance runs in: its program's name, plus its carried pendulum (mass, length) if any."""
    from ismpc_jax.sim.options import Mjx

    mass = float(i.mjx.get("pendulum_mass", Mjx.pendulum_mass))
    length = float(i.mjx.get("pendulum_length", Mjx.pendulum_length))
    return i.program if mass <= 0 else f"{i.program}+pendulum({mass:g} kg, {length:g} m)"


def outcome(d: Mapping[str, Any]) -> str:
    """'survived' or what ended the run, with its time."""
    parts = []
    if bool(d["fallen"]):
        parts.append(f"fell at {float(d['fall_time']):.2f} s")
    if bool(d["mpc_failed"]):
        parts.append(f"MPC failed at {float(d['mpc_failed_time']):.2f} s")
    return "survived" if not parts else ", ".join(parts)


def survived(d: Mapping[str, Any]) -> bool:
    return bool(d["survived"])


def table(runs: Mapping[str, Mapping[str, Any]], rows: Mapping[str, str]) -> list[str]:
    """Markdown rows: run, what it is, outcome, measured ZMP inside the polygon, single-support ZMP error rms."""
    lines = ["| run | setting | outcome | ZMP inside polygon | ZMP error SS rms [mm] |", "|---|---|---|---:|---:|"]
    for name, text in rows.items():
        if name not in runs:  # a reduced run without the open-loop variants
            continue
        d = runs[name]
        lines.append(f"| {name} | {text} | {outcome(d)} | {float(d['zmp_inside_fraction']):.3f} | "
                     f"{float(d['zmp_error_ss_rms']) * 1e3:.1f} |")
    return lines


def save(out: Path, name: str, runs: Mapping[str, Mapping[str, Any]], text: str) -> None:
    """results/<name>/{<name>.md, <name>.npz, config_<run>.toml}."""
    for run_name, d in runs.items():
        (out / f"config_{run_name.replace('/', '_')}.toml").write_text(d["config"])
    flat = {f"{r.replace('/', '_')}__{k}": np.asarray(v) for r, d in runs.items() for k, v in d.items() if k != "config"}
    np.savez_compressed(out / f"{name}.npz", **flat)
    (out / f"{name}.md").write_text(text)


def plot(path: Path, runs: Mapping[str, Mapping[str, Any]], names: list[str], axis: int, title: str, mass: float,
         compensation: bool = True, lower=None) -> None:
    """Per run: measured CoM and ZMP and the nominal ZMP on ``axis`` (top), and w used against the true F/m (bottom);
    ``lower(ax, name, run)``: draws the bottom row instead (with ``compensation``)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    names = [n for n in names if n in runs]
    rows = 2 if compensation else 1
    fig = Figure(figsize=(3.6 * len(names), 2.8 * rows), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(rows, len(names), squeeze=False, sharex=True)
    for j, n in enumerate(names):
        d = runs[n]
        t, valid = d["record_time"], d["record_valid"].astype(bool)
        ax = axes[0, j]
        lo = d["record_box_center"][:, axis] - d["record_box_half"][:, axis]
        hi = d["record_box_center"][:, axis] + d["record_box_half"][:, axis]
        ax.plot(t[valid], lo[valid], color="m", lw=0.6)
        ax.plot(t[valid], hi[valid], color="m", lw=0.6)
        ax.plot(t[valid], d["record_zmp"][valid, axis], color="0.5", lw=0.6, label="measured ZMP")
        ax.plot(t[valid], d["record_zmp_reference"][valid, axis], color="k", lw=0.9, label="nominal ZMP")
        ax.plot(t[valid], d["record_com"][valid, axis], color="r", lw=1.1, label="measured CoM")
        for key, style in (("fall_time", ":"), ("mpc_failed_time", "--")):
            if float(d[key]) >= 0:
                ax.axvline(float(d[key]), color="0.3", ls=style, lw=0.8)
        ax.set_title(f"{n}: {outcome(d)}", fontsize=8)
        ax.set_ylabel(f"{'xy'[axis]} [m]")
        if compensation and lower is not None:
            lower(axes[1, j], n, d)
        elif compensation:
            b = axes[1, j]
            b.plot(t, d["record_force"][:, axis] / mass, color="k", ls="--", lw=0.8, label="F / m")
            b.plot(t, d["record_compensation"][:, axis], color="tab:blue", lw=1.0, label="w used")
            b.set_ylabel("w [m/s²]")
        axes[-1, j].set_xlabel("t [s]")
    axes[0, 0].legend(fontsize=6)
    if compensation:
        axes[1, 0].legend(fontsize=6)
    fig.suptitle(title, fontsize=10)
    fig.savefig(path, dpi=110)


def judge(runs: Mapping[str, Mapping[str, Any]], must_fail: list[str], must_survive: list[str]) -> list[str]:
    """The thesis's outcome as checks: the measured reason for each run whose outcome is not the thesis's."""
    failures = []
    for n in must_fail:
        d = runs[n]
        if survived(d):
            failures.append(f"{n} survived: its MPC stayed feasible and the measured ZMP stayed inside the support "
                            f"polygon {float(d['zmp_inside_fraction']):.1%} of the time")
    for n in must_survive:
        d = runs[n]
        if not survived(d):
            failures.append(f"{n} {outcome(d)}")
    return failures


def inner_loop(runs: Mapping[str, Mapping[str, Any]]) -> str:
    """One line: the runs' swing-sole correction (mjx.swing_attitude_feedback / swing_position_feedback), part of our
    robot's inner loop, not a thesis parameter (docs/deviations.md#mjx-ch7-swing)."""
    import tomllib

    settings = sorted({(m.get("swing_attitude_feedback", 0.0), m.get("swing_position_feedback", 0.0))
                       for m in (tomllib.loads(d["config"]).get("mjx", {}) for d in runs.values() if "config" in d)})
    text = ", ".join(f"{a:g} / {b:g}" for a, b in settings) or "not recorded"
    return (f"Inner loop (ours, not a thesis parameter): swing-sole correction mjx.swing_attitude_feedback / "
            f"swing_position_feedback = {text} (docs/mjx_models.md#swing-landing, docs/deviations.md#mjx-ch7-swing).")


def report(name: str, title: str, runs, rows: Mapping[str, str], header: list[str], walls: Mapping[str, float],
           failures: list[str], out: Path, start: float, note: str = "") -> str:
    """The figure's markdown summary: note, header lines, the table, the verdict with its reasons, the wall times."""
    verdict = "REPRODUCED" if not failures else "NOT REPRODUCED: " + "; ".join(failures)
    lines = [f"# {title}", ""] + ([note, ""] if note else []) + header + [inner_loop(runs)] + [""] + table(runs, rows)
    lines += ["", f"Verdict (feedback '{VERDICT}', gain {FEEDBACK[VERDICT]:g}; open loop reported): {verdict}", ""]
    lines += [f"- program {p}: {w:.0f} s (compile included)" for p, w in walls.items()]
    lines += [f"- total {time.perf_counter() - start:.0f} s; wrote {out}"]
    return "\n".join(lines) + "\n"
