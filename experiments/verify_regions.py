"""Check 1 of `ismpc verify` (Prop. 4): QP feasibility at sampled states against the analytic region.

Runs the sweep configs/sweeps/verify_regions.toml (every tail x two solver tolerances, states along
random given walks, half of the probes pinned near a region boundary) into results/verify_regions,
then writes report.md / report.json (agreement with Clopper-Pearson intervals, where disagreements
sit) and regions.png. Re-running resumes the sweep folder; delete it to start over.

    python experiments/verify_regions.py [--quick] [--out DIR] [--config TOML]
"""

import argparse
import sys
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

from ismpc_jax import verify  # noqa: E402


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--config", default=verify.DEFAULT_SPECS["regions"])
    p.add_argument("--out", default=None)
    p.add_argument("--quick", action="store_true", help="reduced size (as the test)")
    args = p.parse_args(argv)
    spec = verify.load_spec_with(args.config, verify.QUICK["regions"] if args.quick else None)
    out = Path(args.out or f"results/verify_regions{'_quick' if args.quick else ''}")
    try:
        report, _ = verify.regions(spec, out)
    except verify.SweepError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(report.table())
    print(f"report.md, report.json and regions.png in {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
