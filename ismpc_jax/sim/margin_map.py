"""Robustness margins of an ``mjx_impulse`` sweep (issue 13, map 2): per scheme, push direction and phase, the
largest magnitude (impulse [N s], constant force [N] or slope [rad]) the MJX robot survives, beside a LIP-level
prediction.

A scheme is the combination of the sweep's scheme axes (``SCHEME_AXES``): "nominal", or "restriction",
"observer", "placement" and their "+"-joined combinations. ``largest_surviving`` reads one magnitude series
(survived ⇔ no fall and no failed QP); ``margins(results, magnitude, lip)`` gives every (scheme, direction,
phase) cell; ``impulse_prediction`` is Prop. 4's largest Δv along the push keeping x_u inside the region at the
push's state; ``table`` and ``draw`` write them. Pure numpy (matplotlib for ``draw``).
"""

from __future__ import annotations

import dataclasses
from typing import Callable, Mapping

import numpy as np

__all__ = ["Margin", "SCHEME_AXES", "scheme_name", "schemes", "largest_surviving", "region_ray",
           "impulse_prediction", "constant", "margins", "table", "draw", "NOTE_IMPULSE", "NOTE_CONSTANT"]

# axis -> the scheme's name where its value is not the nominal one (none, false, 0)
SCHEME_AXES = {"robust.compensation": "observer", "footstep_placement.automatic": "placement",
               "robust.restriction_slope": "restriction"}

NOTE_IMPULSE = (
    "Cell: the largest impulse J* with every smaller one of the sweep surviving (no fall, no failed QP), then in "
    "brackets the LIP's prediction: the largest J = m Δv along the push that keeps x_u = x_c + ẋ_c/η inside Prop. 4's "
    "region at the push's period, from the state a told MPC would solve from (the region is exact for the told "
    "MPC's QP at that period; the MPC here is NOT told, it learns of the push through the measured CoM, gain 0.1). "
    "`*n`: n magnitudes above the first failure survived (monotonicity violations). ≥: every magnitude survived. "
    "Prop. 7 column (restriction schemes): the impulse its guarantee covers, Δ δ m (w = Δ over one sampling "
    "period δ): the restriction is designed for disturbances that change by ≤ Δ per period, not for impulses, so "
    "the measured margin may be far above it. Columns: docs/mjx_models.md#robustness-margins.")
NOTE_CONSTANT = (
    "Cell: the largest magnitude with every smaller one surviving (`*n`: monotonicity violations, ≥: every one "
    "survived), and in brackets the LIP's static bound: a constant w holds the ZMP w/η² off the CoM, so |w| ≤ η² d/2 "
    "for any scheme that compensates it (m w for a force; asin(w/g) for a slope; the force acts on the torso, whose "
    "moment moves the ZMP more than the LIP's w, see experiments/mjx_robust.py). Prop. 7 column: m Δ or asin(Δ/g), "
    "the constant disturbance the restriction's guarantee covers with the MPC not told of it.")


@dataclasses.dataclass(frozen=True)
class Margin:
    """One (scheme, direction [rad], phase) cell: the largest surviving magnitude and the LIP's prediction."""

    scheme: str
    direction: float
    phase: float
    largest: float  # the largest magnitude with every smaller one surviving; nan: the smallest failed
    largest_any: float  # the largest that survived at all; nan: none
    violations: int  # survivors above the first failure
    saturated: bool  # every magnitude survived: the margin is at least ``largest``
    count: int
    lip: float  # the LIP's prediction (same unit), nan: none


def scheme_name(values: Mapping[str, object]) -> str:
    """The scheme of one instance from its scheme-axis values (labels as ``Results.label`` gives them)."""
    parts = []
    for axis, name in SCHEME_AXES.items():
        v = values.get(axis)
        if v is None:
            continue
        if isinstance(v, str):
            on = v not in ("none", "False", "false", "0")
            if axis == "robust.compensation" and v != "none":
                name = "observer" if v == "observer" else v
        else:
            on = bool(float(v) != 0)
        if on:
            parts.append(name)
    return "+".join(parts) or "nominal"


def schemes(results) -> np.ndarray:
    """(n,) scheme names of a sweep's instances."""
    n = results.index.size
    cols = {}
    for axis in SCHEME_AXES:
        if axis in results.params:
            raw = np.asarray(results.values(axis))
            cols[axis] = [results.label(axis, float(v)) for v in raw]
    return np.array([scheme_name({a: cols[a][i] for a in cols}) for i in range(n)], dtype=object)


