"""Gradient tuning of the restriction slope r against Prop. 7's analytic bound and the empirical minimum.

Config: configs/tune_restriction_slope.toml (nao-robust in Prop. 7's setting, Δ_max = 0.10 m/s²
about a constant mid-range, 32 seeded draws over 3 s, Adam from r = 0). Writes
results/tune_restriction_slope/{config.toml, tune.toml, history.npz, summary.json, tune.md, tune.png}
(``tune.run``) plus heldout.json: the hard closed loop on 128 fresh draws (seed + 1) at the tuned r
and at the analytic bound, failure rates with Clopper–Pearson intervals (``stats``).

Outcome checked (exit 1 otherwise): every draw of the batch survives the tuned r in the relaxed loop,
the tuned r lies between the empirical minimum (less its bisection resolution and 10 %) and the
analytic bound, and the loss fell from its start.

Run: ``python experiments/tune_restriction_slope.py [--out results] [--steps N] [--batch B]``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
NAME = "tune_restriction_slope"


def heldout(spec, r_values: dict[str, float], draws: int) -> dict:
    """Failures of the hard closed loop on ``draws`` fresh draws (seed + 1) at each r."""
    import jax
    import numpy as np

    from ismpc_jax import config, disturbances, ismpc, stats, tune

    cfg = config.cast(spec.base)
    keys = tune.draw_keys(spec.seed + 1, draws)
    run = jax.jit(jax.vmap(lambda r, k: ismpc.simulate(tune._with(cfg, (tune.SLOPE,), [r]),
                                                       disturbances.from_config(cfg, k)).final.failed_step,
                           in_axes=(None, 0)))
    out = {}
    for name, r in r_values.items():
        k = int(np.sum(np.asarray(run(r, keys)) >= 0))
        lo, hi = stats.clopper_pearson(k, draws)
        out[name] = {"r": r, "failures": k, "draws": draws, "rate": k / draws, "ci95": [lo, hi]}
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=ROOT / "results")
    parser.add_argument("--steps", type=int, default=None, help="Adam iterations (default: the config's)")
    parser.add_argument("--batch", type=int, default=None, help="draws per batch (default: the config's)")
    parser.add_argument("--heldout", type=int, default=128, help="fresh draws for the held-out check")
    args = parser.parse_args(argv)
    import jax

    jax.config.update("jax_enable_x64", True)
    from ismpc_jax import tune

    spec = tune.load_spec(ROOT / "configs" / f"{NAME}.toml")
    changes = {k: v for k, v in (("steps", args.steps), ("batch", args.batch)) if v is not None}
    if changes:
        spec = dataclasses.replace(spec, **changes)
    out = Path(args.out) / NAME

    def progress(step, hist):
        print(f"  step {step:3d}: r = {hist['theta'][-1][0]:.5f}, J = {hist['loss'][-1]:.4g}, "
              f"violating draws {hist['violating_draws'][-1]}/{spec.batch}, {hist['seconds'][-1]:.1f} s", flush=True)

    s = tune.run(spec, out, progress)
    print(tune.table(s))
    held = heldout(spec, {"tuned": s["tuned_r"], "analytic": s["analytic_r"], "empirical": s["empirical_r"]},
                   args.heldout)
    (out / "heldout.json").write_text(json.dumps(held, indent=2) + "\n")
    for name, h in held.items():
        print(f"held-out ({h['draws']} draws, seed {spec.seed + 1}): r_{name} = {h['r']:.5f}: {h['failures']} fail, "
              f"rate {h['rate']:.3f} [{h['ci95'][0]:.3f}, {h['ci95'][1]:.3f}]")
    print(f"tune {s['tune_seconds']:.0f} s, bisection {s['bisection_seconds']:.0f} s; wrote {out}")
    low = s["empirical_r"] * 0.9 - s["empirical_resolution"]
    checks = {
        "no draw violates at the tuned r": s["tuned_violating_draws"] == 0,
        f"tuned r in [{low:.5f}, {s['analytic_r']:.5f}]": low <= s["tuned_r"] <= s["analytic_r"],
        "the loss fell": s["tuned_loss"] < s["initial_loss"],
    }
    for what, ok in checks.items():
        print(f"  {'ok' if ok else 'FAILED'}: {what}")
    return 0 if all(checks.values()) else 1


if __name__ == "__main__":
    sys.exit(main())
