"""Study 1 of ``ismpc verify``, Prop. 4: the QP's feasibility against the analytic region [x_u^m, x_u^M].

States are sampled along random walks, in and around the region (family ``probe``); each QP is solved
(task ``region_probe``) and its status compared with the prediction. The report gives the agreement rate
and the signed distance to the region boundary of every disagreement, against the solver tolerance.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any, Mapping

import jax
import jax.numpy as jnp
import numpy as np
from jax import Array

from ismpc_jax import config, feasibility, footsteps, ismpc, qp, stats
from ismpc_jax._pytree import replace
from ismpc_jax.config import Config
from ismpc_jax.qp.problem import Status
from ismpc_jax.sweep import Family, FamilyBatch, FamilyOutput, Results, SweepSpec, Task, register_family, register_task
from ismpc_jax.sweep.closed_loop import region_margin, task_inputs
from ismpc_jax.timeline import switch_tolerance, timeline
from ismpc_jax.verify.checks import DEFAULT_SPECS, run_study, save_figure

__all__ = ["PROBE", "REGION_PROBE", "region_probe", "RegionsReport", "analyze_regions", "regions_figure", "regions"]


# --------------------------------------------------------------------------------------
# family + task: probing the feasibility region
# --------------------------------------------------------------------------------------
_PROBE_PARAMS = {
    "time": 0.0,  # t_k [s] along the walk (rounded down to the sampling grid)
    "fx": 0.5, "fy": 0.5,  # x_u as a fraction of the region [lo, hi] per axis (bulk mode)
    "zx": 0.0, "zy": 0.0,  # the current ZMP in its box, fraction of the half size, [-1, 1]
    "edge": 0.0,  # 1: place x_u at 10^edge_exp region widths from a boundary
    "edge_exp": -3.0, "edge_axis": 0.0, "edge_side": 0.0, "edge_out": 0.0,
}


def _probe_apply(b: FamilyBatch) -> FamilyOutput:
    return FamilyOutput(inputs={f"probe.{k}": np.asarray(v, dtype=float) for k, v in b.params.items()})


PROBE = register_family(Family(
    name="probe",
    params=_PROBE_PARAMS,
    apply=_probe_apply,
    version="1",
    doc="a state to test against the Prop. 4 region: time along the walk, ZMP in its box, x_u relative to the region",
))


def _fractions(p: Mapping[str, Array]) -> Array:
    """x_u's position in the region per axis (2,): bulk (fx, fy), or pinned near one boundary."""
    bulk = jnp.stack([p["fx"], p["fy"]])
    offset = 10.0 ** p["edge_exp"]
    side = jnp.round(p["edge_side"])
    out = jnp.where(p["edge_out"] > 0.5, 1.0, -1.0)  # +1: outside the region
    pinned = jnp.where(side > 0.5, 1.0 + out * offset, 0.0 - out * offset)
    other = 0.1 + 0.8 * jnp.clip((bulk + 0.5) / 2.0, 0.0, 1.0)  # the other axis strictly inside
    axis = jnp.round(p["edge_axis"])
    edge = jnp.where(jnp.arange(2) == axis, pinned, other)
    return jnp.where(p["edge"] > 0.5, edge, bulk)


