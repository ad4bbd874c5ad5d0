"""Figures of a sweep: success-rate heat maps over two axes and margin curves with confidence bands.

Grid axes are shown at their grid points; random axes are cut into equal-count bins. Rates
carry Clopper–Pearson intervals (annotated in the heat map cells); margin curves show the median
per bin with its distribution-free 95 % interval (``stats.median_ci``) and the 10–90 % range.
"""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

import numpy as np

from ismpc_jax import stats

__all__ = ["pyplot", "MAGENTA", "CYAN", "BLACK", "RED", "bins", "rate_grid", "heatmap", "margin_curves", "default_plots"]

MAGENTA, CYAN, BLACK, RED = "#c2188b", "#1aa6b7", "#000000", "#d62728"


def pyplot():
    """matplotlib.pyplot on the non-interactive Agg backend (imported on first use)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def bins(results, name: str, count: int = 8) -> tuple[np.ndarray, list[str], np.ndarray]:
    """(bin of each instance, labels, centres) for a column: grid points, or equal-count bins."""
    col = np.asarray(results.values(name), dtype=float)
    try:
        axis = results.axis(name)
    except KeyError:
        axis = None
    if axis is not None and not axis["random"]:
        vals = axis["values"]
        if axis["static"] and any(isinstance(v, (str, bool)) for v in vals):
            centres = np.arange(len(vals), dtype=float)
            return col.astype(int), [str(v) for v in vals], centres
        pts = np.asarray(vals, dtype=float)
        idx = np.argmin(np.abs(col[:, None] - pts[None, :]), axis=1)
        return idx, [f"{v:.4g}" for v in pts], pts
    finite = np.isfinite(col)
    edges = np.unique(np.quantile(col[finite], np.linspace(0, 1, count + 1))) if finite.any() else np.array([0.0, 1.0])
    if edges.size < 2:
        edges = np.array([edges[0] - 0.5, edges[0] + 0.5])
    idx = np.clip(np.searchsorted(edges, col, side="right") - 1, 0, edges.size - 2)
    idx = np.where(finite, idx, -1)
    centres = 0.5 * (edges[:-1] + edges[1:])
    labels = [f"{a:.3g}–{b:.3g}" for a, b in zip(edges[:-1], edges[1:])]
    return idx, labels, centres


def rate_grid(results, a: str, b: str, success: str | None = None):
    """(rate, lower, upper, n) arrays (len(a bins), len(b bins)) and the bin labels."""
    ia, la, _ = bins(results, a)
    ib, lb, _ = bins(results, b)
    ok = np.asarray(results.values(success or results.success), dtype=bool)
    shape = (len(la), len(lb))
    rate, lo, hi, n = (np.full(shape, np.nan) for _ in range(4))
    for i in range(shape[0]):
        for j in range(shape[1]):
            mask = (ia == i) & (ib == j)
            r = stats.rate(ok[mask])
            rate[i, j], lo[i, j], hi[i, j], n[i, j] = r.value, r.lower, r.upper, r.n
    return rate, lo, hi, n, la, lb


def heatmap(results, a: str, b: str, path: str | Path, success: str | None = None) -> Path:
    """Success rate over axes a (rows) and b (columns), cells annotated with the 95 % CI."""
    plt = pyplot()
    rate, lo, hi, n, la, lb = rate_grid(results, a, b, success)
    fig, ax = plt.subplots(figsize=(1.2 + 0.9 * len(lb), 1.0 + 0.55 * len(la)), constrained_layout=True)
    im = ax.imshow(rate, vmin=0, vmax=1, cmap="RdYlGn", aspect="auto", origin="lower")
    for i in range(rate.shape[0]):
        for j in range(rate.shape[1]):
            if n[i, j] > 0:
                ax.text(j, i, f"{rate[i, j]:.2f}\n[{lo[i, j]:.2f},{hi[i, j]:.2f}]", ha="center", va="center", fontsize=6)
    ax.set_xticks(range(len(lb)), lb, rotation=45, ha="right", fontsize=7)
    ax.set_yticks(range(len(la)), la, fontsize=7)
    ax.set_xlabel(b)
    ax.set_ylabel(a)
    ax.set_title(f"{success or results.success} rate (95 % Clopper–Pearson)", fontsize=9)
    fig.colorbar(im, ax=ax, fraction=0.05)
    path = Path(path)
    fig.savefig(path, dpi=130)
    plt.close(fig)
    return path


def margin_curves(results, axis: str, metrics: Sequence[str], path: str | Path) -> Path:
    """Per metric, the median over each bin of ``axis`` with its 95 % interval and the 10–90 % range."""
    plt = pyplot()
    idx, labels, centres = bins(results, axis)
    fig, axes = plt.subplots(1, len(metrics), figsize=(4.2 * len(metrics), 3.2), constrained_layout=True, squeeze=False)
    for ax, metric in zip(axes[0], metrics):
        vals = np.asarray(results.values(metric), dtype=float)
        med, lo, hi, q10, q90 = (np.full(len(labels), np.nan) for _ in range(5))
        for k in range(len(labels)):
            v = vals[(idx == k) & np.isfinite(vals)]
            if v.size:
                med[k], lo[k], hi[k] = stats.median_ci(v)
                q10[k], q90[k] = np.quantile(v, [0.1, 0.9])
        lo, hi = np.where(np.isfinite(lo), lo, np.nan), np.where(np.isfinite(hi), hi, np.nan)
        ax.fill_between(centres, q10, q90, color=CYAN, alpha=0.2, label="10–90 %")
        ax.fill_between(centres, lo, hi, color=CYAN, alpha=0.5, label="median 95 % CI")
        ax.plot(centres, med, color=BLACK, marker="o", ms=3, label="median")
        ax.axhline(0.0, color=RED, lw=0.8, ls="--")
        ax.set_xlabel(axis)
        ax.set_ylabel(f"{metric} [m]" if "margin" in metric else metric)
        if len(labels) and not np.issubdtype(np.asarray(centres).dtype, np.floating):
            ax.set_xticks(centres, labels)
        ax.legend(fontsize=7)
    path = Path(path)
    fig.savefig(path, dpi=130)
    plt.close(fig)
    return path


def _safe(name: str) -> str:
    return "".join(ch if ch.isalnum() or ch in "._-" else "_" for ch in name)


def default_plots(results, folder: str | Path) -> list[Path]:
    """The figures named in [plots] (or, by default, one heat map and a margin curve per axis)."""
    folder = Path(folder)
    spec_plots = results.manifest.get("plots") or {}
    names = [a["name"] for a in results.axes if (len(a["values"]) >= 2 or a["random"])]
    pairs = spec_plots.get("heatmaps") or ([names[:2]] if len(names) >= 2 else [])
    curves = spec_plots.get("curves") or names[:4]
    metrics = [k for k in results.manifest["task"]["margins"] if k in results.outcome]
    out = []
    for a, b in pairs:
        out.append(heatmap(results, a, b, folder / f"heatmap_{_safe(a)}__{_safe(b)}.png"))
    if metrics:
        for name in curves:
            out.append(margin_curves(results, name, metrics, folder / f"margins_{_safe(name)}.png"))
    return out
