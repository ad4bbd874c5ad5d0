"""Check 3 of `ismpc verify` (Prop. 7, Corollary 1): the empirical minimal r against the analytic bound.

Runs the sweep configs/sweeps/verify_prop7.toml (draws of the class (7.1)/(7.2), constant or random-walk
mid-range, over a grid of eta, delta, T_c and Delta_max) into results/verify_prop7, then writes report.md /
report.json (per cell: failures at r = 0 and at the analytic r with one-sided Clopper-Pearson upper bounds,
the empirical minimal r by per-draw bisection next to (7.11)/(7.21) and the discrete-QP bound) and prop7.png.
Exit status 1 if a draw fails with the analytic r where the proposition's hypotheses hold (a linear R within (7.7)),
or if no draw there fails at r = 0 (no draw would say anything about r).

    python experiments/verify_prop7.py [--quick] [--out DIR] [--config TOML]
"""

import argparse
import sys
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

from ismpc_jax import verify  # noqa: E402


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--config", default=verify.DEFAULT_SPECS["prop7"])
    p.add_argument("--out", default=None)
    p.add_argument("--quick", action="store_true", help="reduced size (as the test)")
    args = p.parse_args(argv)
    spec = verify.load_spec_with(args.config, verify.QUICK["prop7"] if args.quick else None)
    out = Path(args.out or f"results/verify_prop7{'_quick' if args.quick else ''}")
    try:
        report, _ = verify.prop7(spec, out)
    except verify.SweepError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(report.table())
    print(f"report.md, report.json and prop7.png in {out}")
    for problem in report.problems():
        print(f"FAILED: {problem}", file=sys.stderr)
    return 1 if report.problems() else 0


if __name__ == "__main__":
    sys.exit(main())
