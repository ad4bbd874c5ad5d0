"""Study 3 of ``ismpc verify``, Prop. 7 and Corollary 1: the empirical minimal restriction slope r against the bound.

Draws of the class (7.1)/(7.2) (family ``prop7``: its own PRNG key per instance) over a grid of η, δ, T_c,
Δ_max and the mid-range kind (constant: (7.21); random walk: (7.11)). Per draw (task ``prop7_slope``):
failure at r = 0 and at the analytic r, and the critical slope by bisection
(``restriction_search.slope_bisection``, shared with experiments/prop7_check.py). The report gives, per
cell, the empirical minimal r (the largest critical slope) against the analytic bound, and the failure
rate at the analytic r with its one-sided upper bound, inside and outside the proposition's hypotheses
(a linear R within (7.7)): over all draws, and over the draws that fail at r = 0, the informative ones
(a draw that survives without any restriction says nothing about r).
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any, Mapping

import jax.numpy as jnp
import numpy as np
from jax import Array

from ismpc_jax import config, disturbances, ismpc, lip, robust, stats
from ismpc_jax._pytree import replace
from ismpc_jax.config import Config
from ismpc_jax.restriction_search import slope_bisection
from ismpc_jax.sweep import (
    Family,
    FamilyBatch,
    FamilyOutput,
    Results,
    SweepError,
    SweepSpec,
    Task,
    random_words,
    register_family,
    register_task,
)
from ismpc_jax.sweep.closed_loop import task_inputs
from ismpc_jax.verify.checks import DEFAULT_SPECS, run_study, save_figure

__all__ = ["PROP7", "PROP7_SLOPE", "prop7_bounds", "prop7_slope", "Prop7Report", "analyze_prop7", "prop7_figure",
           "prop7"]


# --------------------------------------------------------------------------------------
# check 3: Proposition 7 and Corollary 1, the empirical minimal r against the analytic bound
# --------------------------------------------------------------------------------------
def prop7_bounds(cfg: Config, eta: Array) -> dict[str, Array]:
    """The analytic slopes of a Prop. 7 config [m/s] (traceable).

    analytic: (7.21) for a constant mid-range (``disturbance.random = "constant"``, Corollary 1),
    (7.11) for a random walk, with Δ_max = robust.disturbance_range and 𝒯_max (7.19);
    discrete: the same condition for the discrete QP (``robust.min_discrete_restriction_slope``,
    with the saturation the restriction of the config applies: d/2, or d/2 − margin);
    linear_max: (7.7), d/(2T_c) for the smaller box side; tail: 𝒯_max [m]; linear: whether R with the
    analytic r stays linear over the horizon (it reaches its saturation at T_c or later), i.e. Prop. 7's
    hypotheses hold ((7.7), and a saturated R coincides with the linear one).
    """
    m, rb = cfg.mpc, cfg.robust
    constant = cfg.disturbance.random == "constant"
    tail = robust.tail_error_bound(eta, m.sampling_time, m.preview_horizon, rb.tail_velocity_max)
    analytic = robust.min_restriction_slope(eta, m.sampling_time, m.control_horizon, rb.disturbance_range, tail, constant)
    half = jnp.minimum(cfg.robot.zmp_box_x, cfg.robot.zmp_box_y) / 2
    # constraints.restriction clamps a linear R at d/2 and a saturated one at d/2 − margin
    saturation = half - (rb.restriction_margin if rb.restriction == "saturated" else 0.0)
    discrete = robust.min_discrete_restriction_slope(eta, m.sampling_time, m.control_samples, rb.disturbance_range,
                                                     tail, constant, saturation)
    linear_max = robust.max_restriction_slope(2 * half, m.control_horizon)
    return {"analytic": analytic, "discrete": discrete, "linear_max": linear_max, "tail": tail,
            "linear": analytic * m.control_horizon <= saturation * (1 + 1e-12)}


def _prop7_apply(b: FamilyBatch) -> FamilyOutput:
    cfg = b.cfg
    why = []
    if cfg.disturbance.random == "none":
        why.append("disturbance.random = 'constant' (Corollary 1) or 'walk' (Prop. 7)")
    # the task sets r itself (restriction_search runs the given-slope rule): r must reach the loop
    if robust.given_slope_unused(replace(cfg.robust, slope_rule="given")) is not None:
        why.append("robust.restriction = 'linear' or 'saturated'")
    if cfg.robust.compensation != "known" or cfg.disturbance.seen != "midrange":
        why.append("robust.compensation = 'known' with disturbance.seen = 'midrange' (w_m^k in (7.3))")
    if cfg.footsteps.mode != "given" or cfg.footstep_placement.automatic or cfg.mpc.tail != "anticipative":
        why.append("pre-assigned footsteps (footsteps.mode = 'given') and mpc.tail = 'anticipative'")
    if abs(cfg.mpc.period - cfg.mpc.sampling_time) > 1e-12:
        why.append("the QP re-solved every δ (mpc.resolve_period = 0 or = mpc.sampling_time)")
    if why:
        raise SweepError("family prop7: Prop. 7's setting needs " + "; ".join(why))
    iterations = int(b.settings["iterations"])
    if iterations < 0:
        raise SweepError(f"[family.prop7] iterations = {iterations}: must be >= 0")
    dmax, top = b.params["delta_max"], b.params["top"]
    if np.any(dmax < 0) or np.any(top <= 0):
        raise SweepError("family prop7: delta_max must be >= 0 and top > 0")
    B = b.index.shape[0]
    return FamilyOutput(
        changes={"robust.disturbance_range": dmax, "disturbance.random_range": dmax},
        inputs={"prop7.key": random_words(b.seed, "prop7", b.index, 2), "prop7.top": top,
                "prop7.iterations": np.full(B, iterations, np.int32)},
    )


PROP7 = register_family(Family(
    name="prop7",
    params={"delta_max": 0.1, "top": 2.0},
    settings={"iterations": 7},
    apply=_prop7_apply,
    version="1",
    doc="a draw of the class (7.1)/(7.2) with Δ_max = delta_max per instance (its own PRNG key); the critical "
        "slope is bisected on [0, top · analytic bound] in `iterations` steps",
))


def prop7_slope(cfg: Config, inputs: Mapping[str, Array], disturbance=None) -> dict[str, Array]:
    """One draw of (7.1)/(7.2): failures at r = 0 and at the analytic r, and the draw's critical slope.

    The draw is ``disturbances.from_config(cfg, key)`` (mid-range and Δ_max from the config, the
    key from the ``prop7`` family). Probes r = 0, the analytic bound of :func:`prop7_bounds` and
    top = prop7.top × that bound, then bisects (``slope_bisection``).

    Returns scalars: analytic, discrete, linear_max [m/s], tail [m], hypotheses (R with the analytic r is
    linear over the horizon, within (7.7): Prop. 7's setting), fail_zero, fail_analytic, fail_top, feasible_analytic,
    status_zero, status_analytic (qp.Status, −1: none), critical [m/s] (0: feasible at r = 0; inf:
    fails at top), critical_low [m/s] (a failing slope below it), top [m/s].
    """
    if disturbance is not None:
        raise SweepError("task prop7_slope draws its own disturbance (family prop7); drop the other disturbance families")
    p = task_inputs(inputs, "prop7")
    eta = lip.eta(cfg.robot.com_height, cfg.robot.gravity)
    b = prop7_bounds(cfg, eta)
    scenario = disturbances.from_config(cfg, p["key"])
    top = p["top"] * b["analytic"]
    out = slope_bisection(cfg, scenario, jnp.stack([jnp.zeros_like(top), b["analytic"], top]), top, p["iterations"])
    f0, fa, ft = out["failed"][0], out["failed"][1], out["failed"][2]
    inf = jnp.asarray(jnp.inf, top.dtype)
    hypotheses = b.pop("linear")
    return {
        **b,
        "hypotheses": hypotheses,
        "fail_zero": f0, "fail_analytic": fa, "fail_top": ft, "feasible_analytic": ~fa,
        "status_zero": out["status"][0], "status_analytic": out["status"][1],
        "critical": jnp.where(f0, jnp.where(ft, inf, out["high"]), 0.0),
        "critical_low": jnp.where(f0 & ~ft, out["low"], 0.0),
        "top": top,
    }


PROP7_SLOPE = register_task(Task(
    name="prop7_slope",
    fn=prop7_slope,
    version="1",
    check=ismpc.validate,
    success="feasible_analytic",
    doc="Prop. 7 / Corollary 1: a draw's failures at r = 0 and the analytic r, and its critical slope by bisection",
))


@dataclasses.dataclass
class Prop7Report:
    """Per grid cell (δ, T_c, η, Δ_max, mid-range): the empirical minimal r against the analytic bound."""

    name: str
    cells: list[dict[str, Any]]
    inside: stats.Rate  # failures at the analytic r over the cells within Prop. 7's hypotheses (one-sided upper)
    outside: stats.Rate  # the same over the other cells (saturated R beyond (7.7))
    # the same among the draws that fail at r = 0, the informative ones: a draw that survives without any
    # restriction says nothing about the r it needs
    inside_informative: stats.Rate
    outside_informative: stats.Rate
    n: int

    def problems(self) -> list[str]:
        """Why the check fails (empty: it passes): a failure with the analytic r within the hypotheses contradicts
        Prop. 7 / Corollary 1; no draw within them failing at r = 0 leaves the check without evidence."""
        out = []
        if self.inside.k > 0:
            out.append(f"{self.inside.k} of {self.inside.n} draws within the hypotheses failed with the analytic r: "
                       "this contradicts Prop. 7 / Corollary 1")
        if self.inside_informative.n == 0:
            out.append(f"none of the {self.inside.n} draws within the hypotheses fails at r = 0: the check says "
                       "nothing about r (draw larger disturbances, i.e. a larger Δ_max or bias)")
        return out

    def table(self) -> str:
        verdict = self.problems()
        lines = [f"## Prop. 7 and Corollary 1: empirical minimal r against the analytic bound (`{self.name}`)", "",
                 f"{self.n} draws of the class (7.1)/(7.2). Failures with the analytic r in the cells within the "
                 f"hypotheses (a linear R, r ≤ d/(2T_c) (7.7)): {self.inside}; in the others (R saturated at d/2 − "
                 f"margin, beyond the proposition): {self.outside} (one-sided 95 % Clopper–Pearson upper bounds).",
                 f"Among the draws that fail at r = 0 (the informative ones: a draw that survives without any "
                 f"restriction says nothing about r): within the hypotheses {self.inside_informative}, in the others "
                 f"{self.outside_informative} (one-sided 95 % Clopper–Pearson upper bounds).",
                 "Check: " + ("passed." if not verdict else "FAILED: " + "; ".join(verdict) + "."),
                 "Empirical min r: the largest critical slope of the cell's draws (bisection, with the bisection's "
                 "last step: a slope that far below fails for some draw), i.e. the smallest r found to keep every "
                 "draw feasible.", "",
                 "| mid-range | δ [s] | T_c [s] | η [1/s] | Δ_max [m/s²] | R | n | r analytic | r discrete QP | "
                 "r (7.7) max | fail r = 0 | fail analytic (95 % upper) | fail analytic among fail r = 0 (95 % upper) | "
                 "empirical min r | empirical / analytic |",
                 "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
        for c in self.cells:
            if not math.isfinite(c["empirical"]):
                emp = f"> {c['top']:.3f} ({c['fail_top']} fail at top)"
            elif c["fail_zero"].k == 0:
                emp = "0 (no draw fails at r = 0)"
            else:
                emp = f"{c['empirical']:.4f} (−{c['resolution']:.4f})"
            ratio = f"{c['empirical'] / c['analytic']:.2f}" if math.isfinite(c["empirical"]) else "—"
            fa = c["fail_analytic"]
            lines.append(f"| {c['midrange']} | {c['delta']:g} | {c['T_c']:g} | {c['eta']:.3f} | {c['delta_max']:g} | "
                         f"{c['restriction']} | {c['n']} | {c['analytic']:.4f} | {_g4(c['discrete'])} | "
                         f"{c['linear_max']:.4f} | {c['fail_zero'].k} ({c['fail_zero'].value:.0%}) | "
                         f"{fa.k} (≤ {fa.upper:.3f}) | {_informative(c['fail_analytic_informative'])} | {emp} | {ratio} |")
        return "\n".join(lines) + "\n"

    def as_dict(self) -> dict[str, Any]:
        conv = lambda c: {k: (v.as_dict() if isinstance(v, stats.Rate) else v) for k, v in c.items()}  # noqa: E731
        return {"name": self.name, "cells": [conv(c) for c in self.cells], "inside": self.inside.as_dict(),
                "outside": self.outside.as_dict(), "inside_informative": self.inside_informative.as_dict(),
                "outside_informative": self.outside_informative.as_dict(), "problems": self.problems(), "n": self.n}


def _informative(r: stats.Rate) -> str:
    return "— (none fails at r = 0)" if r.n == 0 else f"{r.k}/{r.n} (≤ {r.upper:.3f})"


def _g4(x: float) -> str:
    return f"{x:.4f}" if math.isfinite(x) else "none"


def analyze_prop7(results: Results) -> Prop7Report:
    o, prm = results.outcome, results.params
    names = [a["name"] for a in results.axes]
    coords = np.stack([results.group.astype(float)] + [prm[n] for n in names], axis=1)
    _, cell_of = np.unique(coords, axis=0, return_inverse=True)
    cell_of = cell_of.reshape(-1)
    cfgs = {g["index"]: config.load(Path(results.root) / g["config"]) for g in results.manifest["groups"]}
    hyp = o["hypotheses"].astype(bool)
    fail_a = o["fail_analytic"].astype(bool)
    fail_0 = o["fail_zero"].astype(bool)
    cells = []
    for c in range(int(cell_of.max()) + 1 if cell_of.size else 0):
        m = cell_of == c
        i = int(np.flatnonzero(m)[0])
        cfg = cfgs[int(results.group[i])]
        crit = o["critical"][m]
        top = float(o["top"][i])
        eta = float(lip.eta(float(prm.get("robot.com_height", np.full(m.size, cfg.robot.com_height))[i]),
                            float(cfg.robot.gravity)))
        dmax = float(prm["prop7.delta_max"][i]) if "prop7.delta_max" in prm else float(cfg.robust.disturbance_range)
        empirical = float(np.max(crit)) if crit.size else float("nan")
        bisected = m & o["fail_zero"].astype(bool) & ~o["fail_top"].astype(bool)
        resolution = float(np.max(o["critical"][bisected] - o["critical_low"][bisected], initial=0.0))
        cells.append({
            "midrange": cfg.disturbance.random, "delta": cfg.mpc.sampling_time, "T_c": cfg.mpc.control_horizon,
            "eta": eta, "delta_max": dmax, "n": int(m.sum()),
            "restriction": "linear" if bool(hyp[i]) else f"saturated, margin {cfg.robust.restriction_margin * 1e3:g} mm",
            "hypotheses": bool(hyp[i]), "analytic": float(o["analytic"][i]), "discrete": float(o["discrete"][i]),
            "linear_max": float(o["linear_max"][i]), "top": top,
            "fail_zero": stats.rate(o["fail_zero"][m]), "fail_analytic": stats.rate(fail_a[m], side="upper"),
            "fail_analytic_informative": stats.rate(fail_a[m & fail_0], side="upper"),
            "fail_top": int(o["fail_top"][m].sum()), "empirical": empirical, "resolution": resolution,
        })
    return Prop7Report(results.manifest["name"], cells, inside=stats.rate(fail_a[hyp], side="upper"),
                       outside=stats.rate(fail_a[~hyp], side="upper"),
                       inside_informative=stats.rate(fail_a[hyp & fail_0], side="upper"),
                       outside_informative=stats.rate(fail_a[~hyp & fail_0], side="upper"), n=int(fail_a.size))


def prop7_figure(report: Prop7Report, path: str | Path) -> Path:
    """Left: the empirical minimal r against the analytic bound per cell (y = x: the bound is tight), with the
    discrete-QP bound; right: their ratio against Δ_max, per (mid-range, δ, T_c, η)."""
    from ismpc_jax.sweep.plots import BLACK, CYAN, MAGENTA, RED, pyplot

    plt = pyplot()
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(10, 4.0), constrained_layout=True)
    cells = report.cells
    finite = [c for c in cells if math.isfinite(c["empirical"])]
    colour = {"constant": CYAN, "walk": MAGENTA}
    for c in finite:
        col = colour.get(c["midrange"], BLACK)
        zero = c["empirical"] == 0
        ax1.errorbar(c["analytic"], c["empirical"], yerr=[[c["resolution"]], [0.0]], fmt="o" if c["hypotheses"] else "^",
                     ms=5, color=col, mfc="none" if zero else col, mec=RED if c["fail_analytic"].k else col, capsize=2)
    for c in cells:
        if math.isfinite(c["discrete"]):
            ax1.scatter(c["analytic"], c["discrete"], s=40, marker="_", color="0.5")
        if not math.isfinite(c["empirical"]):
            ax1.scatter(c["analytic"], c["top"], s=30, color=BLACK, marker="x")
    rs = [c["analytic"] for c in cells]
    if rs:
        hi = max(rs) * 1.1
        ax1.plot([0, hi], [0, hi], color=BLACK, lw=0.8, ls="--", label="empirical = analytic")
    for name, col in colour.items():
        ax1.scatter([], [], color=col, marker="o", label=f"{name} mid-range, linear R within (7.7)")
        ax1.scatter([], [], color=col, marker="^", label=f"{name} mid-range, saturated R (beyond (7.7))")
    ax1.scatter([], [], facecolor="none", edgecolor=BLACK, label="hollow: no draw fails at r = 0")
    ax1.scatter([], [], marker="_", s=40, color="0.5", label="discrete-QP bound")
    ax1.scatter([], [], color=BLACK, marker="x", label="a draw fails at every r ≤ top (drawn at top)")
    ax1.scatter([], [], facecolor="none", edgecolor=RED, label="red edge: draws fail at the analytic r")
    ax1.set_xlim(left=0)
    ax1.set_ylim(bottom=-0.002)
    ax1.set_xlabel("analytic r, (7.21) constant / (7.11) walk mid-range [m/s]")
    ax1.set_ylabel("empirical minimal r (bisection step as error bar) [m/s]")
    ax1.legend(fontsize=6)
    series: dict[tuple, list] = {}
    for c in finite:
        series.setdefault((c["midrange"], c["delta"], c["T_c"], c["eta"]), []).append(c)
    etas = sorted({key[3] for key in series})
    for (mid, d, tc, e), cs in series.items():
        pts = sorted((c["delta_max"], c["empirical"] / c["analytic"]) for c in cs)
        shade = 0.35 + 0.65 * (etas.index(e) + 1) / len(etas)
        ax2.plot(*zip(*pts), marker="o" if mid == "constant" else "^", ms=4, lw=0.8, color=colour.get(mid, BLACK),
                 alpha=shade, label=f"{mid}, δ {d:g}, T_c {tc:g}, η {e:.2f}")
    ax2.axhline(1.0, color=BLACK, lw=0.8, ls="--")
    ax2.set_xlabel("Δ_max [m/s²]")
    ax2.set_ylabel("empirical / analytic r")
    if series:
        ax2.legend(fontsize=5, ncol=2)
    return save_figure(fig, path)


def prop7(spec: SweepSpec | str | Path = DEFAULT_SPECS["prop7"], out: str | Path = "results/verify_prop7",
          **kwargs) -> tuple[Prop7Report, Results]:
    """Run (or resume) check 3 and write report.md, report.json and prop7.png into ``out``."""
    return run_study(spec, out, analyze_prop7,
                     lambda results, report, out: prop7_figure(report, out / "prop7.png"), **kwargs)