def largest_surviving(magnitude: np.ndarray, survived: np.ndarray) -> tuple[float, float, int, bool]:
    """(largest with every smaller surviving (nan: the smallest failed), largest surviving at all (nan: none),
    survivors above the first failure, every one survived) of one series of magnitudes (n,)."""
    magnitude, survived = np.asarray(magnitude, float), np.asarray(survived, bool)
    if magnitude.size == 0:
        raise ValueError("largest_surviving: an empty series")
    order = np.argsort(magnitude, kind="stable")
    m, s = magnitude[order], survived[order]
    fails = np.flatnonzero(~s)
    if fails.size == 0:
        return float(m[-1]), float(m[-1]), 0, True
    first = fails[0]
    largest = float(m[first - 1]) if first > 0 else float("nan")
    any_ = float(m[s].max()) if s.any() else float("nan")
    return largest, any_, int(s[first:].sum()), False


def region_ray(xu0: np.ndarray, lo: np.ndarray, hi: np.ndarray, direction: float, eta: float) -> float:
    """The largest s ≥ 0 [m/s] with x_u⁰ + s u/η in the box [lo, hi] (2,), u = (cos, sin) direction; 0 if x_u⁰ is
    already outside, inf if u never leaves it (x_u moves by Δv/η under a velocity jump Δv)."""
    xu0, lo, hi = (np.asarray(a, float) for a in (xu0, lo, hi))
    if np.any(xu0 < lo) or np.any(xu0 > hi):
        return 0.0
    u = np.array([np.cos(direction), np.sin(direction)])
    s = np.inf
    for i in range(2):
        if u[i] > 1e-12:
            s = min(s, eta * (hi[i] - xu0[i]) / u[i])
        elif u[i] < -1e-12:
            s = min(s, eta * (lo[i] - xu0[i]) / u[i])
    return float(s)


def impulse_prediction(eta: float) -> Callable[[Mapping[str, np.ndarray], float], float]:
    """Prop. 4's largest impulse [N s] of a cell from its instances' outcomes (xu_*, region_*, delta_v, and the
    impulse): x_u⁰ = x_u − Δv u/η per instance (the same state before every push of the cell: the median), the ray
    to the region's boundary in Δv, times m = J/Δv."""

    def predict(out: Mapping[str, np.ndarray], direction: float) -> float:
        u = np.array([np.cos(direction), np.sin(direction)])
        dv = np.asarray(out["delta_v"], float)
        xu = np.stack([out["xu_x"], out["xu_y"]], axis=-1) - dv[:, None] * u / eta
        lo = np.stack([out["region_lo_x"], out["region_lo_y"]], axis=-1)
        hi = np.stack([out["region_hi_x"], out["region_hi_y"]], axis=-1)
        pushed = dv > 0
        if not pushed.any():
            return float("nan")
        mass = float(np.median(np.asarray(out["impulse"], float)[pushed] / dv[pushed]))
        return mass * region_ray(np.median(xu, 0), np.median(lo, 0), np.median(hi, 0), direction, eta)

    return predict


def constant(value: float) -> Callable[[Mapping[str, np.ndarray], float], float]:
    """A prediction that does not depend on the cell (e.g. the box's static bound)."""
    return lambda out, direction: float(value)


def margins(results, magnitude: str, lip: Callable[[Mapping[str, np.ndarray], float], float] | None = None) -> list[Margin]:
    """Every (scheme, direction, phase) cell of an ``mjx_impulse`` sweep over the axis ``magnitude`` (e.g.
    ``impulse.impulse``); ``lip(outcomes of the cell (plus the magnitude as 'impulse'), direction)`` its prediction."""
    n = results.index.size
    name = schemes(results)
    direction = np.asarray(results.values("impulse.direction"), float) if "impulse.direction" in results.params else np.zeros(n)
    phase = np.asarray(results.values("impulse.phase"), float) if "impulse.phase" in results.params else np.zeros(n)
    mag = np.asarray(results.values(magnitude), float)
    survived = np.asarray(results.values("survived"), bool)
    out = []
    for s in sorted(set(name), key=_scheme_order):
        for d in np.unique(direction):
            for p in np.unique(phase):
                cell = (name == s) & (direction == d) & (phase == p)
                if not cell.any():
                    continue
                largest, any_, violations, saturated = largest_surviving(mag[cell], survived[cell])
                pred = float("nan")
                if lip is not None:
                    sub = {k: np.asarray(v)[cell] for k, v in results.outcome.items()}
                    sub["impulse"] = mag[cell]
                    pred = lip(sub, float(d))
                out.append(Margin(s, float(d), float(p), largest, any_, violations, saturated, int(cell.sum()), pred))
    return out


