"""The empirical feasibility map of the ``mjx_kick`` sweep beside Prop. 4's region: per gait phase, which CoM
velocity kicks the MJX robot survived, the region x_u^m ≤ x_u ≤ x_u^M of the LIP at the same state mapped into
kick space (Δẋ_c = η (x_u − x_u⁰): a rectangle), and their agreement (overlap, boundary distances).

``maps(results)`` reads a sweep's results (``ismpc_jax.sweep.load``), ``agreement`` scores one phase,
``draw`` plots every phase, ``table`` writes the scores as Markdown.
"""

from __future__ import annotations

import dataclasses

import numpy as np

__all__ = ["PhaseMap", "maps", "from_arrays", "agreement", "boundary_points", "draw", "table"]


@dataclasses.dataclass(frozen=True)
class PhaseMap:
    """One phase's grid: kicks vx (nx,), vy (ny,) [m/s]; outcomes (ny, nx) bool; Prop. 4's rectangle [m/s]."""

    phase: float
    time: float  # [s] of the kick
    vx: np.ndarray
    vy: np.ndarray
    survived: np.ndarray
    fallen: np.ndarray
    mpc_failed: np.ndarray
    predicted: np.ndarray  # x_u inside Prop. 4's region at the kick (from the MPC's state)
    region: tuple[float, float, float, float]  # (vx_lo, vx_hi, vy_lo, vy_hi): the predicted set in kick space
    eta: float
    failed_at_kick: np.ndarray | None = None  # the QP of the kick's own step failed (None: not recorded)


def from_arrays(phase: float, time: float, vx: np.ndarray, vy: np.ndarray, out: dict[str, np.ndarray]) -> PhaseMap:
    """A PhaseMap from per-instance arrays (kicks ``vx``, ``vy`` (n,); ``out`` the task's outcomes (n,))."""
    vx, vy = np.asarray(vx, float), np.asarray(vy, float)
    xs, ys = np.unique(vx), np.unique(vy)
    if xs.size * ys.size != vx.size:
        raise ValueError(f"phase {phase}: {vx.size} kicks do not form a {xs.size} x {ys.size} grid")
    ix, iy = np.searchsorted(xs, vx), np.searchsorted(ys, vy)

    def grid(values):
        g = np.zeros((ys.size, xs.size), bool)
        g[iy, ix] = np.asarray(values, bool)
        return g

    # x_u = x_u⁰ + Δv / η per axis: η and x_u⁰ from the instances themselves (a line through every kick)
    xu, lo, hi, eta = {}, {}, {}, []
    for axis, v in (("x", vx), ("y", vy)):
        u = np.asarray(out[f"xu_{axis}"], float)
        if np.ptp(v) > 0:
            slope, _ = np.polyfit(v, u, 1)
            eta.append(1.0 / slope)
        xu[axis], lo[axis], hi[axis] = u, np.median(out[f"region_lo_{axis}"]), np.median(out[f"region_hi_{axis}"])
    e = float(np.mean(eta)) if eta else float("nan")
    rect = []
    for axis, v in (("x", vx), ("y", vy)):
        xu0 = float(np.median(xu[axis] - v / e))
        rect += [e * (lo[axis] - xu0), e * (hi[axis] - xu0)]
    at_kick = None
    if "mpc_failed_time" in out:  # the failing step's time [s] is the kick's when its own QP failed
        at_kick = grid(np.asarray(out["mpc_failed"], bool) & np.isclose(np.asarray(out["mpc_failed_time"], float), time, atol=1e-6))
    return PhaseMap(float(phase), float(time), xs, ys, grid(out["survived"]), grid(out["fallen"]), grid(out["mpc_failed"]),
                    grid(out["predicted_feasible"]), tuple(float(r) for r in rect), e, at_kick)


def maps(results) -> list[PhaseMap]:
    """One PhaseMap per ``kick.phase`` of an ``mjx_kick`` sweep's results (missing instances dropped)."""
    phase = results.values("kick.phase")
    vx, vy = results.values("kick.vx"), results.values("kick.vy")
    t = results.derived["kick.time"]
    out = []
    for p in np.unique(phase):
        m = phase == p
        out.append(from_arrays(p, float(np.median(t[m])), vx[m], vy[m], {k: v[m] for k, v in results.outcome.items()}))
    return out


