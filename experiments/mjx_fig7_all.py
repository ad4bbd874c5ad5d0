"""Figs 7.4–7.7 in MJX in one process: every figure's runs in one batch per program, so the four cost two compiles.

Runs the instances of mjx_fig7_4_push.py, mjx_fig7_5_slope.py, mjx_fig7_6_observer_constant.py and
mjx_fig7_7_observer_varying.py together (the ``known`` and the ``observer`` program of mjx_fig7_common.py, each
compiled once), all for the same duration (default 6 s; Fig. 7.7's own script runs 10 s), and writes each figure's
results as its script does. ``--reduced`` is the size of tests/test_mjx_ch7.py: 2.5 s, the push and the forces from
0.5 s (the thesis's 2.5 s and 1 s), the verdict's feedback gain only; that is not the thesis's timing, so its
verdicts are printed as "reduced" and the exit status is 0. ``--verdict-only``: full size without the open-loop runs.

    python experiments/mjx_fig7_all.py [--out results] [--duration 6] [--reduced | --verdict-only]
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import mjx_fig7_4_push as fig4  # noqa: E402
import mjx_fig7_5_slope as fig5  # noqa: E402
import mjx_fig7_6_observer_constant as fig6  # noqa: E402
import mjx_fig7_7_observer_varying as fig7  # noqa: E402
import mjx_fig7_common as common  # noqa: E402

FIGURES = (fig4, fig5, fig6, fig7)
REDUCED_DURATION = 2.5  # [s]
REDUCED_ONSET = 0.5  # [s]


def instances(reduced: bool = False, verdict_only: bool = False) -> list[common.Instance]:
    """All four figures' instances; ``reduced``: the test's (earlier onsets, the verdict's feedback only)."""
    scale = common.force_scale()
    if not reduced:
        batch = fig4.instances(scale) + fig5.instances() + fig6.instances(scale) + fig7.instances(scale)
    else:
        batch = (fig4.instances(scale, REDUCED_ONSET) + fig5.instances() + fig6.instances(scale, REDUCED_ONSET)
                 + fig7.instances(scale, REDUCED_ONSET))
    if reduced or verdict_only:
        batch = [i for i in batch if i.name.endswith(f"/{common.VERDICT}")]
    return batch


def main(argv=None) -> int:
    import argparse

    import jax

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", type=Path, default=common.ROOT / "results")
    p.add_argument("--duration", type=float, default=6.0)
    p.add_argument("--reduced", action="store_true", help="the test's size (2.5 s, onsets 0.5 s, feedback gain 0.1 only)")
    p.add_argument("--verdict-only", action="store_true", help="full size, the verdict's feedback gain only (no open loop)")
    args = p.parse_args(argv)
    jax.config.update("jax_enable_x64", True)
    start = time.perf_counter()
    duration = REDUCED_DURATION if args.reduced else args.duration
    runs, walls = common.run(instances(args.reduced, args.verdict_only), duration=duration)
    suffix = "_reduced" if args.reduced else ""
    ok = True
    for fig in FIGURES:
        mine = {k: v for k, v in runs.items() if k.startswith(fig.PREFIX)}
        note = (f"REDUCED SIZE (not the thesis's timing): {REDUCED_DURATION} s, the push and the forces from "
                f"{REDUCED_ONSET} s; the times below are the full-size run's" if args.reduced else "")
        failures, text = fig.write(mine, walls, common.results_dir(args.out, fig.NAME + suffix), start, note)
        print(text)
        label = "REPRODUCED" if not failures else "NOT REPRODUCED: " + "; ".join(failures)
        print(f"{fig.NAME}: {'(reduced size, not the thesis timing) ' if args.reduced else ''}{label}\n")
        ok &= not failures
    return 0 if (ok or args.reduced) else 1


if __name__ == "__main__":
    sys.exit(main())
