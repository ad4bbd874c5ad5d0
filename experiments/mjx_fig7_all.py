"""Figs 7.4–7.8 in MJX in one process: every figure's runs in one batch per program, so the five cost four compiles.

Runs the instances of mjx_fig7_4_push.py, mjx_fig7_5_slope.py, mjx_fig7_6_observer_constant.py,
mjx_fig7_7_observer_varying.py and mjx_fig7_8_pendulum.py together (the ``known`` and the ``observer`` program of
mjx_fig7_common.py, each compiled once, and the same two on the model carrying Fig. 7.8's pendulum), all for the same
duration (default 6 s; Fig. 7.7's own script runs 10 s), and writes each figure's results as its script does.
``--reduced`` is the size of tests/test_mjx_ch7.py: 2.5 s, the push and the forces from 0.5 s (the thesis's 2.5 s and
1 s), the verdict's feedback gain only (Fig. 7.8: not its nominal run); that is not the thesis's timing, so its
verdicts are printed as "reduced" and the exit status is 0. ``--verdict-only``: full size without the open-loop runs.
``--figures 7.6 7.8``: only those figures.

    python experiments/mjx_fig7_all.py [--out results] [--duration 6] [--reduced | --verdict-only] [--figures 7.4 ...]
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
import mjx_fig7_8_pendulum as fig8  # noqa: E402
import mjx_fig7_common as common  # noqa: E402

FIGURES = (fig4, fig5, fig6, fig7, fig8)
REDUCED_DURATION = 2.5  # [s]
REDUCED_ONSET = 0.5  # [s]
DURATION = 6.0  # [s] of every figure's runs at full size (Fig. 7.7's own script: 10 s)


def figure(label: str):
    """The figure module of a label such as "7.8" (or "7_8")."""
    for fig in FIGURES:
        if fig.NAME.startswith(f"mjx_fig{label.replace('.', '_')}_"):
            return fig
    raise SystemExit(f"--figures: no figure {label!r}; valid: {', '.join(f.NAME[7:10].replace('_', '.') for f in FIGURES)}")


def instances(reduced: bool = False, verdict_only: bool = False, figures=FIGURES) -> list[common.Instance]:
    """The figures' instances (default all five); ``reduced``: the test's (earlier onsets, the verdict's feedback only,
    Fig. 7.8 without its nominal run)."""
    scale = common.force_scale()
    onset = {} if not reduced else {"onset": REDUCED_ONSET}
    make = {fig4: lambda: fig4.instances(scale, **onset), fig5: fig5.instances,
            fig6: lambda: fig6.instances(scale, **onset), fig7: lambda: fig7.instances(scale, **onset),
            fig8: lambda: fig8.instances(nominal=not reduced)}  # its controls share Figs 7.6, 7.7's observer program
    batch = [i for fig in figures for i in make[fig]()]
    if reduced or verdict_only:
        batch = [i for i in batch if i.name.endswith(f"/{common.VERDICT}")]
    return batch


def main(argv=None) -> int:
    import argparse

    import jax

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", type=Path, default=common.ROOT / "results")
    p.add_argument("--duration", type=float, default=DURATION)
    p.add_argument("--reduced", action="store_true", help="the test's size (2.5 s, onsets 0.5 s, feedback gain 0.1 only)")
    p.add_argument("--verdict-only", action="store_true", help="full size, the verdict's feedback gain only (no open loop)")
    p.add_argument("--figures", nargs="+", default=None, help="only these figures, e.g. 7.4 7.8 (default: all five)")
    args = p.parse_args(argv)
    figures = FIGURES if args.figures is None else tuple(dict.fromkeys(figure(f) for f in args.figures))
    jax.config.update("jax_enable_x64", True)
    start = time.perf_counter()
    duration = REDUCED_DURATION if args.reduced else args.duration
    runs, walls = common.run(instances(args.reduced, args.verdict_only, figures), duration=duration)
    suffix = "_reduced" if args.reduced else ""
    ok = True
    for fig in figures:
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