def boundary_points(vx: np.ndarray, vy: np.ndarray, inside: np.ndarray) -> np.ndarray:
    """Midpoints (n, 2) [m/s] between grid neighbours on either side of the set ``inside`` (ny, nx)."""
    pts = []
    for j, i in zip(*np.nonzero(inside[:, 1:] != inside[:, :-1])):
        pts.append(((vx[i] + vx[i + 1]) / 2, vy[j]))
    for j, i in zip(*np.nonzero(inside[1:, :] != inside[:-1, :])):
        pts.append((vx[i], (vy[j] + vy[j + 1]) / 2))
    return np.asarray(pts, float).reshape(-1, 2)


def _rectangle_distance(points: np.ndarray, rect) -> np.ndarray:
    """Distance of points (n, 2) to the boundary of the rectangle (x_lo, x_hi, y_lo, y_hi)."""
    x0, x1, y0, y1 = rect
    x, y = points[:, 0], points[:, 1]
    dx = np.maximum.reduce([x0 - x, np.zeros_like(x), x - x1])
    dy = np.maximum.reduce([y0 - y, np.zeros_like(y), y - y1])
    outside = np.hypot(dx, dy)
    inside = np.minimum.reduce([x - x0, x1 - x, y - y0, y1 - y])
    return np.where((dx > 0) | (dy > 0), outside, np.maximum(inside, 0.0))


def agreement(m: PhaseMap) -> dict[str, float]:
    """Scores of one phase: cells where MJX and Prop. 4 agree, the areas [(m/s)²] of the survived set, of the
    predicted set (the rectangle clipped to the grid) and of their overlap, the overlap over the union (IoU),
    and the distances [m/s] between the empirical boundary (grid midpoints) and the rectangle's: mean and max
    from the empirical one to the rectangle's, and the Hausdorff distance (both ways, the rectangle sampled
    where it lies in the grid). NaN where a set has no boundary in the grid. The disagreement split: kicks inside
    the region where the robot fell, or did not fall but a later QP failed, and the share of kicks outside it
    whose MPC failed."""
    cell = float(np.mean(np.diff(m.vx)) * np.mean(np.diff(m.vy))) if m.vx.size > 1 and m.vy.size > 1 else float("nan")
    s, p = m.survived, m.predicted
    both, either = np.sum(s & p), np.sum(s | p)
    empirical = boundary_points(m.vx, m.vy, s)
    x0, x1, y0, y1 = m.region
    gx0, gx1, gy0, gy1 = m.vx[0], m.vx[-1], m.vy[0], m.vy[-1]
    n = 200
    edges = np.concatenate([
        np.stack([np.linspace(x0, x1, n), np.full(n, y0)], 1), np.stack([np.linspace(x0, x1, n), np.full(n, y1)], 1),
        np.stack([np.full(n, x0), np.linspace(y0, y1, n)], 1), np.stack([np.full(n, x1), np.linspace(y0, y1, n)], 1)])
    edges = edges[(edges[:, 0] >= gx0) & (edges[:, 0] <= gx1) & (edges[:, 1] >= gy0) & (edges[:, 1] <= gy1)]
    if empirical.size and edges.size:
        to_rect = _rectangle_distance(empirical, m.region)
        to_empirical = np.min(np.linalg.norm(edges[:, None, :] - empirical[None, :, :], axis=-1), axis=1)
        mean, top, hausdorff = float(to_rect.mean()), float(to_rect.max()), float(max(to_rect.max(), to_empirical.max()))
    else:
        mean = top = hausdorff = float("nan")
    return {"phase": m.phase, "time": m.time, "kicks": float(s.size), "agree": float(np.mean(s == p)),
            "survived_area": float(np.sum(s) * cell), "predicted_area": float(np.sum(p) * cell),
            "overlap_area": float(both * cell), "iou": float(both / either) if either else float("nan"),
            "survived_not_predicted": float(np.mean(s & ~p)), "predicted_not_survived": float(np.mean(p & ~s)),
            "boundary_mean": mean, "boundary_max": top, "hausdorff": hausdorff,
            # why they disagree: inside the region, the robot fell, or a later QP failed (Prop. 4 is about t_k only)
            "inside_fell": float(np.sum(p & m.fallen)), "inside_mpc_failed": float(np.sum(p & ~m.fallen & m.mpc_failed)),
            # outside it, the share of kicks whose MPC failed (at once, if the region is exact for the QP)
            "outside_mpc_failed": float(np.mean(m.mpc_failed[~p])) if np.any(~p) else float("nan"),
            # of those, the share whose QP failed at the kick's own step (NaN: failure times not recorded)
            "outside_failed_at_kick": (float(np.mean(m.failed_at_kick[~p])) if m.failed_at_kick is not None and np.any(~p)
                                       else float("nan"))}


