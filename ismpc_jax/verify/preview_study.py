"""Study 2 of ``ismpc verify``, Prop. 5 and (5.48): recursive feasibility against the preview horizon T_p.

Random given footstep sequences (family ``footseq``), whose tail ZMP velocity is bounded by construction,
run in closed loop with the anticipative tail for T_p from below to above
T_p,min = T_c + log(2 v_max/(η d))/η. The report gives the failure rate against T_p − T_p,min with its
one-sided upper confidence bound, whether any failure occurs above the bound, and where failures begin.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any

import jax.numpy as jnp
import numpy as np

from ismpc_jax import config, feasibility, footsteps, lip, stats
from ismpc_jax.config import Config
from ismpc_jax.sweep import Family, FamilyBatch, FamilyOutput, Results, SweepError, SweepSpec, register_family, uniforms
from ismpc_jax.verify.checks import DEFAULT_SPECS, run_study, save_figure

__all__ = ["FOOTSEQ", "tail_velocity_bound", "PreviewReport", "analyze_preview", "preview_figure", "preview"]


# --------------------------------------------------------------------------------------
# family: random given footstep sequences with a bounded tail ZMP velocity
# --------------------------------------------------------------------------------------
def _fixed_timing(cfg: Config) -> tuple[float, float, float, float]:
    """(t_init, T_s, T_ds, δ) of a fixed-timing config, as ``footsteps._timing`` rounds them."""
    g, delta = cfg.gait, cfg.mpc.sampling_time
    if g.timing != "fixed":
        raise SweepError("family footseq: needs gait.timing = 'fixed' (the tail velocity bound uses the step timing)")
    T = max(round(float(g.step_duration) / delta) * delta, 2 * delta)
    t_init = float(g.initial_double_support) if float(g.initial_double_support) > 0 else float(g.step_duration)
    t_init = max(round(t_init / delta) * delta, delta)
    ss, ds = footsteps.split_step(jnp.asarray(T), jnp.asarray(float(g.single_support_fraction)), delta)
    return t_init, T, float(ds), delta


def tail_velocity_bound(cfg: Config, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Largest |velocity| (v_x, v_y) [m/s] of the anticipative tail's midpoint at the end of the
    preview horizon over the run, for given sequences x, y (B, N).

    The midpoint slides from p_j to p_{j+1} over the D double-support samples in D + 1 equal
    increments (timeline (5.12)), so its velocity is |Δp|/(T_ds + δ). Only the transitions whose
    slide passes t_k + T_p for some t_k in the run count. The first transition (from the initial
    midpoint, a jump) is excluded: configs keep it inside the first control horizon
    (gait.initial_double_support ≤ T_c), so it never reaches the tail's end.
    """
    t_init, T, T_ds, delta = _fixed_timing(cfg)
    Tp, dur = cfg.mpc.preview_horizon, cfg.simulation.duration
    x, y = np.atleast_2d(x), np.atleast_2d(y)
    N = x.shape[1]
    j = np.arange(1, N - 1)  # transition entry j -> j+1
    ds_end = t_init + j * T
    ds_start = ds_end - T_ds
    seen = (ds_end > Tp - 1e-9) & (ds_start - delta < dur + Tp - 1e-9)
    dx = np.abs(np.diff(x, axis=1)[:, 1:])
    dy = np.abs(np.diff(y, axis=1)[:, 1:])
    vx = np.max(np.where(seen, dx, 0.0), axis=1, initial=0.0) / (T_ds + delta)
    vy = np.max(np.where(seen, dy, 0.0), axis=1, initial=0.0) / (T_ds + delta)
    return vx, vy


def _min_preview(cfg: Config, vx: np.ndarray, vy: np.ndarray) -> np.ndarray:
    """(5.48) per instance, the larger of the two axes' bounds [s] (an axis at rest needs none)."""
    eta = float(lip.eta(float(cfg.robot.com_height), float(cfg.robot.gravity)))
    Tc = cfg.mpc.control_horizon
    out = np.full(vx.shape, -np.inf)
    for v, d in ((vx, float(cfg.robot.zmp_box_x)), (vy, float(cfg.robot.zmp_box_y))):
        with np.errstate(divide="ignore"):
            bound = np.where(v > 0, np.asarray(feasibility.min_preview_horizon(eta, Tc, d, np.maximum(v, 1e-300))), -np.inf)
        out = np.maximum(out, bound)
    return out


