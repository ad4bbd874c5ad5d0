"""Gradient tuning of r with a guarantee: the chance-constrained tuner, its certification rounds, and three r values.

Config: configs/tune_restriction_slope.toml (nao-robust in Prop. 7's setting, Δ_max = 0.10 m/s²
about a constant mid-range, the whole Δ_max a per-draw offset, 32 seeded training draws over 3 s,
Adam from r = 0), with ε = --target-failure (0.05) at --confidence (0.95): ``tune.run`` minimizes
μ·CVaR_{ε/2} of the slack surrogate plus the area term (ε/2 · 32 < 1 draw: the CVaR is the worst
training draw, so the tuned r is the training batch's empirical minimum), then certifies it in
Clopper–Pearson rounds of --certify-draws fresh draws (Bonferroni over 3 rounds, r ← 1.25 r after a
failed round). Writes results/tune_restriction_slope/{config.toml, tune.toml, history.npz, summary.json,
result.json, tune.md, tune.png} plus heldout.json and three_r.png: the hard closed loop on --heldout
common fresh draws (key indices from 2^31 on, disjoint from training and certification) at the
empirical minimum, the certified r and the analytic bound, with two-sided 95 % Clopper–Pearson intervals.

Outcome checked (exit 1 otherwise): the loss fell, the tuned r lies between the empirical minimum (less
its bisection resolution and 10 %) and the analytic bound, and the verdict is ``certified``.

Run: ``python experiments/tune_restriction_slope.py [--out results] [--steps N] [--batch B] [--target-failure 0.05]``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
NAME = "tune_restriction_slope"
HELDOUT_START = 2**31  # first key index of the common held-out draws


def heldout(spec, r_values: dict[str, float], draws: int) -> dict:
    """Failures of the hard closed loop on ``draws`` common fresh draws at each r, with 95 % Clopper–Pearson intervals."""
    import numpy as np

    from ismpc_jax import config, stats, tune

    cfg = config.cast(spec.base)
    failure = tune.lip_failure(spec, cfg)
    keys = tune.indexed_keys(spec.seed, HELDOUT_START, draws)
    out = {}
    for name, r in r_values.items():
        k = int(tune.count_failures(failure, np.asarray([r]), keys, spec.certify_chunk).sum())
        lo, hi = stats.clopper_pearson(k, draws)
        out[name] = {"r": r, "failures": k, "draws": draws, "rate": k / draws, "ci95": [lo, hi],
                     "key_indices": [HELDOUT_START, HELDOUT_START + draws]}
    return out


def three_r_figure(held: dict, target: float, path: Path) -> None:
    """The empirical minimum, the certified r and the analytic bound against their held-out failure rates."""
    from ismpc_jax import plots

    fig, axes = plots.new_figure(1, 1, size=(5.5, 3.8))
    ax = axes.flat[0]
    for name, colour in (("empirical", "tab:cyan"), ("certified", "tab:green"), ("analytic", "tab:red")):
        h = held[name]
        ax.errorbar([h["r"]], [h["rate"]], yerr=[[h["rate"] - h["ci95"][0]], [h["ci95"][1] - h["rate"]]], fmt="o",
                    color=colour, capsize=4, label=f"{name} r = {h['r']:.4f}: {h['failures']}/{h['draws']}")
    ax.axhline(target, color="black", ls="--", lw=0.8, label=f"target ε = {target:g}")
    ax.set_xlabel("r [m/s]")
    ax.set_ylabel("held-out failure rate (95 % CI)")
    ax.set_ylim(bottom=-0.005)
    ax.legend(loc="best", fontsize=7)
    fig.suptitle("three r values on common fresh draws")
    plots.save(fig, path)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=ROOT / "results")
    parser.add_argument("--steps", type=int, default=None, help="Adam iterations (default: the config's)")
    parser.add_argument("--batch", type=int, default=None, help="training draws (default: the config's)")
    parser.add_argument("--target-failure", type=float, default=0.05, help="ε to certify")
    parser.add_argument("--confidence", type=float, default=0.95, help="1 − β")
    parser.add_argument("--certify-draws", type=int, default=200, help="fresh draws per certification round")
    parser.add_argument("--heldout", type=int, default=400, help="common fresh draws for the three r values")
    args = parser.parse_args(argv)
    import jax

    jax.config.update("jax_enable_x64", True)
    from ismpc_jax import tune

    spec = tune.load_spec(ROOT / "configs" / f"{NAME}.toml")
    changes = {k: v for k, v in (("steps", args.steps), ("batch", args.batch)) if v is not None}
    spec = dataclasses.replace(spec, **changes, target_failure=args.target_failure, confidence=args.confidence,
                               certify_draws=args.certify_draws, certify_chunk=200)
    tune.check_spec(spec)
    out = Path(args.out) / NAME

    def progress(step, hist):
        print(f"  step {step:3d}: r = {hist['theta'][-1][0]:.5f}, J = {hist['loss'][-1]:.4g}, "
              f"violating draws {hist['violating_draws'][-1]}/{spec.batch}, {hist['seconds'][-1]:.1f} s", flush=True)

    def round_progress(rnd):
        print(f"  round {rnd.index}: r = {rnd.r:.5f}, {rnd.failures}/{rnd.draws} fail, upper {rnd.upper:.4f} "
              f"({rnd.seconds:.0f} s)", flush=True)

    s = tune.run(spec, out, progress, round_progress)
    print((out / "tune.md").read_text())
    held = heldout(spec, {"empirical": s["empirical_r"], "certified": s["certified_r"], "analytic": s["analytic_r"]},
                   args.heldout)
    (out / "heldout.json").write_text(json.dumps(held, indent=2) + "\n")
    three_r_figure(held, spec.target_failure, out / "three_r.png")
    for name, h in held.items():
        print(f"held-out ({h['draws']} draws, indices from {HELDOUT_START}): r_{name} = {h['r']:.5f}: {h['failures']} "
              f"fail, rate {h['rate']:.4f} [{h['ci95'][0]:.4f}, {h['ci95'][1]:.4f}]")
    print(f"tune {s['tune_seconds']:.0f} s, bisection {s['bisection_seconds']:.0f} s, certification "
          f"{s['certify_seconds']:.0f} s; wrote {out}")
    low = s["empirical_r"] * 0.9 - s["empirical_resolution"]
    checks = {
        f"tuned r in [{low:.5f}, {s['analytic_r']:.5f}]": low <= s["tuned_r"] <= s["analytic_r"],
        "the loss fell": s["tuned_loss"] < s["initial_loss"],
        "certified": s["verdict"] == "certified",
    }
    for what, ok in checks.items():
        print(f"  {'ok' if ok else 'FAILED'}: {what}")
    return 0 if all(checks.values()) else 1


if __name__ == "__main__":
    sys.exit(main())
