"""Issue 13, map 2: the largest unknown impulse, constant force and slope the MJX robot survives, per scheme,
direction and phase, beside the LIP-level predictions (Prop. 4's region at the push; Prop. 7's tolerated Δ for
the restriction; the box's static bound η² d/2 for a constant w).

Runs (or resumes) the sweeps configs/sweeps/mjx_robustness_margins{,_force,_slope}.toml (``--reduced``: a
CPU-sized copy of the impulse sweep, 2 schemes (nominal, restriction) x 4 directions x 1 phase x 6 impulses,
2.5 s rollouts, into results/mjx_robustness_margins_reduced; labelled as such), or reads finished results folders
(``--results DIR`` for the impulse sweep, ``--force-results``, ``--slope-results`` for the others, e.g. of
``ismpc sweep configs/sweeps/mjx_robustness_margins.toml --out DIR``), then writes into --out:
``mjx_robustness_margins.md`` (the tables, ``sim.margin_map.table``) and ``mjx_robustness_margins.png`` (a polar
plot per phase, ``sim.margin_map.draw``).

    python experiments/mjx_robustness_margins.py --reduced --out experiments/results/mjx_robustness_margins_reduced
    python experiments/mjx_robustness_margins.py --results DIR [--force-results DIR2 --slope-results DIR3] --out OUT
"""

from __future__ import annotations

import argparse
import math
import re
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SPECS = ROOT / "configs" / "sweeps"
SPEC = SPECS / "mjx_robustness_margins.toml"
REDUCED = dict(directions=4, impulses=6, top=1.5, phase=0.2, duration=2.5)
REDUCED_FORCE = 10.0  # [N], --reduced-force


def reduced_spec(kind: str = "") -> str:
    """A sweep at CPU size (``REDUCED``): the impulse sweep (``kind`` "") or the force sweep ("_force", forces
    0 ... ``REDUCED_FORCE`` N), nominal and restriction only (one compiled program), ``base`` made absolute so that
    the copy loads from anywhere."""
    r = REDUCED
    text = (SPECS / f"mjx_robustness_margins{kind}.toml").read_text()
    text = text.replace('base = "../nao_robust.toml"', f'base = "{(ROOT / "configs" / "nao_robust.toml").as_posix()}"')
    text = text.replace(f'name = "mjx_robustness_margins{kind}"', f'name = "mjx_robustness_margins{kind}_reduced"')
    text = text.replace('values = ["none", "observer"]', 'values = ["none"]')
    text = text.replace("values = [false, true]", "values = [false]")
    text = re.sub(r"linspace = \[0.0, 5.497787143782138, 8\]", f"linspace = [0.0, {2 * math.pi * (1 - 1 / r['directions'])!r}, {r['directions']}]", text)
    text = text.replace("values = [0.2, 0.5, 0.8]", f"values = [{r['phase']}]")
    text = re.sub(r"linspace = \[0.0, 2.75, 56\]", f"linspace = [0.0, {r['top']}, {r['impulses']}]", text)
    text = re.sub(r"linspace = \[0.0, 19.5, 40\]", f"linspace = [0.0, {REDUCED_FORCE}, {r['impulses']}]", text)
    text = re.sub(r"simulation.duration = 3.5 .*", f"simulation.duration = {r['duration']}  # reduced: 0.9 s after the push, 1 s after the force", text)
    text = re.sub(r"chunk_size = \d+", f"chunk_size = {2 * r['directions'] * r['impulses']}", text)
    return text


CPU_NOTE = "the shared 2-core CPU of the development machine (load about 10 from other jobs)"


def timing(results) -> str:
    """Compile and run seconds of the sweep's own runs (its manifest), and their devices."""
    runs = results.manifest.get("runs", [])
    compile_s = sum(sum(r.get("compile_s", {}).values()) for r in runs)
    busy = sum(r.get("busy_s", 0.0) for r in runs)
    kinds = sorted({k for r in runs for k in r.get("devices", {}).get("kinds", [])})
    return f"sweep: compile {compile_s:.0f} s + run {busy:.0f} s on {', '.join(kinds) or '?'} ({len(runs)} run(s))"