def _footseq_apply(b: FamilyBatch) -> FamilyOutput:
    cfg = b.cfg
    if cfg.footsteps.mode != "given":
        raise SweepError("family footseq: needs footsteps.mode = 'given' in the base config")
    N = int(b.settings["count"])
    if N < 3:
        raise SweepError(f"[family.footseq] count = {N}: need at least 3 footsteps")
    if cfg.gait.initial_double_support > cfg.mpc.control_horizon + 1e-9:
        raise SweepError("family footseq: gait.initial_double_support must be <= mpc.control_horizon, so that the "
                         "jump from the initial midpoint never reaches the end of the preview horizon")
    p = b.params
    for lo_, hi_ in (("length_min", "length_max"), ("width_min", "width_max")):
        if np.any(p[lo_] > p[hi_]):
            raise SweepError(f"family footseq: {lo_} > {hi_}")
    u = uniforms(b.seed, "footseq", b.index, 2 * N)
    lengths = p["length_min"][:, None] + (p["length_max"] - p["length_min"])[:, None] * u[:, :N]
    widths = p["width_min"][:, None] + (p["width_max"] - p["width_min"])[:, None] * u[:, N:]
    lengths[:, :2] = 0.0  # entries 0 and 1 are the initial feet, side by side
    x = np.cumsum(lengths, axis=1)
    first = 1.0 if cfg.gait.first_support == "left" else -1.0
    side = np.where(np.arange(N) % 2 == 1, first, -first)  # entry 1 supports first
    widths[:, 0] = widths[:, 1]  # the initial stance is symmetric about y = 0
    y = side[None, :] * widths / 2
    vx, vy = tail_velocity_bound(cfg, x, y)
    tp_min = _min_preview(cfg, vx, vy)
    return FamilyOutput(
        changes={"footsteps.x": x, "footsteps.y": y},
        derived={"v_x": vx, "v_y": vy, "tp_min": tp_min, "tp_margin": cfg.mpc.preview_horizon - tp_min},
    )


FOOTSEQ = register_family(Family(
    name="footseq",
    params={"length_min": -0.15, "length_max": 0.15, "width_min": 0.14, "width_max": 0.2},
    settings={"count": 12},
    apply=_footseq_apply,
    version="1",
    doc="random given footsteps: step lengths and widths uniform in their ranges; derives the tail velocity "
        "bound v_x, v_y, T_p,min of (5.48) and T_p − T_p,min",
))


# --------------------------------------------------------------------------------------
# check 2: recursive feasibility against T_p
# --------------------------------------------------------------------------------------
@dataclasses.dataclass
class PreviewReport:
    """Failure rate of the closed loop against T_p − T_p,min."""

    name: str
    groups: list[dict[str, Any]]  # per T_p: n, failures, rate, upper bound, above-bound failures
    bins: list[dict[str, Any]]  # per bin of T_p − T_p,min
    above: stats.Rate  # failures among instances with T_p ≥ T_p,min (one-sided upper bound)
    below: stats.Rate  # failures among instances with T_p < T_p,min (two-sided): the bound must be needed
    onset: float  # largest T_p − T_p,min of a failing run (nan: none): no run failed above it
    initial_failures: int
    solver_failures: int  # failures with x_u inside the region (not an infeasibility)
    n: int

    def problems(self) -> list[str]:
        """Why the check fails (empty: it passes): a failure above the bound contradicts Prop. 5; no failure
        below it leaves the check vacuous (it would pass for any bound at or below the sampled horizons)."""
        out = []
        if self.above.k > 0:
            out.append(f"{self.above.k} of {self.above.n} runs with T_p ≥ T_p,min failed: this contradicts Prop. 5 "
                       "((5.48) should make them recursively feasible)")
        if self.below.n == 0:
            out.append("no run has T_p < T_p,min: the check cannot show that horizons shorter than (5.48) fail; "
                       "sample shorter preview horizons (or faster footstep sequences)")
        elif self.below.k == 0:
            out.append(f"none of the {self.below.n} runs with T_p < T_p,min failed: the check is vacuous (no horizon "
                       "shorter than (5.48) was shown to fail); sample shorter preview horizons or faster footstep "
                       "sequences")
        return out

    def table(self) -> str:
        verdict = self.problems()
        lines = [f"## Prop. 5: recursive feasibility against T_p, (5.48) (`{self.name}`)", "",
                 f"{self.n} closed-loop runs. Failures at or above the bound (T_p ≥ T_p,min): {self.above} "
                 "(one-sided 95 % Clopper–Pearson upper bound). Failures below it (T_p < T_p,min): "
                 f"{self.below} (95 % Clopper–Pearson); the check needs some, or it passes vacuously.",
                 "Check: " + ("passed." if not verdict else "FAILED: " + "; ".join(verdict) + "."),
                 f"Failures begin at T_p − T_p,min = {_s(self.onset)} s: the largest margin of a failing run; "
                 "no run with a larger margin failed.",
                 f"Initially infeasible runs (step 0, excluded from the rates): {self.initial_failures}; failures "
                 f"with x_u still inside the region (solver, not feasibility): {self.solver_failures}.", "",
                 "| T_p [s] | T_p − T_p,min [s] (range) | n | failures | rate [95 % CI] | upper 95 % |",
                 "|---|---|---|---|---|---|"]
        for g in self.groups:
            r = g["rate"]
            lines.append(f"| {g['tp']:.3g} | {g['margin_min']:+.3f} … {g['margin_max']:+.3f} | {r.n} | {r.k} | "
                         f"{r.value:.3f} [{r.lower:.3f}, {r.upper:.3f}] | {g['upper']:.3f} |")
        lines += ["", "| T_p − T_p,min bin [s] | n | failures | rate [95 % CI] | upper 95 % |", "|---|---|---|---|---|"]
        for b in self.bins:
            r = b["rate"]
            lines.append(f"| [{b['low']:+.2f}, {b['high']:+.2f}) | {r.n} | {r.k} | {r.value:.3f} "
                         f"[{r.lower:.3f}, {r.upper:.3f}] | {b['upper']:.3f} |")
        return "\n".join(lines) + "\n"

    def as_dict(self) -> dict[str, Any]:
        conv = lambda r: {**r, "rate": r["rate"].as_dict()}  # noqa: E731
        return {"name": self.name, "groups": [conv(g) for g in self.groups], "bins": [conv(b) for b in self.bins],
                "above": self.above.as_dict(), "below": self.below.as_dict(), "onset": self.onset,
                "problems": self.problems(),
                "initial_failures": self.initial_failures, "solver_failures": self.solver_failures, "n": self.n}