def region_probe(cfg: Config, inputs: Mapping[str, Array], disturbance=None) -> dict[str, Array]:
    """Solve the IS-MPC QP at a sampled state and compare its status with Prop. 4's region.

    The gait is advanced along the walk to t_k (footstep timing does not depend on the CoM in
    the basic scheme); the ZMP is placed in its box, x_u in or around [lo, hi] of
    ``feasibility.region``; the QP of ``ismpc.build_qp`` is solved cold with ``cfg.solver``.
    Returns: solved, inside (the region's prediction), agree, decided (SOLVED or
    PRIMAL_INFEASIBLE), status, distance (signed distance of x_u to the region boundary [m],
    > 0 inside), width (smaller region width [m]), time, iterations, primal_residual, box_angle_max.
    """
    p = task_inputs(inputs, "probe")
    C, P, delta = cfg.mpc.control_samples, cfg.mpc.preview_samples, cfg.mpc.sampling_time
    period = cfg.mpc.period
    model = ismpc.prepare(cfg)
    state = ismpc.initial_state(cfg)
    given = model.given if cfg.footsteps.mode == "given" else None
    K = ismpc.steps_in(cfg)
    k = jnp.clip(jnp.floor(p["time"] / period + 1e-9), 0, K - 1).astype(jnp.int32)
    dtype = state.lip.dtype
    tol = switch_tolerance(delta, period)
    at = lambda i: i.astype(dtype) * jnp.asarray(period, dtype)  # noqa: E731  (t_i from the count, as the loop)

    def advance(carry, _):
        i, t, gait = carry
        nxt = footsteps.advance(gait, footsteps.plan(cfg, gait, t, given=given, tolerance=tol), at(i + 1), tol)
        live = i < k
        gait = jax.tree.map(lambda a, b: jnp.where(live, a, b), nxt, gait)
        return (i + 1, jnp.where(live, at(i + 1), t), gait), None

    # a scan of static length (masked past k) rather than a loop of traced length: same result,
    # and under vmap it does not wait on the batch's largest k any longer than K steps
    (_, t, gait), _ = jax.lax.scan(advance, (jnp.asarray(0, jnp.int32), jnp.asarray(0.0, dtype), state.gait),
                                   None, length=K)
    plan = footsteps.plan(cfg, gait, t, given=given, tolerance=tol)
    tl = timeline(plan, t, delta, P, tol)
    c, s = jnp.cos(tl.angle[0]), jnp.sin(tl.angle[0])
    local = jnp.stack([p["zx"], p["zy"]]) * tl.half_size[0]
    zmp = tl.center[0] + jnp.stack([c * local[0] - s * local[1], s * local[0] + c * local[1]])
    lo, hi = feasibility.region(tl, zmp, model.eta, delta, C, P, cfg.mpc.tail, cfg.mpc.residual_tail)
    xu = lo + _fractions(p) * (hi - lo)
    com = zmp
    lip_state = jnp.stack([com, model.eta * (xu - com), zmp], axis=-1)
    st = replace(state, lip=lip_state, gait=gait, time=t)
    op, q, l, u = ismpc.build_qp(cfg, model, st, tl)
    ref = ismpc.reference_velocities(tl, zmp, delta, C)
    sol = qp.solve_operator(op, q, l, u, cfg.solver, shift=ref)
    distance = region_margin(xu, lo, hi)
    solved = sol.status == Status.SOLVED
    inside = distance >= 0
    return {
        "solved": solved,
        "inside": inside,
        "agree": solved == inside,
        "decided": solved | (sol.status == Status.PRIMAL_INFEASIBLE),
        "status": sol.status.astype(jnp.int32),
        "distance": distance,
        "width": jnp.min(hi - lo),
        "time": t,
        "iterations": sol.iterations.astype(jnp.int32),
        "primal_residual": sol.primal_residual,
        "box_angle_max": jnp.max(jnp.abs(tl.angle[:C + 1])),
    }


REGION_PROBE = register_task(Task(
    name="region_probe",
    fn=region_probe,
    version="1",
    check=ismpc.validate,
    success="agree",
    margins=("distance",),
    doc="QP status at a sampled state against the Prop. 4 region",
))