def lip_numbers(spec) -> dict:
    """The LIP-level predictions that do not depend on the push's state, from the sweep's base config: η, m, and
    per restriction slope r its tolerated Δ (Prop. 7, (7.11) solved for Δ_max with the saturated 𝓡 (7.17)), and
    the box's static bound η² d/2 on a constant w."""
    import numpy as np

    from ismpc_jax import lip, robust
    from ismpc_jax.sim import impulse_sweep, kick_sweep, rollout

    cfg = spec.groups()[0].cfg
    eta = float(lip.eta(cfg.robot.com_height, cfg.robot.gravity))
    opts = kick_sweep.mjx_options({k: v for k, v in spec.family_settings.get("impulse", {}).items() if k != "known"})
    mass = float(impulse_sweep.total_mass(rollout.robot(cfg.robot.name), opts))
    m, rb = cfg.mpc, cfg.robust
    tail = float(robust.tail_error_bound(eta, m.sampling_time, m.preview_horizon, 0.5))
    d = min(cfg.robot.zmp_box_x, cfg.robot.zmp_box_y)
    slopes = sorted({float(g.cfg.robust.restriction_slope) for g in spec.groups()} |
                    set(float(v) for a in spec.axes if a.name == "robust.restriction_slope" for v in a.values))
    tolerated = {}
    for r in slopes:
        if r <= 0:
            continue
        room = float(robust.saturated_restriction_gain(eta, m.sampling_time, m.control_horizon, r, d / 2 - rb.restriction_margin))
        tolerated[r] = max(room - tail, 0.0) / float(robust.disturbance_term(eta, m.sampling_time, 1.0))
    return {"eta": eta, "mass": mass, "delta": float(m.sampling_time), "gravity": float(cfg.robot.gravity),
            "tolerated": tolerated, "box_w": eta**2 * d / 2, "d": d, "tail": tail}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--results", type=Path, help="a finished (or partial) results folder of the impulse sweep")
    p.add_argument("--force-results", type=Path, help="... of mjx_robustness_margins_force.toml")
    p.add_argument("--slope-results", type=Path, help="... of mjx_robustness_margins_slope.toml")
    p.add_argument("--reduced", action="store_true", help="run the CPU-sized impulse sweep first")
    p.add_argument("--reduced-force", action="store_true",
                   help="with --reduced: also run the CPU-sized force sweep (forces 0 ... REDUCED_FORCE N, 1 s after the onset)")
    p.add_argument("--out", type=Path, default=ROOT / "experiments" / "results" / "mjx_robustness_margins")
    p.add_argument("--devices", default=None)
    args = p.parse_args(argv)

    import jax

    jax.config.update("jax_enable_x64", True)  # the sweep's dtype
    import numpy as np

    from ismpc_jax import sweep

    args.out.mkdir(parents=True, exist_ok=True)
    wall = None
    if args.reduced:
        spec = sweep.loads_spec(reduced_spec(), origin=args.out / "reduced.toml")
        start = time.perf_counter()
        results = sweep.run(spec, ROOT / "results" / "mjx_robustness_margins_reduced", devices=args.devices, plots=False)
        if args.reduced_force:
            fspec = sweep.loads_spec(reduced_spec("_force"), origin=args.out / "reduced_force.toml")
            args.force_results = ROOT / "results" / "mjx_robustness_margins_force_reduced"
            sweep.run(fspec, args.force_results, devices=args.devices, plots=False)
        wall = time.perf_counter() - start
    elif args.results:
        results = sweep.load(args.results)
        spec = sweep.loads_spec(SPEC.read_text(), origin=SPEC)
    else:
        p.error("give --results DIR or --reduced")
    from ismpc_jax.sim import margin_map

    lipn = lip_numbers(spec)
    device = ", ".join(sorted({f"{d.platform}:{getattr(d, 'device_kind', '?')}" for d in jax.devices()}))
    title = results.manifest.get("name", "")
    label = "REDUCED (CPU-sized: %s)" % ", ".join(f"{k} {v}" for k, v in REDUCED.items()) if args.reduced else "full size"
    impulses = margin_map.margins(results, "impulse.impulse", lip=margin_map.impulse_prediction(lipn["eta"]))
    lines = [f"# MJX robustness margins ({title}): {label}", "",
             f"{results.index.size} rollouts; {timing(results)}; this call: {'%.0f s' % wall if wall else 'read only'} on {device}"
             + (f"; `python experiments/mjx_robustness_margins.py {' '.join(sys.argv[1:] if argv is None else argv)}` on {CPU_NOTE}"
                if args.reduced else ""), "",
             f"LIP: η = {lipn['eta']:.3f} /s, m = {lipn['mass']:.2f} kg (the MJX model), δ = {lipn['delta']} s, "
             f"d = {lipn['d']} m; Prop. 7's tolerated Δ per restriction slope r (saturated at d/2, (7.11) with the "
             f"saturated 𝓡 (7.17)): " + ", ".join(f"r = {r:g} m/s: Δ = {t:.3f} m/s² (impulse Δ δ m = {t * lipn['delta'] * lipn['mass']:.4f} N s)"
                                                   for r, t in lipn["tolerated"].items()), "",
             "## Largest unknown impulse [N s]", "",
             margin_map.table(impulses, unit="N s", prop7={s: t * lipn["delta"] * lipn["mass"] for s, t in lipn["tolerated"].items()}), "",
             margin_map.NOTE_IMPULSE, ""]
    figures = [("impulse [N s]", impulses)]
    for name, folder, key, unit, scale in (("constant force", args.force_results, "impulse.force", "N", lipn["mass"]),
                                           ("slope", args.slope_results, "impulse.slope", "rad", None)):
        if folder is None:
            lines += [f"## Largest {name} [{unit}]", "", f"NOT MEASURED here (give --{'force' if unit == 'N' else 'slope'}-results).", ""]
            continue
        res = sweep.load(folder)
        to_unit = (lambda w: w * lipn["mass"]) if unit == "N" else (lambda w: math.asin(min(w / lipn["gravity"], 1.0)))
        found = margin_map.margins(res, key, lip=margin_map.constant(to_unit(lipn["box_w"])))
        lines += [f"## Largest {name} [{unit}]", "", f"{res.index.size} rollouts ({res.manifest.get('name', '')}); {timing(res)}", "",
                  margin_map.table(found, unit=unit, prop7={s: to_unit(t) for s, t in lipn["tolerated"].items()}), "",
                  margin_map.NOTE_CONSTANT, ""]
        figures.append((f"{name} [{unit}]", found))
    figure = margin_map.draw(figures, title=f"MJX robustness margins: {title} ({label.split(' ')[0].lower()})")
    figure.savefig(args.out / "mjx_robustness_margins.png", dpi=110)
    (args.out / "mjx_robustness_margins.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
