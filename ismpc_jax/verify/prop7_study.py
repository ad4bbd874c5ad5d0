"""Statistical verification of the basic and the robust scheme (Sects. 5.6, 7.4), on top of the sweep engine.

Each check is a sweep (configs/sweeps/verify_*.toml), an analysis with Clopper–Pearson
intervals, a Markdown/JSON report and a figure:

1. ``regions`` (Prop. 4): states sampled along random walks, in and around the analytic
   feasibility region [x_u^m, x_u^M]; each QP is solved and its status compared with the
   prediction. Reports the agreement rate and the signed distance to the region boundary of
   every disagreement, against the solver tolerance.
2. ``preview`` (Prop. 5, (5.48)): random given footstep sequences (the ``footseq`` family),
   whose tail ZMP velocity is bounded by construction, run in closed loop with the
   anticipative tail for T_p from below to above T_p,min = T_c + log(2 v_max/(η d))/η.
   Reports the failure rate against T_p − T_p,min with its one-sided upper confidence bound,
   whether any failure occurs above the bound, and where failures begin.
3. ``prop7`` (Prop. 7 and Corollary 1): draws of the class (7.1)/(7.2) (family ``prop7``: its own
   PRNG key per instance) over a grid of η, δ, T_c, Δ_max and the mid-range kind (constant:
   (7.21); random walk: (7.11)). Per draw: failure at r = 0 and at the analytic r, and the critical
   slope by bisection (``slope_bisection``, shared with experiments/prop7_check.py). Reports, per
   cell, the empirical minimal r (the largest critical slope) against the analytic bound, and the
   failure rate at the analytic r with its one-sided upper bound, inside and outside the
   proposition's hypotheses (a linear R within (7.7)).

Families and tasks registered here: ``footseq`` (random given footstep sequences, and their
tail-velocity bound), ``probe`` (the sampled state of a region probe), ``prop7`` (draws of
(7.1)/(7.2)); tasks ``region_probe`` and ``prop7_slope``.
"""

from __future__ import annotations

import dataclasses
import json
import math
import tomllib
from pathlib import Path
from typing import Any, Mapping

import jax
import jax.numpy as jnp
import numpy as np
from jax import Array

from ismpc_jax import config, disturbances, feasibility, footsteps, ismpc, lip, qp, robust, stats, sweep
from ismpc_jax._pytree import replace
from ismpc_jax.config import Config
from ismpc_jax.qp.problem import Status
from ismpc_jax.sweep_spec import Family, FamilyBatch, FamilyOutput, SweepError, Task, register_family, register_task
from ismpc_jax.sweep_spec import random_words, spec_from_dict, uniforms
from ismpc_jax.sweep_tasks import region_margin, task_inputs
from ismpc_jax.timeline import timeline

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
    "QUICK",
    "DEFAULT_SPECS",
]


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

    def advance(carry, _):
        i, t, gait = carry
        nxt = footsteps.advance(gait, footsteps.plan(cfg, gait, t, given=given), t + period)
        live = i < k
        gait = jax.tree.map(lambda a, b: jnp.where(live, a, b), nxt, gait)
        return (i + 1, jnp.where(live, t + period, t), gait), None

    # a scan of static length (masked past k) rather than a loop of traced length: same result,
    # and under vmap it does not wait on the batch's largest k any longer than K steps
    (_, t, gait), _ = jax.lax.scan(advance, (jnp.asarray(0, jnp.int32), jnp.asarray(0.0, dtype), state.gait),
                                   None, length=K)
    plan = footsteps.plan(cfg, gait, t, given=given)
    tl = timeline(plan, t, delta, P)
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
# loading verify specs with overrides (reduced sizes for tests and --quick)
# --------------------------------------------------------------------------------------
def load_spec_with(path: str | Path, changes: Mapping[str, Any] | None = None) -> sweep.SweepSpec:
    """A sweep TOML with dotted overrides of its own tables, e.g. {"sweep.samples": 8,
    'axes."mpc.preview_horizon".values': [1.0, 2.0]} (keys split on dots outside quotes)."""
    path = Path(path)
    data = tomllib.loads(path.read_text())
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


def analyze_regions(results: sweep.Results) -> RegionsReport:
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


def regions_figure(results: sweep.Results, path: str | Path) -> Path:
    """Left: agreement against |d| / eps (distance to the boundary in solver tolerances), for x_u inside and
    outside the region; right: |d| of every disagreement per group, with the group's eps."""
    from ismpc_jax.sweep_plots import BLACK, CYAN, MAGENTA, RED, _pyplot

    plt = _pyplot()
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
    path = Path(path)
    fig.savefig(path, dpi=130)
    plt.close(fig)
    return path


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
    onset: float  # largest T_p − T_p,min of a failing run (nan: none): no run failed above it
    initial_failures: int
    solver_failures: int  # failures with x_u inside the region (not an infeasibility)
    n: int

    def table(self) -> str:
        lines = [f"## Prop. 5: recursive feasibility against T_p, (5.48) (`{self.name}`)", "",
                 f"{self.n} closed-loop runs. Failures at or above the bound (T_p ≥ T_p,min): {self.above} "
                 "(one-sided 95 % Clopper–Pearson upper bound).",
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
                "above": self.above.as_dict(), "onset": self.onset,
                "initial_failures": self.initial_failures, "solver_failures": self.solver_failures, "n": self.n}