# --------------------------------------------------------------------------------------
# check 1: regions
# --------------------------------------------------------------------------------------
@dataclasses.dataclass
class RegionsReport:
    """Agreement of QP status with the Prop. 4 region, overall, per group, per population and distance band.

    A disagreement is either a *wrong decision* (SOLVED with x_u outside the region, or certified
    PRIMAL_INFEASIBLE with x_u inside) or an *undecided* QP (MAX_ITER and other statuses).
    """

    name: str
    overall: stats.Rate
    far: stats.Rate  # agreement of the decided QPs farther than eps from the boundary (eps: the group's tolerance)
    wrong_ratio: float  # max |d| / eps over the wrong decisions
    undecided_ratio: float  # max |d| / eps over the undecided QPs
    rows: list[dict[str, Any]]  # per group
    populations: list[dict[str, Any]]  # bulk probes / probes pinned near a boundary
    bands: list[dict[str, Any]]  # agreement per |distance| band
    disagreements: list[dict[str, Any]]  # up to 200: instance, group, distance, status
    n: int

    def table(self) -> str:
        lines = [f"## Prop. 4: QP feasibility against the analytic region (`{self.name}`)", "",
                 f"Agreement of the QP status with the region: {self.overall} over {self.n} sampled states "
                 f"(95 % Clopper–Pearson). Decided QPs farther than the solver tolerance eps from the boundary: "
                 f"{self.far}. Every wrong decision lies within {self.wrong_ratio:.2g} eps of the boundary; undecided "
                 f"QPs (iteration cap) within {self.undecided_ratio:.3g} eps.", "",
                 "| group | solver eps [m] | n | agreement [95 % CI] | wrong decisions | max \\|d\\| wrong [m] | "
                 "undecided | max \\|d\\| undecided [m] |", "|---|---|---|---|---|---|---|---|"]
        for r in self.rows:
            a = r["agreement"]
            lines.append(f"| {r['label']} | {r['eps']:.0e} | {a.n} | {a.value:.4f} [{a.lower:.4f}, {a.upper:.4f}] | "
                         f"{r['wrong']} ({r['solved_outside']} solved outside, {r['infeasible_inside']} infeasible "
                         f"inside) | {_g(r['max_wrong'])} | {r['undecided']} | {_g(r['max_undecided'])} |")
        lines += ["", "| probes | n | agreement [95 % CI] |", "|---|---|---|"]
        for p in self.populations:
            a = p["agreement"]
            lines.append(f"| {p['label']} | {a.n} | {a.value:.4f} [{a.lower:.4f}, {a.upper:.4f}] |")
        lines += ["", "Agreement by distance d of x_u to the region boundary (all groups):", "",
                  "| \\|d\\| [m] | n | agreement [95 % CI] |", "|---|---|---|"]
        for b in self.bands:
            a = b["agreement"]
            lines.append(f"| {b['label']} | {a.n} | {a.value:.4f} [{a.lower:.3g}, {a.upper:.3g}] |")
        return "\n".join(lines) + "\n"

    def as_dict(self) -> dict[str, Any]:
        conv = lambda r: {**r, "agreement": r["agreement"].as_dict()}  # noqa: E731
        return {"name": self.name, "overall": self.overall.as_dict(), "far": self.far.as_dict(),
                "wrong_ratio": self.wrong_ratio, "undecided_ratio": self.undecided_ratio,
                "rows": [conv(r) for r in self.rows], "populations": [conv(p) for p in self.populations],
                "bands": [conv(b) for b in self.bands], "disagreements": self.disagreements, "n": self.n}


def _g(x: float) -> str:
    return "—" if x != x else f"{x:.2e}"


BANDS = (0.0, 1e-9, 1e-8, 1e-7, 1e-6, 1e-5, 1e-4, 1e-3, 1e-2, math.inf)


def _max_abs(x: np.ndarray) -> float:
    return float(np.max(np.abs(x))) if x.size else float("nan")


def analyze_regions(results: Results) -> RegionsReport:
    o = results.outcome
    agree = o["agree"].astype(bool)
    dist = o["distance"].astype(float)
    solved, inside, decided = o["solved"].astype(bool), o["inside"].astype(bool), o["decided"].astype(bool)
    wrong = decided & ~agree
    undecided = ~decided
    eps_of = np.zeros(agree.size)
    rows = []
    for g in results.manifest["groups"]:
        mask = results.group == g["index"]
        if not mask.any():
            continue
        cfg = config.load(Path(results.root) / g["config"])
        eps_of[mask] = cfg.solver.eps_abs
        label = ", ".join(f"{k}={v}" for k, v in g["static"].items() if k != "solver.eps_abs") or "base"
        rows.append({"group": g["index"], "label": label, "eps": cfg.solver.eps_abs, "agreement": stats.rate(agree[mask]),
                     "wrong": int((mask & wrong).sum()), "solved_outside": int((mask & wrong & solved).sum()),
                     "infeasible_inside": int((mask & wrong & ~solved & inside).sum()),
                     "max_wrong": _max_abs(dist[mask & wrong]), "undecided": int((mask & undecided).sum()),
                     "max_undecided": _max_abs(dist[mask & undecided])})
    populations = []
    if "probe.edge" in results.params:
        edge = results.params["probe.edge"] > 0.5
        populations = [{"label": "bulk: x_u uniform over [-0.5, 1.5] region widths", "agreement": stats.rate(agree[~edge])},
                       {"label": "edge: x_u at 10^e region widths from a boundary", "agreement": stats.rate(agree[edge])}]
    bands = []
    for a, b in zip(BANDS[:-1], BANDS[1:]):
        mask = (np.abs(dist) >= a) & (np.abs(dist) < b)
        if mask.any():
            label = f"[{a:.0e}, {b:.0e})" if math.isfinite(b) else f"≥ {a:.0e}"
            bands.append({"label": label, "low": a, "high": b, "agreement": stats.rate(agree[mask])})
    dis = []
    for i in np.flatnonzero(~agree)[:200]:
        dis.append({"instance": int(results.index[i]), "group": int(results.group[i]), "distance": float(dist[i]),
                    "status": Status(int(o["status"][i])).name, "width": float(o["width"][i])})
    ratio = np.abs(dist) / eps_of
    far = decided & (ratio >= 1.0)
    return RegionsReport(results.manifest["name"], stats.rate(agree), stats.rate(agree[far]),
                         float(np.max(ratio[wrong], initial=0.0)), float(np.max(ratio[undecided], initial=0.0)), rows,
                         populations, bands, dis, int(agree.size))


