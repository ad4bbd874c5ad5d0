"""What the three verification studies share: their default sweep specs and reduced sizes, loading a spec
with overrides, running the sweep and writing the report.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Mapping

from ismpc_jax import config, sweep
from ismpc_jax.sweep import Results, SweepError, SweepSpec, spec_from_dict
from ismpc_jax.sweep.plots import pyplot
from ismpc_jax.sweep.store import atomic_write_text

__all__ = ["DEFAULT_SPECS", "QUICK", "load_spec_with", "run_check", "write_report", "run_study", "save_figure"]

# the shipped specs (package data), so that the defaults work from any folder after ``pip install .``
DEFAULT_SPECS = {name: config.preset_path(f"sweeps/verify_{name}") for name in ("regions", "preview", "prop7")}
# reduced sizes (``ismpc verify --quick`` and the tests): one program per check group kept small
QUICK = {
    "regions": {"sweep.samples": 96, "sweep.chunk_size": 96, 'axes."mpc.tail".values': ["anticipative"],
                'axes."solver.eps_abs".values': [1e-7]},
    "preview": {"sweep.samples": 12, "sweep.chunk_size": 12, 'axes."mpc.preview_horizon".values': [1.0, 2.0],
                "config.simulation.duration": 3.0},
    "prop7": {"sweep.samples": 12, "sweep.chunk_size": 24, 'axes."disturbance.random".values': ["constant"],
              'axes."mpc.sampling_time".values': [0.05], 'axes."mpc.control_horizon".values': [1.0],
              'axes."robot.com_height".values': [0.33], 'axes."prop7.delta_max".values': [0.10, 0.14],
              "config.simulation.duration": 2.0},
}


def load_spec_with(path: str | Path, changes: Mapping[str, Any] | None = None) -> SweepSpec:
    """A sweep TOML with dotted overrides of its own tables, e.g. {"sweep.samples": 8,
    'axes."mpc.preview_horizon".values': [1.0, 2.0]} (keys split on dots outside quotes)."""
    path = Path(path)
    data = config.read_toml(path)  # errors name the file
    for dotted, value in (changes or {}).items():
        keys = _split(dotted)
        node = data
        for key in keys[:-1]:
            node = node.setdefault(key, {})
        node[keys[-1]] = value
    try:
        return spec_from_dict(data, origin=path)
    except SweepError as exc:
        raise SweepError(f"{path}: {exc}") from None


def _split(dotted: str) -> list[str]:
    out, cur, quoted = [], "", False
    for ch in dotted:
        if ch == '"':
            quoted = not quoted
        elif ch == "." and not quoted:
            out.append(cur)
            cur = ""
        else:
            cur += ch
    out.append(cur)
    return out


def run_check(spec: SweepSpec | str | Path, out: str | Path, **kwargs) -> Results:
    """Run (or resume) a study's sweep into ``out``, without the generic sweep plots (each study draws its own)."""
    return sweep.run(spec, Path(out), plots=False, **kwargs)


def write_report(out: str | Path, report) -> None:
    """report.md (``report.table()``) and report.json (``report.as_dict()``) into ``out``."""
    out = Path(out)
    atomic_write_text(out / "report.md", report.table())
    atomic_write_text(out / "report.json", json.dumps(report.as_dict(), indent=1, default=float) + "\n")


def run_study(spec: SweepSpec | str | Path, out: str | Path, analyze, draw, **kwargs):
    """Run (or resume) a study into ``out``: the sweep, ``analyze(results)``, report.md/report.json and the figure
    ``draw(results, report, out)``. Returns (report, results)."""
    results = run_check(spec, out, **kwargs)
    report = analyze(results)
    write_report(out, report)
    draw(results, report, Path(out))
    return report, results


def save_figure(fig, path: str | Path) -> Path:
    """Write a study's figure (130 dpi) and close it."""
    path = Path(path)
    fig.savefig(path, dpi=130)
    pyplot().close(fig)
    return path