def _scheme_order(name: str) -> tuple[int, str]:
    return (name.count("+") + (name != "nominal"), name)


def _cell(m: Margin) -> str:
    v = "fails at 0" if np.isnan(m.largest) else f"{'≥' if m.saturated else ''}{m.largest:.3g}"
    v += f" *{m.violations}" if m.violations else ""
    return v + ("" if np.isnan(m.lip) else f" ({m.lip:.3g})")


def table(found: list[Margin], unit: str, prop7: Mapping[float, float] | None = None) -> str:
    """Markdown: one row per (scheme, phase), one column per direction [deg]: ``largest (LIP)``; the monotonicity
    violations; Prop. 7's tolerated magnitude for the restriction schemes (``prop7``: r -> value, one r)."""
    directions = sorted({m.direction for m in found})
    head = ["scheme", "phase"] + [f"{np.degrees(d):.0f}°" for d in directions] + ["violations", f"Prop. 7 [{unit}]"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    p7 = ", ".join(f"{v:.3g}" for v in (prop7 or {}).values()) or "–"
    for s in dict.fromkeys(m.scheme for m in found):
        for p in sorted({m.phase for m in found if m.scheme == s}):
            row = {m.direction: m for m in found if m.scheme == s and m.phase == p}
            cells = [_cell(row[d]) if d in row else "–" for d in directions]
            viol = sum(m.violations for m in row.values())
            lines.append("| " + " | ".join([s, f"{p:.2f}"] + cells + [str(viol), p7 if "restriction" in s else "–"]) + " |")
    return "\n".join(lines)


def draw(panels: list[tuple[str, list[Margin]]], title: str = ""):
    """Polar plots: one per (quantity, phase), the largest surviving magnitude against the push direction per
    scheme (solid), the LIP prediction dashed; returns the matplotlib figure."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cells = [(label, p, [m for m in found if m.phase == p]) for label, found in panels
             for p in sorted({m.phase for m in found})]
    cols = min(len(cells), 3)
    rows = -(-len(cells) // cols)
    fig = plt.figure(figsize=(4.6 * cols, 4.6 * rows + 0.6))
    legend = {}  # scheme -> line: one legend for the figure (the schemes keep their colour in every panel)
    for i, (label, p, found) in enumerate(cells):
        ax = fig.add_subplot(rows, cols, i + 1, projection="polar")
        for k, s in enumerate(dict.fromkeys(m.scheme for m in found)):
            ms = sorted((m for m in found if m.scheme == s), key=lambda m: m.direction)
            th = np.array([m.direction for m in ms] + [ms[0].direction + 2 * np.pi])
            r = np.array([0.0 if np.isnan(m.largest) else m.largest for m in ms])
            line, = ax.plot(th, np.append(r, r[0]), marker="o", ms=3, label=s, color=f"C{k}")
            legend.setdefault(s, line)
            lip = np.array([m.lip for m in ms])
            if np.isfinite(lip).any():
                ax.plot(th, np.append(lip, lip[0]), ls="--", lw=1, color=line.get_color())
        ax.set_title(f"{label}, phase {p:.2f}", fontsize=9, pad=16)
        ax.tick_params(labelsize=7)
    handles = list(legend.values()) + [plt.Line2D([], [], color="k", lw=1, ls="--")]
    labels = list(legend) + ["LIP prediction (dashed,\nin the scheme's colour)"]
    bottom = 0.0
    if len(cells) < rows * cols:  # the legend in the first empty panel
        ax = fig.add_subplot(rows, cols, len(cells) + 1)
        ax.axis("off")
        ax.legend(handles, labels, loc="center", fontsize=9, frameon=False)
    else:
        fig.legend(handles, labels, loc="lower center", ncol=3, fontsize=8, frameon=False)
        bottom = 0.12 / rows
    if title:
        import textwrap

        fig.suptitle("\n".join(textwrap.wrap(title, 48 * cols)), fontsize=10)
    fig.tight_layout(rect=(0, bottom, 1, 1 - 0.5 / (4.6 * rows + 0.6)), h_pad=3.0)
    return fig
