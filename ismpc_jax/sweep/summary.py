"""The Markdown summary of a sweep's results: success rates with Clopper–Pearson intervals, failure causes, margins."""

from __future__ import annotations

import numpy as np

from ismpc_jax.qp.problem import Status
from ismpc_jax.sweep.results import Results

__all__ = ["summarize"]


def _fmt(x: float) -> str:
    if x != x:
        return "—"
    if x == 0 or 1e-3 <= abs(x) < 1e4:
        return f"{x:.4g}"
    return f"{x:.3e}"


def _median(values: np.ndarray) -> float:
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    return float(np.median(v)) if v.size else float("nan")


def _min(values: np.ndarray) -> float:
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    return float(np.min(v)) if v.size else float("nan")


def summarize(results: Results, max_values: int = 12) -> str:
    """Markdown summary: success rate with Clopper–Pearson intervals overall, per group and per grid
    value, failure causes, margins and solver statistics."""
    m = results.manifest
    succ = results.success
    margins = [k for k in m["task"]["margins"] if k in results.outcome]
    lines = [f"## Sweep `{m['name']}` ({m['hash']})", ""]
    lines.append(f"{results.index.size} of {m['instances']} instances ({m['chunks'] - len(results.missing)}/"
                 f"{m['chunks']} chunks), seed {m['seed']}, {m['dtype']}, task `{m['task']['name']}`.")
    if results.index.size == 0:
        return "\n".join(lines) + "\n"
    r = results.rate()
    lines.append(f"**{succ}: {r}** (95 % Clopper–Pearson).")
    lines.append("")
    head = ["group", "static", "n", f"{succ} rate [95 % CI]"] + [f"{k} median / min" for k in margins]
    has_it = "iterations_mean" in results.outcome
    if has_it:
        head += ["iterations mean / max", "MAX_ITER steps"]
    lines.append("| " + " | ".join(head) + " |")
    lines.append("|" + "---|" * len(head))
    for g in m["groups"]:
        mask = results.group == g["index"]
        if not mask.any():
            continue
        gr = results.rate(mask=mask)
        static = ", ".join(f"{k}={v}" for k, v in g["static"].items()) or "—"
        row = [str(g["index"]), static, str(int(mask.sum())), f"{gr.value:.4g} [{gr.lower:.3g}, {gr.upper:.3g}]"]
        for k in margins:
            row.append(f"{_fmt(_median(results.outcome[k][mask]))} / {_fmt(_min(results.outcome[k][mask]))}")
        if has_it:
            it = results.outcome["iterations_mean"][mask]
            row.append(f"{_fmt(float(np.mean(it)))} / {int(np.max(results.outcome['iterations_max'][mask]))}")
            row.append(str(int(np.sum(results.outcome.get("max_iter_steps", np.zeros(1))[mask]))))
        lines.append("| " + " | ".join(row) + " |")
    if "failed_status" in results.outcome:
        fs = results.outcome["failed_status"]
        failed = fs >= 0
        if failed.any():
            lines.append("")
            counts = {Status(int(s)).name: int(np.sum(fs == s)) for s in np.unique(fs[failed])}
            lines.append("Failures by QP status: " + ", ".join(f"{k} {v}" for k, v in counts.items()) + ".")
            if "xu_margin_at_failure" in results.outcome:
                at = results.outcome["xu_margin_at_failure"][failed]
                outside = int(np.sum(at < 0))
                lines.append(f"At the failing step x_u was outside the Prop. 4 region in {outside} of {int(failed.sum())} "
                             f"failures (margin median {_fmt(_median(at))} m).")
    for a in m["axes"]:
        if a["static"] or a["random"] or len(a["values"]) > max_values or len(a["values"]) < 2:
            continue
        lines.append("")
        lines.append(f"By `{a['name']}`:")
        lines.append("")
        lines.append(f"| {a['name']} | n | {succ} rate [95 % CI] |" + "".join(f" {k} median |" for k in margins))
        lines.append("|---|---|---|" + "---|" * len(margins))
        col = results.params[a["name"]]
        for v in a["values"]:
            mask = np.isclose(col, float(v), rtol=0, atol=1e-12 * max(1.0, abs(float(v))))
            gr = results.rate(mask=mask)
            extra = "".join(f" {_fmt(_median(results.outcome[k][mask]))} |" for k in margins)
            lines.append(f"| {float(v):.4g} | {int(mask.sum())} | {gr.value:.4g} [{gr.lower:.3g}, {gr.upper:.3g}] |{extra}")
    return "\n".join(lines) + "\n"