def regions_figure(results: Results, path: str | Path) -> Path:
    """Left: agreement against |d| / eps (distance to the boundary in solver tolerances), for x_u inside and
    outside the region; right: |d| of every disagreement per group, with the group's eps."""
    from ismpc_jax.sweep.plots import BLACK, CYAN, MAGENTA, RED, pyplot

    plt = pyplot()
    o = results.outcome
    agree, dist = o["agree"].astype(bool), o["distance"].astype(float)
    groups = results.manifest["groups"]
    eps = {g["index"]: config.load(Path(results.root) / g["config"]).solver.eps_abs for g in groups}
    ratio = np.abs(dist) / np.array([eps[int(g)] for g in results.group])
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(10, 3.8), constrained_layout=True)
    edges = np.logspace(-6, 5, 23)
    for sign, colour, name in ((1, CYAN, "x_u inside the region"), (-1, MAGENTA, "x_u outside")):
        sel = np.sign(dist) == sign
        centres, rate, lo, hi = [], [], [], []
        for a, b in zip(edges[:-1], edges[1:]):
            m = sel & (ratio >= a) & (ratio < b)
            if m.any():
                r = stats.rate(agree[m])
                centres.append(math.sqrt(a * b))
                rate.append(r.value)
                lo.append(r.lower)
                hi.append(r.upper)
        if centres:
            ax1.fill_between(centres, lo, hi, color=colour, alpha=0.3)
            ax1.plot(centres, rate, marker="o", ms=3, color=colour, label=name)
    ax1.axvline(1.0, color=BLACK, lw=0.8, ls="--", label="|d| = eps")
    ax1.set_xscale("log")
    ax1.set_xlabel("|d| / eps: distance of x_u to the region boundary in solver tolerances")
    ax1.set_ylabel("agreement with Prop. 4 (95 % CI)")
    ax1.set_ylim(-0.02, 1.02)
    ax1.legend(fontsize=7)
    for g in groups:
        m = (results.group == g["index"]) & ~agree
        decided = o["decided"].astype(bool)
        for sel, marker, colour in ((m & decided, "o", RED), (m & ~decided, "x", BLACK)):
            if sel.any():
                ax2.scatter(np.full(sel.sum(), g["index"]), np.abs(dist[sel]), s=10, marker=marker, color=colour)
        ax2.scatter([g["index"]], [eps[g["index"]]], marker="_", s=300, color=BLACK)
    ax2.scatter([], [], s=10, marker="o", color=RED, label="wrong decision")
    ax2.scatter([], [], s=10, marker="x", color=BLACK, label="undecided (iteration cap)")
    ax2.scatter([], [], marker="_", s=150, color=BLACK, label="solver eps")
    ax2.set_yscale("log")
    ax2.set_xticks([g["index"] for g in groups],
                   [", ".join(str(v) for v in g["static"].values()) or "base" for g in groups], rotation=30,
                   ha="right", fontsize=7)
    ax2.set_ylabel("|d| of the disagreements [m]")
    ax2.legend(fontsize=7)
    return save_figure(fig, path)


def regions(spec: SweepSpec | str | Path = DEFAULT_SPECS["regions"], out: str | Path = "results/verify_regions",
            **kwargs) -> tuple[RegionsReport, Results]:
    """Run (or resume) check 1 and write report.md, report.json and regions.png into ``out``."""
    return run_study(spec, out, analyze_regions,
                     lambda results, report, out: regions_figure(results, out / "regions.png"), **kwargs)