def draw(phase_maps: list[PhaseMap], title: str = ""):
    """One panel per phase: each kick coloured by outcome (survived, fell, MPC failed), Prop. 4's region as a
    black rectangle, the empirical boundary dashed; returns the matplotlib figure."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import ListedColormap
    from matplotlib.patches import Patch, Rectangle

    n = len(phase_maps)
    cols = min(n, 3)
    rows = -(-n // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 4.0 * rows + 0.6), squeeze=False)
    colours = ListedColormap(["#2e9e4f", "#d64541", "#f0a830"])  # survived, fell, MPC failed (and not fallen)
    for ax, m in zip(axes.flat, phase_maps):
        code = np.where(m.survived, 0, np.where(m.fallen, 1, 2))
        dx = (m.vx[1] - m.vx[0]) if m.vx.size > 1 else 0.1
        dy = (m.vy[1] - m.vy[0]) if m.vy.size > 1 else 0.1
        ax.imshow(code, origin="lower", cmap=colours, vmin=0, vmax=2, alpha=0.8, interpolation="nearest",
                  extent=(m.vx[0] - dx / 2, m.vx[-1] + dx / 2, m.vy[0] - dy / 2, m.vy[-1] + dy / 2), aspect="auto")
        x0, x1, y0, y1 = m.region
        ax.add_patch(Rectangle((x0, y0), x1 - x0, y1 - y0, fill=False, edgecolor="black", linewidth=2))
        if m.vx.size > 1 and m.vy.size > 1 and 0 < m.survived.sum() < m.survived.size:
            ax.contour(m.vx, m.vy, m.survived.astype(float), levels=[0.5], colors="white", linestyles="--", linewidths=1.5)
        a = agreement(m)
        ax.set_title(f"phase {m.phase:.2f} (t = {m.time:.2f} s): agree {a['agree']:.0%}, IoU {a['iou']:.2f}", fontsize=9)
        ax.set_xlabel("kick Δẋ_c [m/s]")
        ax.set_ylabel("kick Δẏ_c [m/s]")
        ax.set_xlim(m.vx[0] - dx / 2, m.vx[-1] + dx / 2)
        ax.set_ylim(m.vy[0] - dy / 2, m.vy[-1] + dy / 2)
    for ax in list(axes.flat)[n:]:
        ax.axis("off")
    handles = [Patch(color="#2e9e4f", label="MJX survived"), Patch(color="#d64541", label="MJX fell"),
               Patch(color="#f0a830", label="MPC failed, did not fall"),
               Patch(facecolor="none", edgecolor="black", label="Prop. 4 region (LIP at the kick)")]
    fig.legend(handles=handles, loc="lower center", ncol=4, fontsize=8, frameon=False)
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout(rect=(0, 0.05, 1, 0.97))
    return fig


def table(phase_maps: list[PhaseMap]) -> str:
    """The agreement of every phase as a Markdown table."""
    head = ("| phase | t [s] | kicks | agree | IoU | survived area | predicted area | overlap [(m/s)²] | "
            "survived, not predicted | predicted, not survived (fell / later QP failed) | boundary mean / max / "
            "Hausdorff [m/s] | outside: MPC failed (at the kick) |")
    lines = [head, "|" + "---|" * 12]
    for m in phase_maps:
        a = agreement(m)
        lines.append(f"| {a['phase']:.2f} | {a['time']:.2f} | {int(a['kicks'])} | {a['agree']:.1%} | {a['iou']:.2f} | "
                     f"{a['survived_area']:.3f} | {a['predicted_area']:.3f} | {a['overlap_area']:.3f} | "
                     f"{a['survived_not_predicted']:.1%} | {a['predicted_not_survived']:.1%} "
                     f"({int(a['inside_fell'])} / {int(a['inside_mpc_failed'])}) | "
                     f"{a['boundary_mean']:.3f} / {a['boundary_max']:.3f} / {a['hausdorff']:.3f} | {a['outside_mpc_failed']:.1%} "
                     f"({a['outside_failed_at_kick']:.1%}) |")
    return "\n".join(lines)