def _s(x: float) -> str:
    return "n/a" if x != x else f"{x:+.3f}"


def analyze_preview(results: Results, bin_width: float = 0.1) -> PreviewReport:
    o, d = results.outcome, results.derived
    margin = d["footseq.tp_margin"]
    failed_step = o["failed_step"]
    initial = failed_step == 0
    use = ~initial
    fail = (failed_step > 0)
    solver = fail & (o["xu_margin_at_failure"] >= 0)
    groups = []
    for g in results.manifest["groups"]:
        m = (results.group == g["index"]) & use
        if not m.any():
            continue
        cfg = config.load(Path(results.root) / g["config"])
        r = stats.rate(fail[m])
        groups.append({"group": g["index"], "tp": cfg.mpc.preview_horizon, "rate": r,
                       "upper": stats.upper_bound(r.k, r.n), "margin_min": float(margin[m].min()),
                       "margin_max": float(margin[m].max())})
    lo = math.floor(margin[use].min() / bin_width) * bin_width if use.any() else 0.0
    hi = math.ceil(margin[use].max() / bin_width + 1e-9) * bin_width if use.any() else 0.0
    bins = []
    for a in np.arange(lo, hi, bin_width):
        m = use & (margin >= a) & (margin < a + bin_width)
        if m.any():
            r = stats.rate(fail[m])
            bins.append({"low": float(a), "high": float(a + bin_width), "rate": r, "upper": stats.upper_bound(r.k, r.n)})
    above = use & (margin >= 0)
    below = use & (margin < 0)
    onset = float(margin[fail & use].max()) if (fail & use).any() else float("nan")
    return PreviewReport(results.manifest["name"], groups, bins, above=stats.rate(fail[above], side="upper"),
                         below=stats.rate(fail[below]), onset=onset, initial_failures=int(initial.sum()),
                         solver_failures=int(solver.sum()), n=int(use.sum()))


def preview_figure(results: Results, report: PreviewReport, path: str | Path) -> Path:
    from ismpc_jax.sweep.plots import BLACK, MAGENTA, RED, pyplot

    plt = pyplot()
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(10, 3.6), constrained_layout=True)
    c = np.array([0.5 * (b["low"] + b["high"]) for b in report.bins])
    rate = np.array([b["rate"].value for b in report.bins])
    err = np.array([[b["rate"].value - b["rate"].lower, b["rate"].upper - b["rate"].value] for b in report.bins]).T
    ax1.errorbar(c, rate, yerr=err, fmt="o", color=BLACK, capsize=3, ms=4, label="failure rate (95 % CI)")
    ax1.plot(c, [b["upper"] for b in report.bins], "v", color=MAGENTA, ms=5, label="one-sided 95 % upper bound")
    ax1.axvline(0.0, color=RED, lw=1.0, ls="--", label="(5.48)")
    ax1.set_xlabel("T_p − T_p,min [s]")
    ax1.set_ylabel("recursive-feasibility failure rate")
    ax1.set_ylim(-0.02, 1.02)
    ax1.legend(fontsize=7)
    tp = [g["tp"] for g in report.groups]
    ax2.errorbar(tp, [g["rate"].value for g in report.groups],
                 yerr=[[g["rate"].value - g["rate"].lower for g in report.groups],
                       [g["rate"].upper - g["rate"].value for g in report.groups]], fmt="o", color=BLACK, capsize=3)
    tpmin = results.derived["footseq.tp_min"]
    ax2.axvspan(float(np.min(tpmin)), float(np.max(tpmin)), color=RED, alpha=0.12, label="T_p,min of the runs")
    ax2.set_xlabel("T_p [s]")
    ax2.set_ylabel("failure rate (95 % CI)")
    ax2.set_ylim(-0.02, 1.02)
    ax2.legend(fontsize=7)
    return save_figure(fig, path)


def preview(spec: SweepSpec | str | Path = DEFAULT_SPECS["preview"], out: str | Path = "results/verify_preview",
            **kwargs) -> tuple[PreviewReport, Results]:
    """Run (or resume) check 2 and write report.md, report.json and preview.png into ``out``."""
    return run_study(spec, out, analyze_preview,
                     lambda results, report, out: preview_figure(results, report, out / "preview.png"), **kwargs)