def _s(x: float) -> str:
    return "n/a" if x != x else f"{x:+.3f}"


def analyze_preview(results: sweep.Results, bin_width: float = 0.1) -> PreviewReport:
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
    onset = float(margin[fail & use].max()) if (fail & use).any() else float("nan")
    return PreviewReport(results.manifest["name"], groups, bins, stats.rate(fail[above], side="upper"), onset,
                         int(initial.sum()), int(solver.sum()), int(use.sum()))


def preview_figure(results: sweep.Results, report: PreviewReport, path: str | Path) -> Path:
    from ismpc_jax.sweep_plots import BLACK, MAGENTA, RED, _pyplot

    plt = _pyplot()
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
    path = Path(path)
    fig.savefig(path, dpi=130)
    plt.close(fig)
    return path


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


def restriction_failure(cfg: Config, scenario, slope: Array) -> tuple[Array, Array]:
    """One closed loop (``ismpc.mpc_step`` under ``lax.scan``) with the restriction slope r = ``slope`` [m/s].

    Returns (failed_step, status): the first infeasible step (−1: feasible throughout) and its
    QP status (−1: none). ``cfg.robust.restriction`` picks the shape of R; its slope rule is ignored.
    """
    dtype = jnp.result_type(cfg.robust.restriction_margin)
    cfg = replace(cfg, robust=replace(cfg.robust, slope_rule="given", restriction_slope=jnp.asarray(slope, dtype)))
    model = ismpc.prepare(cfg)
    state0 = ismpc.initial_state(cfg)

    def body(carry, _):
        state, status = carry
        w_true, w_known, jump = ismpc._disturbance_at(scenario, state, cfg.mpc.period, model.eta)
        nxt, _, _, sol = ismpc.mpc_step(cfg, model, state, w_true, w_known, jump)
        newly = nxt.failed & ~state.failed
        return (nxt, jnp.where(newly, sol.status.astype(jnp.int32), status)), None

    (final, status), _ = jax.lax.scan(body, (state0, jnp.asarray(-1, jnp.int32)), None, length=ismpc.steps_in(cfg))
    return final.failed_step, status


def slope_bisection(cfg: Config, scenario, probes: Array, top: Array, iterations: Array) -> dict[str, Array]:
    """Closed-loop failures at the probe slopes, then a bisection for the draw's critical slope on [0, top] (one instance).

    One loop of ``len(probes) + iterations`` closed loops (``restriction_failure``), so that a
    single closed loop is traced. The bisection keeps ``low`` failing and ``high`` feasible; it
    is meaningful when the draw fails at r = 0 and not at ``top`` (the caller checks, e.g. with
    probes 0 and ``top``): then ``high`` is a slope that keeps the draw feasible, within
    top/2^iterations of where it turns feasible (a crossing: feasibility need not be monotone in r).

    Args:
        probes: (n,) slopes [m/s] (n static, may be 0); top: upper end [m/s]; iterations: bisection steps (traced).
    Returns: failed (n,) bool and status (n,) int32 at the probes, low and high [m/s].
    """
    probes = jnp.asarray(probes, jnp.result_type(cfg.robust.restriction_margin))
    n = probes.shape[0]
    zero = jnp.zeros((), probes.dtype)

    def body(i, carry):
        lo, hi, failed, status = carry
        if n:
            probing = i < n
            j = jnp.minimum(i, n - 1)
            r = jnp.where(probing, probes[j], 0.5 * (lo + hi))
        else:
            probing, j, r = jnp.asarray(False), 0, 0.5 * (lo + hi)
        k, st = restriction_failure(cfg, scenario, r)
        fails = k >= 0
        if n:
            failed = jnp.where(probing, failed.at[j].set(fails), failed)
            status = jnp.where(probing, status.at[j].set(st), status)
        bisect = ~probing
        lo = jnp.where(bisect & fails, r, lo)
        hi = jnp.where(bisect & ~fails, r, hi)
        return lo, hi, failed, status

    init = (zero, jnp.asarray(top, probes.dtype), jnp.zeros(n, bool), jnp.full(n, -1, jnp.int32))
    lo, hi, failed, status = jax.lax.fori_loop(0, n + jnp.asarray(iterations, jnp.int32), body, init)
    return {"failed": failed, "status": status, "low": lo, "high": hi}


