"""Statistical verification of the basic and the robust scheme (Sects. 5.6, 7.4), on top of the sweep engine.

Each study is a sweep (configs/sweeps/verify_*.toml), an analysis with Clopper–Pearson intervals, a
Markdown/JSON report and a figure; one module per study:

1. ``region_study`` (Prop. 4): ``regions``, QP feasibility against the analytic region at sampled states;
2. ``preview_study`` (Prop. 5, (5.48)): ``preview``, recursive feasibility against T_p − T_p,min;
3. ``prop7_study`` (Prop. 7, Corollary 1): ``prop7``, the empirical minimal restriction slope against the bound.

``checks`` holds what they share (default specs, reduced sizes, spec overrides, report writing);
the bisection on r is ``ismpc_jax.restriction_search``, shared with ``tune``. Importing this package
registers the studies' families (``footseq``, ``probe``, ``prop7``) and tasks (``region_probe``,
``prop7_slope``): a sweep lists it in ``[sweep] plugins``.
"""

from ismpc_jax.restriction_search import restriction_failure, slope_bisection
from ismpc_jax.sweep import SweepError
from ismpc_jax.verify.checks import DEFAULT_SPECS, QUICK, load_spec_with, run_check, write_report
from ismpc_jax.verify.preview_study import (
    FOOTSEQ,
    PreviewReport,
    analyze_preview,
    preview,
    preview_figure,
    tail_velocity_bound,
)
from ismpc_jax.verify.prop7_study import (
    PROP7,
    PROP7_SLOPE,
    Prop7Report,
    analyze_prop7,
    prop7,
    prop7_bounds,
    prop7_figure,
    prop7_slope,
)
from ismpc_jax.verify.region_study import (
    PROBE,
    REGION_PROBE,
    RegionsReport,
    analyze_regions,
    region_probe,
    regions,
    regions_figure,
)

__all__ = [
    "FOOTSEQ",
    "PROBE",
    "REGION_PROBE",
    "tail_velocity_bound",
    "region_probe",
    "RegionsReport",
    "PreviewReport",
    "analyze_regions",
    "analyze_preview",
    "regions_figure",
    "preview_figure",
    "regions",
    "preview",
    "PROP7",
    "PROP7_SLOPE",
    "prop7_bounds",
    "restriction_failure",
    "slope_bisection",
    "prop7_slope",
    "Prop7Report",
    "analyze_prop7",
    "prop7_figure",
    "prop7",
    "load_spec_with",
    "run_check",
    "write_report",
    "QUICK",
    "DEFAULT_SPECS",
    "SweepError",
]
