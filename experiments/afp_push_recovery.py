"""Reactive stepping (Ch. 6): the largest impulsive push that fixed-footstep IS-MPC and automatic footstep placement survive.

Config: configs/afp_push_recovery.toml (nao with a fixed gait timing, 0.3 s single + 0.2 s double
support, walking at 0.06 m/s; β 1e4, three moving footsteps). A push is an instantaneous change
Δv of the CoM velocity along a world-frame direction, at ``disturbance.push_time`` plus a gait
phase (a fraction of the step: the start and the middle of single support, the start and the
middle of double support). An instance survives when the whole run stays feasible (no failed
QP). For every (direction, phase, scheme) the largest survivable Δv is found by bisection on
[0, --max-push]; each bisection step runs all instances at once (vmap; the scheme is static, so
one vmapped closed loop per scheme inside the same jitted call).

Outcome checked (exit 1 otherwise): both schemes walk without a push; every boundary is bracketed
(the largest push tried fails); AFP survives a strictly larger push (by more than twice the
bisection resolution) in most instances, at least 3/4 of the (direction, phase) pairs and more
than half of the directions at every phase; and nowhere does it survive less than fixed footsteps
beyond the resolution. Why these: the AFP QP contains the fixed scheme's QP (the candidates satisfy
the kinematic constraint (5.3) and are one feasible choice of the footstep variables), so AFP
should never do worse; where the push can be absorbed by moving the next footsteps inside the
kinematic box, the feasibility region (Prop. 4) grows with them and AFP does strictly better.
The kinematic box bounds that gain, so equality is possible only where moving the footsteps does
not help.

Writes results/afp_push_recovery/{config.toml, afp_push_recovery.npz, afp_push_recovery.png,
afp_push_recovery.md}.

Run: ``python experiments/afp_push_recovery.py [--directions 12] [--iterations 8] [--dtype float64] [--out results]``.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _common  # noqa: E402

NAME = "afp_push_recovery"
PHASES = {"SS start": 0.0, "SS middle": 0.3, "DS start": 0.6, "DS middle": 0.8}  # fractions of the step duration
SCHEMES = ("fixed", "afp")


def _args(argv):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--directions", type=int, default=12, help="push directions, evenly spaced (default 12)")
    parser.add_argument("--iterations", type=int, default=8, help="bisection steps (default 8)")
    parser.add_argument("--max-push", type=float, default=0.6, help="upper end of the bisection [m/s] (default 0.6)")
    parser.add_argument("--phases", type=int, default=len(PHASES), help=f"use the first N gait phases (default {len(PHASES)})")
    parser.add_argument("--dtype", choices=("float32", "float64"), default="float64")
    parser.add_argument("--out", type=Path, default=_common.ROOT / "results")
    args = parser.parse_args(argv)
    if args.dtype == "float64":
        import jax

        jax.config.update("jax_enable_x64", True)
    return args


def survival_check(cfgs):
    """A jitted f(times (n,), angles (n,), Δv (schemes, n)) -> (schemes, n) bool: the whole run stayed feasible.

    Scheme s runs config ``cfgs[s]`` on row s of Δv; all instances of all schemes in one call.
    """
    import jax
    import jax.numpy as jnp

    from ismpc_jax import disturbances, ismpc

    def survives(cfg, t, angle, dv):
        scenario = disturbances.Scenario(disturbances.Push(t, angle, dv), seen="none")
        return ismpc.simulate(cfg, scenario).final.failed_step < 0

    batched = jax.vmap(survives, in_axes=(None, 0, 0, 0))
    return jax.jit(lambda times, angles, dv: jnp.stack([batched(c, times, angles, dv[s]) for s, c in enumerate(cfgs)]))


def bisect(check, times, angles, schemes: int, upper: float, iterations: int, log=print):
    """(lo, hi) (schemes, n): lo survived (or is 0), hi failed (or is ``upper``), hi − lo = upper / 2^iterations."""
    import numpy as np

    lo = np.zeros((schemes, len(times)))
    hi = np.full((schemes, len(times)), upper)
    for i in range(iterations):
        start = time.perf_counter()
        mid = (lo + hi) / 2
        ok = np.asarray(check(times, angles, mid))
        lo, hi = np.where(ok, mid, lo), np.where(ok, hi, mid)
        log(f"  bisection {i + 1}/{iterations}: {ok.mean() * 100:.0f} % survived, {time.perf_counter() - start:.1f} s")
    return lo, hi


def table(angles, phases, lo, resolution: float) -> str:
    """Markdown: largest survivable Δv [m/s] per direction (rows) and phase × scheme (columns)."""
    head = "| direction [deg] | " + " | ".join(f"{p}: fixed | {p}: AFP" for p in phases) + " |"
    rule = "|" + "---|" * (1 + 2 * len(phases))
    rows = [head, rule]
    for d, angle in enumerate(angles):
        cells = []
        for p in range(len(phases)):
            cells += [f"{lo[0, p, d]:.3f}", f"{lo[1, p, d]:.3f}"]
        rows.append(f"| {angle:.0f} | " + " | ".join(cells) + " |")
    rows.append("")
    rows.append(f"Largest Δv [m/s] that the whole run survives; bisection resolution {resolution:.4f} m/s "
                "(the true boundary lies within one resolution above each entry).")
    return "\n".join(rows)


def main(argv=None) -> None:
    args = _args(argv)
    import jax
    import numpy as np

    from ismpc_jax import config, ismpc, plots

    start = time.perf_counter()
    out = _common.results_dir(args.out, NAME)
    afp = _common.load(NAME)
    fixed = config.override(afp, {"footstep_placement.automatic": False})
    for c in (afp, fixed):
        ismpc.validate(c)
    _common.write_config(out / "config.toml", afp)
    phases = dict(list(PHASES.items())[: args.phases])
    step = float(afp.gait.step_duration)
    t0 = float(afp.disturbance.push_time)
    directions = np.arange(args.directions) * 2 * np.pi / args.directions
    # instance (phase p, direction d) at index p·D + d
    times = np.repeat([t0 + f * step for f in phases.values()], len(directions))
    angles = np.tile(directions, len(phases))
    if times.max() > float(afp.simulation.duration) - 1.0:
        raise SystemExit(f"simulation.duration = {afp.simulation.duration}: leave at least 1 s after the last push")
    check = survival_check([fixed, afp])
    failures = []
    unpushed = np.asarray(check(times, angles, np.zeros((len(SCHEMES), len(times)))))  # same shapes: one compilation
    for name, ok in zip(SCHEMES, unpushed):
        if not ok.all():
            failures.append(f"{name} fails without a push")
    compiled = time.perf_counter()
    print(f"{len(times)} instances per scheme; compiled and checked the unpushed walk in {compiled - start:.0f} s")
    lo, hi = bisect(check, times, angles, len(SCHEMES), args.max_push, args.iterations)
    resolution = args.max_push / 2**args.iterations
    shape = (len(SCHEMES), len(phases), len(directions))
    lo, hi = lo.reshape(shape), hi.reshape(shape)
    if np.any(lo >= args.max_push - 1.5 * resolution):
        failures.append(f"some boundary is not bracketed: every push up to --max-push {args.max_push} survived")
    gain = lo[1] - lo[0]  # (phases, directions)
    better = gain > 2 * resolution
    worse = gain < -resolution
    share = better.mean()
    per_phase = better.mean(axis=1)
    if share < 0.75:
        failures.append(f"AFP survives strictly larger pushes in only {share * 100:.0f} % of the instances (< 75 %)")
    for name, s in zip(phases, per_phase):
        if s <= 0.5:
            failures.append(f"{name}: AFP better in only {s * 100:.0f} % of the directions (not most)")
    if worse.any():
        p, d = np.argwhere(worse)[0]
        failures.append(f"AFP survives less than fixed footsteps at {np.degrees(directions[d]):.0f} deg, "
                        f"{list(phases)[p]}: {lo[1, p, d]:.3f} < {lo[0, p, d]:.3f} m/s")

    md = table(np.degrees(directions), list(phases), lo, resolution)
    (out / f"{NAME}.md").write_text(f"# {__doc__.splitlines()[0]}\n\n{md}\n")
    np.savez(out / f"{NAME}.npz", largest_survivable=lo, smallest_failing=hi, directions=directions,
             phase_fractions=np.array(list(phases.values())), phase_names=np.array(list(phases)),
             schemes=np.array(SCHEMES), push_times=times.reshape(shape[1:]), resolution=resolution)
    fig, axes = plots.new_figure(1, len(phases), size=(4.2 * len(phases), 4.4), subplot_kw={"projection": "polar"})
    closed = np.append(directions, directions[:1])
    for p, (ax, name) in enumerate(zip(axes.ravel(), phases)):
        for s, (scheme, color) in enumerate(zip(("fixed footsteps", "automatic placement"), ("tab:red", "tab:blue"))):
            r = np.append(lo[s, p], lo[s, p, :1])
            ax.plot(closed, r, color=color, marker="o", markersize=3, label=scheme)
            ax.fill(closed, r, color=color, alpha=0.12)
        ax.set_title(f"{name} (t = {times[p * len(directions)]:.2f} s)", fontsize=10)
        ax.set_rlabel_position(100)
    axes.ravel()[0].legend(loc="lower left", bbox_to_anchor=(-0.15, -0.2), fontsize=8)
    fig.suptitle("Largest survivable push Δv [m/s] by direction (0°: forward, 90°: left)")
    plots.save(fig, out / f"{NAME}.png")
    summary = (f"{md}\n\nAFP larger by > {2 * resolution:.4f} m/s in {share * 100:.0f} % of the instances "
               f"(per phase: {', '.join(f'{n} {s * 100:.0f} %' for n, s in zip(phases, per_phase))}); "
               f"mean largest push fixed {lo[0].mean():.3f} / AFP {lo[1].mean():.3f} m/s; "
               f"{time.perf_counter() - start:.0f} s on {jax.devices()[0].platform}")
    _common.finish(not failures, summary, failures)


if __name__ == "__main__":
    main()