def _prop7_apply(b: FamilyBatch) -> FamilyOutput:
    cfg = b.cfg
    why = []
    if cfg.disturbance.random == "none":
        why.append("disturbance.random = 'constant' (Corollary 1) or 'walk' (Prop. 7)")
    if cfg.robust.restriction == "none":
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
    n: int

    def table(self) -> str:
        lines = [f"## Prop. 7 and Corollary 1: empirical minimal r against the analytic bound (`{self.name}`)", "",
                 f"{self.n} draws of the class (7.1)/(7.2). Failures with the analytic r in the cells within the "
                 f"hypotheses (a linear R, r ≤ d/(2T_c) (7.7)): {self.inside}; in the others (R saturated at d/2 − "
                 f"margin, beyond the proposition): {self.outside} (one-sided 95 % Clopper–Pearson upper bounds).",
                 "Empirical min r: the largest critical slope of the cell's draws (bisection, with the bisection's "
                 "last step: a slope that far below fails for some draw), i.e. the smallest r found to keep every "
                 "draw feasible.", "",
                 "| mid-range | δ [s] | T_c [s] | η [1/s] | Δ_max [m/s²] | R | n | r analytic | r discrete QP | "
                 "r (7.7) max | fail r = 0 | fail analytic (95 % upper) | empirical min r | empirical / analytic |",
                 "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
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
                         f"{fa.k} (≤ {fa.upper:.3f}) | {emp} | {ratio} |")
        return "\n".join(lines) + "\n"

    def as_dict(self) -> dict[str, Any]:
        conv = lambda c: {k: (v.as_dict() if isinstance(v, stats.Rate) else v) for k, v in c.items()}  # noqa: E731
        return {"name": self.name, "cells": [conv(c) for c in self.cells], "inside": self.inside.as_dict(),
                "outside": self.outside.as_dict(), "n": self.n}


def _g4(x: float) -> str:
    return f"{x:.4f}" if math.isfinite(x) else "none"


def analyze_prop7(results: sweep.Results) -> Prop7Report:
    o, prm = results.outcome, results.params
    names = [a["name"] for a in results.axes]
    coords = np.stack([results.group.astype(float)] + [prm[n] for n in names], axis=1)
    _, cell_of = np.unique(coords, axis=0, return_inverse=True)
    cell_of = cell_of.reshape(-1)
    cfgs = {g["index"]: config.load(Path(results.root) / g["config"]) for g in results.manifest["groups"]}
    hyp = o["hypotheses"].astype(bool)
    fail_a = o["fail_analytic"].astype(bool)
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
            "fail_top": int(o["fail_top"][m].sum()), "empirical": empirical, "resolution": resolution,
        })
    return Prop7Report(results.manifest["name"], cells, stats.rate(fail_a[hyp], side="upper"),
                       stats.rate(fail_a[~hyp], side="upper"), int(fail_a.size))


def prop7_figure(report: Prop7Report, path: str | Path) -> Path:
    """Left: the empirical minimal r against the analytic bound per cell (y = x: the bound is tight), with the
    discrete-QP bound; right: their ratio against Δ_max, per (mid-range, δ, T_c, η)."""
    from ismpc_jax.sweep_plots import BLACK, CYAN, MAGENTA, RED, _pyplot

    plt = _pyplot()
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
    path = Path(path)
    fig.savefig(path, dpi=130)
    plt.close(fig)
    return path


# --------------------------------------------------------------------------------------
# entry points (CLI and experiment scripts)
# --------------------------------------------------------------------------------------
DEFAULT_SPECS = {"regions": "configs/sweeps/verify_regions.toml", "preview": "configs/sweeps/verify_preview.toml",
                 "prop7": "configs/sweeps/verify_prop7.toml"}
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


def _run_check(spec, out: str | Path, **kwargs) -> sweep.Results:
    out = Path(out)
    return sweep.run(spec, out, plots=False, **kwargs)


def regions(spec: sweep.SweepSpec | str | Path = DEFAULT_SPECS["regions"], out: str | Path = "results/verify_regions",
            **kwargs) -> tuple[RegionsReport, sweep.Results]:
    """Run (or resume) check 1 and write report.md, report.json and regions.png into ``out``."""
    results = _run_check(spec, out, **kwargs)
    report = analyze_regions(results)
    _write(out, report, results.root)
    regions_figure(results, Path(out) / "regions.png")
    return report, results


def preview(spec: sweep.SweepSpec | str | Path = DEFAULT_SPECS["preview"], out: str | Path = "results/verify_preview",
            **kwargs) -> tuple[PreviewReport, sweep.Results]:
    """Run (or resume) check 2 and write report.md, report.json and preview.png into ``out``."""
    results = _run_check(spec, out, **kwargs)
    report = analyze_preview(results)
    _write(out, report, results.root)
    preview_figure(results, report, Path(out) / "preview.png")
    return report, results


def _write(out, report, root) -> None:
    from ismpc_jax.sweep_store import atomic_write_text

    out = Path(out)
    atomic_write_text(out / "report.md", report.table())
    atomic_write_text(out / "report.json", json.dumps(report.as_dict(), indent=1, default=float) + "\n")


def prop7(spec: sweep.SweepSpec | str | Path = DEFAULT_SPECS["prop7"], out: str | Path = "results/verify_prop7",
          **kwargs) -> tuple[Prop7Report, sweep.Results]:
    """Run (or resume) check 3 and write report.md, report.json and prop7.png into ``out``."""
    results = _run_check(spec, out, **kwargs)
    report = analyze_prop7(results)
    _write(out, report, results.root)
    prop7_figure(report, Path(out) / "prop7.png")
    return report, results
