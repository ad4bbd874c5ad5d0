"""Statistical check of Proposition 7 / Corollary 1 (Sect. 7.4): recursive feasibility on draws of the class (7.1)/(7.2).

Config: configs/nao_robust_prop7.toml (nao-robust with the QP re-solved every δ = 0.05 s, as the
proof steps from t_k to t_{k+1}; pre-assigned footsteps, anticipative tail; the controller knows
the mid-range w_m^k; 3 s of walking = 60 QPs per draw; solver float64, max_iter 1000).
Each draw is ``disturbances.bounded`` from its own PRNG key (seed 0 split N ways): Δw =
Δ_max(0.8 b + 0.2 ξ_j) with a per-draw offset b ~ U[−1, 1]² (what makes nominal IS-MPC drift),
and a mid-range that is constant (Corollary 1) or a random walk with steps ≤ Δ_max (7.2).

Cases (rows):
  A  constant w_m, Δ_max 0.10: (7.21) r = 0.0212 ≤ d/(2T_c) = 0.025 — a linear R, Prop. 7's hypotheses hold;
  B  constant w_m, Δ_max 0.14 (the slope case): (7.21) r = 0.0297 > 0.025 — R saturates at d/2 (margin 0) or d/2 − 5 mm;
  C  random-walk w_m, Δ_max 0.08 (the push case): (7.11) r = 0.071 > 0.025 — saturated likewise.
For each: the share of draws that fail with r = 0; failures with the printed bound and with the
bound for the discrete QP (``robust.min_discrete_restriction_slope``), with the one-sided 95 %
Clopper–Pearson upper bound (``ismpc_jax.stats``), over all draws and over the draws that fail at
r = 0 (the informative ones: a draw that survives without restriction says nothing about r); and the smallest r that keeps every draw
feasible: each failing draw's critical slope by a vmapped bisection (``restriction_search.slope_bisection``,
the code ``ismpc verify prop7`` runs), their maximum, then every draw re-run at that r to confirm.
Outcome checked (exit 1 otherwise): in case A, which is inside the proposition's hypotheses,
no draw fails with the analytic r, and with r = 0 at least 5 % fail.

Writes results/prop7_check/{config.toml, config_<case>.toml, prop7_check.npz, prop7_check.png, prop7_check.md}.
Run: ``python experiments/prop7_check.py [--draws 1000] [--duration 3.0] [--out results]``.

Side by side (``--certify EPS``): for the three cases (A linear; B and C saturated at d/2), the
analytic bound, the empirical minimum (bisection on the tuner's --train-draws training draws), and
the chance-constrained tuned r certified at failure probability EPS (``ismpc_jax.tune``: CVaR at EPS/2
on the training draws, Clopper–Pearson rounds of --certify-draws fresh draws, Bonferroni over 3), each
measured on one common set of --test-draws fresh draws (key indices from 2^31 on, disjoint from the
tuner's training and certification indices by construction). Writes
results/prop7_check/{side_by_side.md, side_by_side.json, config_side_<case>.toml}; exit 0 (a table, no
outcome to check beyond the certificates it reports). Run:
``python experiments/prop7_check.py --certify 0.01 [--train-draws 1000] [--steps 30] [--certify-draws 2000]
[--test-draws 10000] [--chunk 1000]``.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import fig7_common as common  # noqa: E402

NAME = "prop7_check"
CASES = {  # name: (mid-range, Δ_max, [(restriction, margin)])
    "A": ("constant", 0.10, [("linear", 0.0)]),
    "B": ("constant", 0.14, [("saturated", 0.0), ("saturated", 0.005)]),
    "C": ("walk", 0.08, [("saturated", 0.0), ("saturated", 0.005)]),
}
BISECTIONS = 7
TOP = 1.5  # bisection on [0, TOP × the larger of the printed and the discrete-QP bound]
BUCKET = 64  # the bisected subset is padded to a multiple of this (fewer compiled shapes)


def _runner():
    """jit(vmap) of ``restriction_search.slope_bisection`` over draws (PRNG keys); cfg, probes, top and iterations shared."""
    import jax

    from ismpc_jax import disturbances, restriction_search

    def one(cfg, key, probes, top, iterations):
        return restriction_search.slope_bisection(cfg, disturbances.from_config(cfg, key), probes, top, iterations)

    return jax.jit(jax.vmap(one, in_axes=(None, 0, None, None, None)))


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--draws", type=int, default=1000)
    parser.add_argument("--duration", type=float, default=None, help="walking time per draw [s] (default: the config's 3 s)")
    parser.add_argument("--out", type=Path, default=common.ROOT / "results")
    parser.add_argument("--certify", type=float, default=None, metavar="EPS",
                        help="side by side: analytic, empirical and certified tuned r at failure probability EPS")
    parser.add_argument("--confidence", type=float, default=0.95, help="of the certificate (--certify)")
    parser.add_argument("--train-draws", type=int, default=1000, help="the tuner's training draws (--certify)")
    parser.add_argument("--steps", type=int, default=30, help="Adam steps (--certify)")
    parser.add_argument("--certify-draws", type=int, default=2000, help="draws per certification round (--certify)")
    parser.add_argument("--test-draws", type=int, default=10000, help="the common fresh draws (--certify)")
    parser.add_argument("--chunk", type=int, default=1000, help="draws per evaluation (--certify)")
    args = parser.parse_args(argv)
    import jax

    jax.config.update("jax_enable_x64", True)
    if args.certify is not None:
        return side_by_side(args)
    import jax.numpy as jnp
    import numpy as np

    from ismpc_jax import config, lip, robust, stats, verify
    from ismpc_jax.qp import Status

    start = time.perf_counter()
    out = common.results_dir(args.out, NAME)
    changes = {"solver.max_iter": 1000, "robust.slope_rule": "given"}
    if args.duration is not None:
        changes["simulation.duration"] = args.duration
    base = common.load("nao_robust_prop7", changes)
    common.write_config(out / "config.toml", base)
    m = base.mpc
    eta = float(lip.eta(base.robot.com_height, base.robot.gravity))
    delta, T_c = m.sampling_time, m.control_horizon
    half = base.robot.zmp_box_x / 2
    n = args.draws
    keys = jax.random.split(jax.random.PRNGKey(0), n)
    run = _runner()
    rows, store, failures = [], {}, []

    def probe(cfg, sel, slopes):
        """Failures (len(sel), len(slopes)) and statuses of the draws ``sel`` at the given slopes."""
        res = run(cfg, keys[sel], jnp.asarray(slopes, float), 0.0, 0)
        return np.asarray(res["failed"]), np.asarray(res["status"])

    for case, (midrange, dmax, variants) in CASES.items():
        for kind, margin in variants:
            label = f"{case}_{kind}_{margin * 1e3:g}mm"
            raw = config.override(base, {
                "disturbance.random": midrange, "disturbance.random_range": dmax, "robust.disturbance_range": dmax,
                "robust.restriction": kind, "robust.restriction_margin": margin})
            common.write_config(out / f"config_{label}.toml", raw)
            cfg = config.cast(raw)
            bounds = {k: float(v) for k, v in verify.prop7_bounds(cfg, jnp.asarray(eta)).items()}
            printed, discrete = bounds["analytic"], bounds["discrete"]
            top = TOP * max(printed, discrete if math.isfinite(discrete) else printed)
            t0 = time.perf_counter()
            every = np.arange(n)
            slopes = [0.0, printed, discrete if math.isfinite(discrete) else printed, top]
            f, s = probe(cfg, every, slopes)
            f0, f1, f2, f_top = f.T
            s0, s1 = s[:, 0], s[:, 1]
            # per-draw bisection of the critical slope, only for the draws that fail at r = 0 and not at the top
            active = np.flatnonzero(f0 & ~f_top)
            hi, lo = np.zeros(n), np.zeros(n)
            if active.size:
                padded = np.resize(active, -(-active.size // BUCKET) * BUCKET)
                res = run(cfg, keys[padded], jnp.zeros(0), top, BISECTIONS)
                hi[active] = np.asarray(res["high"])[: active.size]
                lo[active] = np.asarray(res["low"])[: active.size]
            hi[f_top] = np.inf
            empirical = float(hi[~f_top].max()) if (~f_top).any() else 0.0
            # the draws' slopes are crossings; confirm the largest keeps every draw feasible (feasibility need not
            # be monotone in r, above all for a saturated R)
            f_emp, _ = probe(cfg, every, [empirical])
            f_emp = f_emp[:, 0]
            resolution = top / 2**BISECTIONS
            rows.append(dict(case=case, midrange=midrange, dmax=dmax, kind=kind, margin=margin, printed=printed,
                             discrete=discrete, linear_max=bounds["linear_max"], hypotheses=bool(bounds["linear"]),
                             fail0=stats.rate(f0), fail1=stats.rate(f1, side="upper"),
                             # the informative draws: one that survives without restriction says nothing about r
                             fail1_informative=stats.rate(f1[f0], side="upper"),
                             fail2=(stats.rate(f2, side="upper") if math.isfinite(discrete) else None),
                             empirical=empirical, resolution=resolution, top=top, fail_top=int(f_top.sum()),
                             fail_emp=int(f_emp.sum()), why1=_why(f1, s1, Status), why0=_why(f0, s0, Status),
                             seconds=time.perf_counter() - t0))
            store[label] = {"fail_r0": f0, "fail_printed": f1, "fail_discrete": f2, "fail_top": f_top,
                            "fail_empirical": f_emp, "critical_slope": hi, "critical_slope_lower": lo,
                            "status_r0": s0, "status_printed": s1, "printed": printed, "discrete": discrete,
                            "empirical": empirical, "top": top}
            r = rows[-1]
            print(f"  {label}: r = 0 fails {r['fail0'].k}/{n}, printed {printed:.4f} fails {r['fail1'].k}, "
                  f"empirical {empirical:.4f} ({r['seconds']:.0f} s)", flush=True)
    common.savez(out / f"{NAME}.npz", store)
    _plot(out / f"{NAME}.png", rows, store)
    table = _table(rows, n)
    a = rows[0]
    if not a["hypotheses"]:
        failures.append(f"case A: the analytic r {a['printed']:.4f} leaves Prop. 7's hypotheses (7.7)")
    if a["fail1"].k != 0:
        failures.append(f"case A: {a['fail1'].k} draws fail with the analytic r")
    if a["fail0"].k < 0.05 * n:
        failures.append(f"case A: only {a['fail0'].k} draws fail with r = 0")
    if a["empirical"] > a["printed"]:
        failures.append(f"case A: the empirical minimal r {a['empirical']:.4f} exceeds the bound {a['printed']:.4f}")
    wall = time.perf_counter() - start
    steps = int(round(base.simulation.duration / delta))
    head = (f"{NAME}: {n} draws per case, {base.simulation.duration:g} s each ({steps} "
            f"QPs re-solved every δ = {delta:g} s), T_c {T_c:g} s, T_p {m.preview_horizon:g} s, d {2 * half:g} m, "
            f"η {eta:.3f}/s; (7.7) r ≤ {float(robust.max_restriction_slope(2 * half, T_c)):.4f} m/s; "
            f"𝒯_max = {float(verify.prop7_bounds(config.cast(base), jnp.asarray(eta))['tail']):.2e} m")
    details = [f"  {r['case']} {r['kind']} {r['margin'] * 1e3:g} mm: failure statuses at r = 0: {r['why0']}; at the printed "
               f"bound: {r['why1']}; at the empirical minimal r: {r['fail_emp']} failures ({r['seconds']:.0f} s)"
               for r in rows]
    (out / f"{NAME}.md").write_text(f"{head}\n\n{table}\n" + "\n".join(details) +
                                    f"\n\nWall time {wall:.0f} s on {jax.devices()[0].device_kind} "
                                    f"({jax.devices()[0].platform}).\n")
    summary = "\n".join([head, table] + details + [f"  wrote {out}; total {wall:.0f} s"])
    common.finish(not failures, summary, failures)


SIDE_CASES = {"A": ("constant", 0.10, "linear"), "B": ("constant", 0.14, "saturated"), "C": ("walk", 0.08, "saturated")}
TEST_START = 2**31  # first key index of the common fresh draws: above every training and certification index


def side_by_side(args) -> None:
    """The analytic, the empirical and the certified tuned r of cases A, B, C on one common set of fresh draws."""
    import numpy as np

    from ismpc_jax import config, stats, tune

    start = time.perf_counter()
    out = common.results_dir(args.out, NAME)
    changes = {"solver.max_iter": 1000, "robust.slope_rule": "given", "solver.eps_abs": 1e-6, "solver.eps_rel": 1e-6}
    if args.duration is not None:
        changes["simulation.duration"] = args.duration
    base = common.load("nao_robust_prop7", changes)
    rows = []
    for case, (midrange, dmax, kind) in SIDE_CASES.items():
        raw = config.override(base, {"disturbance.random": midrange, "disturbance.random_range": dmax,
                                     "robust.disturbance_range": dmax, "robust.restriction": kind,
                                     "robust.restriction_margin": 0.0})
        common.write_config(out / f"config_side_{case}.toml", raw)
        spec = tune.TuneSpec(base=raw, base_source=f"prop7_check case {case}", seed=1, batch=args.train_draws,
                             steps=args.steps, learning_rate=1.5e-3, initial=(0.0,), bisection_iterations=BISECTIONS + 3,
                             target_failure=args.certify, confidence=args.confidence, certify_draws=args.certify_draws,
                             certify_rounds=3, chunk=min(args.chunk, args.train_draws),
                             certify_chunk=min(args.chunk, args.certify_draws))
        tune.check_spec(spec)
        cfg = config.cast(raw)
        t0 = time.perf_counter()
        bounds = tune.analytic_bounds(cfg)
        keys = tune.training_keys(spec)
        top = TOP * max(bounds["analytic"], bounds["discrete"] if math.isfinite(bounds["discrete"]) else 0.0)
        per_draw = tune.empirical_min_slope(cfg, keys, top, spec.bisection_iterations)
        empirical = float(np.max(per_draw))  # inf when a draw fails at every r ≤ top
        hist = tune.tune(spec)
        best = int(np.argmin(hist["loss"]))
        cert = tune.certify_spec(spec, hist["theta"][best])
        test = tune.indexed_keys(spec.seed, TEST_START, args.test_draws)
        failure = tune.lip_failure(spec, cfg)
        measured = {}
        for name, r in (("analytic", bounds["analytic"]), ("empirical", empirical), ("certified", cert.rounds[-1].r)):
            if not math.isfinite(r):
                measured[name] = None
                continue
            k = int(tune.count_failures(failure, np.asarray([r]), test, spec.certify_chunk).sum())
            measured[name] = {"r": r, "rate": stats.rate(k, args.test_draws).as_dict()}
        rows.append({"case": case, "midrange": midrange, "delta_max": dmax, "restriction": kind,
                     "rule": bounds["rule"], "tuned_r": float(hist["theta"][best][0]), "empirical_top": top,
                     "empirical_draws_failing_at_top": int(np.sum(~np.isfinite(per_draw))),
                     "certificate": cert.as_dict(), "measured": measured, "seconds": time.perf_counter() - t0})
        print(f"  {case}: analytic {bounds['analytic']:.4f}, empirical {empirical:.4f}, tuned "
              f"{rows[-1]['tuned_r']:.4f}, {cert.verdict} {cert.rounds[-1].r:.4f} ({rows[-1]['seconds']:.0f} s)",
              flush=True)
        text = _side_write(out, rows, args, base, start)  # after each case: a time cap keeps the cases done
    print(text)


def _side_write(out, rows, args, base, start) -> str:
    import json

    import jax

    device = jax.devices()[0]
    meta = {"eps": args.certify, "confidence": args.confidence, "train_draws": args.train_draws, "steps": args.steps,
            "certify_draws": args.certify_draws, "test_draws": args.test_draws, "test_key_indices":
            [TEST_START, TEST_START + args.test_draws], "seed": 1, "duration": float(base.simulation.duration),
            "device": f"{device.device_kind} ({device.platform})", "wall_s": time.perf_counter() - start}
    (out / "side_by_side.json").write_text(json.dumps({"meta": meta, "rows": rows}, indent=2) + "\n")
    text = _side_table(rows, meta)
    (out / "side_by_side.md").write_text(text)
    return text


def _side_table(rows, meta) -> str:
    def cell(m):
        if m is None:
            return "— | — (a training draw fails at every r ≤ the bisection's top)"
        r = m["rate"]
        return f"{m['r']:.4f} | {r['k']}/{r['n']} = {r['rate']:.4f} [{r['lower']:.4f}, {r['upper']:.4f}]"

    head = (f"Side by side (`python experiments/prop7_check.py --certify {meta['eps']:g} --train-draws "
            f"{meta['train_draws']} --steps {meta['steps']} --certify-draws {meta['certify_draws']} --test-draws "
            f"{meta['test_draws']}`; {meta['duration']:g} s walks, float64, {meta['device']}, {meta['wall_s']:.0f} s). "
            f"Empirical minimum: bisection on the tuner's {meta['train_draws']} training draws. Certified: CVaR at "
            f"ε/2 on the same draws, then Clopper–Pearson rounds at confidence {meta['confidence']:g} (Bonferroni over 3 "
            f"rounds, r ← max(1.25 r, r_max/10) between rounds). Every r measured on the same {meta['test_draws']} fresh "
            f"draws (key indices {meta['test_key_indices'][0]}…, disjoint from the tuner's); two-sided 95 % "
            f"Clopper–Pearson intervals.\n\n")
    lines = ["| case | mid-range, Δ_max [m/s²] | R, bound | analytic r [m/s] | its failures (95 % CI) | empirical min r | "
             "its failures | certified r | its failures | rounds (failures/draws, upper bound) | verdict |",
             "|" + "---|" * 11]
    for row in rows:
        c = row["certificate"]
        rounds = "; ".join(f"r {q['r']:.4f}: {q['failures']}/{q['draws']}, U {q['upper']:.4f}" for q in c["rounds"])
        lines.append(f"| {row['case']} | {row['midrange']}, {row['delta_max']:g} | {row['restriction']} {row['rule']} | "
                     f"{cell(row['measured']['analytic'])} | {cell(row['measured']['empirical'])} | "
                     f"{cell(row['measured']['certified'])} | {rounds} | {c['verdict']} (ε = {c['target_failure']:g}) |")
    return head + "\n".join(lines) + "\n"


def _why(f, s, Status) -> str:
    import numpy as np

    return ", ".join(f"{Status(int(v)).name} {int(((s == v) & f).sum())}" for v in np.unique(s[f])) or "-"


def _informative(rate) -> str:
    return "- (none fails at r = 0)" if rate.n == 0 else f"{rate.k}/{rate.n} (≤ {rate.upper:.4f})"


def _table(rows, n) -> str:
    lines = ["| case | mid-range | Δ_max [m/s²] | R | bound | r printed [m/s] | fail | one-sided 95 % upper | "
             "fail among the draws failing at r = 0 (95 % upper) | "
             "r discrete QP | fail | 95 % upper | fail with r = 0 | smallest r keeping all feasible | fail there |",
             "|" + "---|" * 15]
    for r in rows:
        bound = "(7.21)" if r["midrange"] == "constant" else "(7.11)"
        R = (f"linear (r ≤ {r['linear_max']:.3f}, (7.7))" if r["kind"] == "linear"
             else f"saturated at d/2 − {r['margin'] * 1e3:g} mm")
        if r["fail2"] is None:
            disc, f2, cp2 = "none", "-", "-"
        else:
            disc, f2, cp2 = f"{r['discrete']:.4f}", f"{r['fail2'].k}/{n}", f"{r['fail2'].upper:.4f}"
        emp = (f"{r['empirical']:.4f} (bisection step {r['resolution']:.4f})" if r["fail_top"] == 0
               else f"> {r['top']:.3f} ({r['fail_top']} draws fail at r = {r['top']:.3f})")
        lines.append(f"| {r['case']} | {r['midrange']} | {r['dmax']:g} | {R} | {bound} | {r['printed']:.4f} | "
                     f"{r['fail1'].k}/{n} | {r['fail1'].upper:.4f} | {_informative(r['fail1_informative'])} | "
                     f"{disc} | {f2} | {cp2} | "
                     f"{r['fail0'].k}/{n} ({100 * r['fail0'].value:.1f} %, 95 % CI [{r['fail0'].lower:.3f}, "
                     f"{r['fail0'].upper:.3f}]) | {emp} | {r['fail_emp']}/{n} |")
    return "\n".join(lines)


def _plot(path, rows, store):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    fig, axes = plt.subplots(1, len(rows), figsize=(3.4 * len(rows), 3.0), squeeze=False)
    for ax, r in zip(axes[0], rows):
        label = f"{r['case']}_{r['kind']}_{r['margin'] * 1e3:g}mm"
        crit = store[label]["critical_slope"]
        crit = crit[np.isfinite(crit)]
        ax.hist(crit[crit > 0], bins=30, color="0.5")
        ax.axvline(r["printed"], color="r", label="printed bound")
        if np.isfinite(r["discrete"]):
            ax.axvline(r["discrete"], color="b", ls="--", label="discrete QP")
        ax.axvline(r["empirical"], color="k", ls=":", label="empirical min")
        ax.set_title(f"{r['case']}: {r['midrange']} w_m, Δ {r['dmax']:g}, {r['kind']} {r['margin'] * 1e3:g} mm", fontsize=8)
        ax.set_xlabel("critical slope of a draw [m/s]")
        ax.legend(fontsize=7)
    axes[0, 0].set_ylabel("draws (those failing at r = 0)")
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)


if __name__ == "__main__":
    main()
