"""Check 2 of `ismpc verify` (Prop. 5, (5.48)): recursive feasibility against T_p - T_p,min.

Runs the sweep configs/sweeps/verify_preview.toml (random given footstep sequences with a bounded tail
ZMP velocity, anticipative tail, T_p from T_c to beyond T_p,min) into results/verify_preview, then
writes report.md / report.json (failure rate against T_p - T_p,min with one-sided Clopper-Pearson upper
bounds, where failures begin) and preview.png. Exit status 1 if a run fails above the bound, or if none fails
below it (the check would pass vacuously).

    python experiments/verify_preview.py [--quick] [--out DIR] [--config TOML]
"""

import argparse
import sys
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

from ismpc_jax import verify  # noqa: E402


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--config", default=verify.DEFAULT_SPECS["preview"])
    p.add_argument("--out", default=None)
    p.add_argument("--quick", action="store_true", help="reduced size (as the test)")
    args = p.parse_args(argv)
    spec = verify.load_spec_with(args.config, verify.QUICK["preview"] if args.quick else None)
    out = Path(args.out or f"results/verify_preview{'_quick' if args.quick else ''}")
    try:
        report, _ = verify.preview(spec, out)
    except verify.SweepError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(report.table())
    print(f"report.md, report.json and preview.png in {out}")
    for problem in report.problems():
        print(f"FAILED: {problem}", file=sys.stderr)
    return 1 if report.problems() else 0


if __name__ == "__main__":
    sys.exit(main())
