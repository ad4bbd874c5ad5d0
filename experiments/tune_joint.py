"""Several parameters at once: r alone, r with the saturation level, r with the observer poles, and all three.

Config: configs/tune_joint.toml (Prop. 7's setting with observer compensation and a saturated R; draws
about a constant mid-range, Δ_max = 0.2 m/s², no per-draw offset). Four runs of the
chance-constrained tuner (``tune.tune``, CVaR at ε' = 0.05 of the slack surrogate plus the area term) on
the same training draws, from the same start (r = 0, margin 0, poles −20 … −24 /s), each tuning a subset
of θ = (r, margin, poles) with the rest held at the start; then every tuned θ on --heldout common fresh
draws of the hard closed loop (key indices from 2^31 on). Writes results/tune_joint/{tune_joint.json,
tune_joint.md, tune_joint.png}.

Outcome checked (exit 1 otherwise): the joint optimum's J is no larger than any one-parameter optimum's
(it contains them all as special cases, up to Adam's path), and the loss fell in every run.

Run: ``python experiments/tune_joint.py [--out results] [--steps N] [--batch B] [--heldout N] [--duration S]``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
NAME = "tune_joint"
HELDOUT_START = 2**31
SLOPE, MARGIN, POLES = "robust.restriction_slope", "robust.restriction_margin", "robust.observer_poles"
RUNS = {"r": (SLOPE,), "r + margin": (SLOPE, MARGIN), "r + poles": (SLOPE, POLES), "r + margin + poles": (SLOPE, MARGIN, POLES)}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=ROOT / "results")
    parser.add_argument("--steps", type=int, default=None)
    parser.add_argument("--batch", type=int, default=None)
    parser.add_argument("--heldout", type=int, default=128)
    parser.add_argument("--duration", type=float, default=None, help="walking time per draw [s]")
    parser.add_argument("--chunk", type=int, default=0, help="draws per gradient evaluation (0: all)")
    args = parser.parse_args(argv)
    import jax

    jax.config.update("jax_enable_x64", True)
    import numpy as np

    from ismpc_jax import config, stats, tune

    start = time.perf_counter()
    full = tune.load_spec(ROOT / "configs" / f"{NAME}.toml")
    changes = {k: v for k, v in (("steps", args.steps), ("batch", args.batch)) if v is not None}
    base = full.base if args.duration is None else config.override(full.base, {"simulation.duration": args.duration})
    full = dataclasses.replace(full, base=base, chunk=args.chunk, **changes)
    tune.check_spec(full)
    out = Path(args.out) / NAME
    out.mkdir(parents=True, exist_ok=True)
    (out / "config.toml").write_text(config.to_toml(full.base))
    theta0 = dict(zip(full.params, np.split(tune.initial_theta(full), np.cumsum(tune.parameter_sizes(full.base,
                                                                                                       full.params))[:-1])))
    scale0 = dict(zip(full.params, full.step_scale))
    cfg = config.cast(full.base)
    test = tune.indexed_keys(full.seed, HELDOUT_START, args.heldout)
    runs = {}
    for name, params in RUNS.items():
        t0 = time.perf_counter()
        held_fixed = {p: theta0[p] for p in full.params if p not in params}
        c = tune.with_params(cfg, tuple(held_fixed), np.concatenate(list(held_fixed.values()))) if held_fixed else cfg
        spec = dataclasses.replace(full, base=c, params=params,
                                   initial=tuple(np.concatenate([theta0[p] for p in params])),
                                   step_scale=tuple(scale0[p] for p in params))
        hist = tune.tune(spec, lambda s, h: print(f"  {name} step {s}: θ = {np.round(h['theta'][-1], 5)}, "
                                                  f"J = {h['loss'][-1]:.4g}, violating {h['violating_draws'][-1]}",
                                                  flush=True))
        best = int(np.argmin(hist["loss"]))
        theta = hist["theta"][best]
        k = int(tune.count_failures(tune.lip_failure(spec, c), theta, test, args.heldout).sum())
        values = dict(zip(params, np.split(theta, np.cumsum(tune.parameter_sizes(c, params))[:-1])))
        full_theta = {p: (values[p] if p in values else theta0[p]).tolist() for p in full.params}
        runs[name] = {"params": list(params), "theta": full_theta, "loss": float(hist["loss"][best]),
                      "initial_loss": float(hist["loss"][0]), "area": float(hist["area"][best]),
                      "violating_draws": int(hist["violating_draws"][best]), "best_step": best,
                      "heldout": stats.rate(k, args.heldout).as_dict(), "seconds": time.perf_counter() - t0,
                      "loss_history": [float(v) for v in hist["loss"]]}
    device = jax.devices()[0]
    meta = {"batch": full.batch, "steps": full.steps, "cvar_level": full.training_level, "heldout": args.heldout,
            "duration": float(full.base.simulation.duration), "device": f"{device.device_kind} ({device.platform})",
            "wall_s": time.perf_counter() - start}
    (out / f"{NAME}.json").write_text(json.dumps({"meta": meta, "runs": runs}, indent=2) + "\n")
    text = _table(runs, meta)
    (out / f"{NAME}.md").write_text(text)
    _figure(runs, out / f"{NAME}.png")
    print(text)
    joint = runs["r + margin + poles"]["loss"]
    checks = {"the joint J is no larger than any one-parameter optimum's":
              all(joint <= r["loss"] * (1 + 1e-6) for r in runs.values()),
              "the loss fell in every run": all(r["loss"] < r["initial_loss"] for r in runs.values())}
    for what, ok in checks.items():
        print(f"  {'ok' if ok else 'FAILED'}: {what}")
    return 0 if all(checks.values()) else 1


def _table(runs, meta) -> str:
    head = (f"Joint tuning (`python experiments/tune_joint.py`; {meta['batch']} training draws, {meta['steps']} Adam "
            f"steps, CVaR at ε' = {meta['cvar_level']:g}, {meta['duration']:g} s walks, float64, {meta['device']}, "
            f"{meta['wall_s']:.0f} s). Each run tunes the listed fields from the same start, the others held there; "
            f"held-out: the hard closed loop on {meta['heldout']} common fresh draws (two-sided 95 % "
            f"Clopper–Pearson).\n\n")
    lines = ["| tuned | r [m/s] | margin [m] | observer poles [1/s] | J | removed area 𝒜 | training draws violating | "
             "held-out failures (95 % CI) |", "|" + "---|" * 8]
    for name, r in runs.items():
        th, h = r["theta"], r["heldout"]
        poles = ", ".join(f"{p:.1f}" for p in th[POLES])
        lines.append(f"| {name} | {th[SLOPE][0]:.5f} | {th[MARGIN][0]:.5f} | {poles} | {r['loss']:.4f} | "
                     f"{r['area']:.4f} | {r['violating_draws']} | {h['k']}/{h['n']} [{h['lower']:.3f}, {h['upper']:.3f}] |")
    return head + "\n".join(lines) + "\n"


def _figure(runs, path) -> None:
    from ismpc_jax import plots

    fig, axes = plots.new_figure(1, 1, size=(6.0, 3.8))
    ax = axes.flat[0]
    for name, r in runs.items():
        ax.plot(r["loss_history"], marker=".", label=name)
    ax.set_yscale("log")
    ax.set_xlabel("Adam iteration")
    ax.set_ylabel("J (CVaR surrogate + area)")
    ax.legend(loc="best", fontsize=8)
    fig.suptitle("joint vs one-parameter tuning")
    plots.save(fig, path)


if __name__ == "__main__":
    sys.exit(main())
