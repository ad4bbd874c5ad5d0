"""``ismpc tune``'s run: tune, the references, the certificate (with a target failure), and the files under DIR."""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from ismpc_jax import config
from ismpc_jax.tune.certification import Certificate, certify_spec
from ismpc_jax.tune.loss import slope_index
from ismpc_jax.tune.optimize import training_keys, tune
from ismpc_jax.tune.references import analytic_bounds, empirical_min_slope
from ismpc_jax.tune.spec import TuneSpec

__all__ = ["run", "write_results", "result_record", "table", "figure"]


def run(spec: TuneSpec, out: str | Path, progress=None, certify_progress=None, failure=None) -> dict[str, Any]:
    """Tune, compute the references on the same batch, certify (with a target failure), write everything under ``out``.

    ``failure``: the certification's failure function (default: the LIP closed loop, ``certification.lip_failure``).
    Returns the summary (summary.json); with a target failure also DIR/result.json (``result_record``).
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "config.toml").write_text(config.to_toml(spec.base))
    (out / "tune.toml").write_text(spec.to_toml())
    t0 = time.perf_counter()
    history = tune(spec, progress)
    t_tune = time.perf_counter() - t0
    cfg = config.cast(spec.base)
    bounds = analytic_bounds(cfg)
    keys = training_keys(spec)
    upper = 2 * max(bounds["max"], bounds["analytic"])
    t0 = time.perf_counter()
    if spec.bisection_iterations:
        per_draw = empirical_min_slope(cfg, keys, upper, spec.bisection_iterations)
    else:  # no reference asked for (at scale, B · iterations hard closed loops)
        per_draw = np.full(spec.batch, np.nan)
    t_bisect = time.perf_counter() - t0
    empirical = float(np.max(per_draw)) if spec.bisection_iterations else None
    i = slope_index(spec)
    best = int(np.argmin(history["loss"]))
    summary = {
        "tuned_r": float(history["theta"][best][i]), "best_step": best,
        "last_r": float(history["theta"][-1][i]),
        "initial_r": float(history["theta"][0][i]),
        "analytic_r": bounds["analytic"], "analytic_rule": bounds["rule"], "discrete_r": bounds["discrete"],
        "max_linear_r": bounds["max"],
        "empirical_r": empirical, "empirical_resolution": upper / 2**spec.bisection_iterations,
        "draws_feasible_at_zero": int(np.sum(per_draw == 0)), "batch": spec.batch, "seed": spec.seed,
        "steps": spec.steps, "initial_loss": float(history["loss"][0]), "tuned_loss": float(history["loss"][best]),
        "tuned_violating_draws": int(history["violating_draws"][best]),
        "tune_seconds": t_tune, "bisection_seconds": t_bisect,
        "params": list(spec.params), "tuned_theta": [float(v) for v in history["theta"][best]],
    }
    certificate = None
    if spec.chance:
        allowed = int(np.floor(spec.training_level * spec.batch + 1e-9))
        # the smallest r at which at most ⌊ε'B⌋ training draws fail: the (⌊ε'B⌋ + 1)-th largest critical slope
        summary["empirical_quantile_r"] = (float(np.sort(per_draw)[::-1][min(allowed, spec.batch - 1)])
                                           if empirical is not None else None)
        summary["training_level"] = spec.training_level
        t0 = time.perf_counter()
        certificate = certify_spec(spec, history["theta"][best], failure, certify_progress)
        summary["certify_seconds"] = time.perf_counter() - t0
        summary.update(verdict=certificate.verdict, certified_r=certificate.rounds[-1].r,
                       certified_theta=list(certificate.theta), upper_bound=certificate.rounds[-1].upper,
                       rounds=len(certificate.rounds), target_failure=spec.target_failure, confidence=spec.confidence)
        (out / "result.json").write_text(json.dumps(result_record(spec, summary, certificate), indent=2) + "\n")
    write_results(out, spec, history, per_draw, summary, certificate)
    return summary


def result_record(spec: TuneSpec, summary: Mapping[str, Any], certificate: Certificate) -> dict[str, Any]:
    """DIR/result.json: tuned θ, training and certification draws (key index ranges), failures per round, bound, verdict."""
    import jax

    device = jax.devices()[0]
    return {
        "verdict": certificate.verdict,
        "params": list(spec.params),
        "tuned": {"theta": summary["tuned_theta"], "r": summary["tuned_r"], "step": summary["best_step"]},
        "certified": {"theta": list(certificate.theta), "r": certificate.rounds[-1].r},
        "target_failure": spec.target_failure, "confidence": spec.confidence,
        "upper_bound": certificate.rounds[-1].upper,
        "training": {"draws": spec.batch, "seed": spec.seed, "key_indices": [0, spec.batch],
                     "keys": "fold_in(PRNGKey(seed), index)", "cvar_level": spec.training_level,
                     "steps": spec.steps, "seconds": summary["tune_seconds"]},
        "certification": certificate.as_dict() | {"seconds": summary["certify_seconds"]},
        "references": {k: summary[k] for k in ("analytic_r", "analytic_rule", "discrete_r", "max_linear_r",
                                                "empirical_r", "empirical_quantile_r", "empirical_resolution")},
        "device": f"{device.device_kind} ({device.platform})",
    }


def write_results(out: Path, spec: TuneSpec, history: Mapping[str, np.ndarray], per_draw: np.ndarray,
                  summary: Mapping[str, Any], certificate: Certificate | None = None) -> None:
    """history.npz, summary.json, tune.md (table) and tune.png (loss, r, and the certification rounds) under ``out``."""
    out = Path(out)
    np.savez(out / "history.npz", **history, params=np.asarray(spec.params), empirical_per_draw=per_draw,
             seed=spec.seed)
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    (out / "tune.md").write_text(table(summary, certificate))
    figure(history, spec, summary, out / "tune.png", certificate)


def table(summary: Mapping[str, Any], certificate: Certificate | None = None) -> str:
    """The Markdown table of a tune run: tuned r beside the analytic bound and the empirical minimum (and the rounds)."""
    s = summary
    res = s["empirical_resolution"]
    what = (f"least J (CVaR at ε' = {s['training_level']:g})" if "training_level" in s else "least J")
    rows = [
        ("tuned r (Adam on J)", f"{s['tuned_r']:.5f}", f"{what}, step {s['best_step']} of {s['steps']} from r_0 = "
                                                       f"{s['initial_r']:.5f} (last {s['last_r']:.5f}); B = {s['batch']}, "
                                                       f"seed {s['seed']}; {s['tuned_violating_draws']} draws violate"),
        (f"analytic bound {s['analytic_rule']}", f"{s['analytic_r']:.5f}", "robust.min_restriction_slope"),
        ("discrete-QP bound", f"{s['discrete_r']:.5f}", "robust.min_discrete_restriction_slope"),
        ("empirical minimum r", _r(s["empirical_r"]), f"bisection on the same B draws, ±{res:.1e}; "
                                                      f"{s['draws_feasible_at_zero']} of {s['batch']} feasible at r = 0"
                                                      if s["empirical_r"] is not None else "not computed "
                                                                                           "(bisection_iterations = 0)"),
        ("largest linear r (7.7)", f"{s['max_linear_r']:.5f}", "d/(2T_c)"),
    ]
    if "empirical_quantile_r" in s:
        rows.insert(4, ("empirical (1 − ε')-quantile r", _r(s["empirical_quantile_r"]),
                        f"at most ⌊ε'B⌋ of the B draws fail above it"))
    if certificate is not None:
        beta_r = f"1 − β/{certificate.rounds_max}"
        for rnd in certificate.rounds:
            rows.append((f"certification round {rnd.index}", f"{rnd.r:.5f}",
                         f"{rnd.failures}/{rnd.draws} fail (draws {rnd.first_draw}…{rnd.first_draw + rnd.draws - 1}); "
                         f"Clopper–Pearson upper {rnd.upper:.4g} at {beta_r} = {rnd.confidence:.4g} "
                         f"{'≤' if rnd.certified else '>'} ε = {certificate.target_failure:g}"))
        rows.append(("certified r" if certificate.certified else "not certified (last r tried)",
                     f"{certificate.rounds[-1].r:.5f}",
                     f"{certificate.verdict}: P(failure) ≤ {certificate.target_failure:g} at confidence "
                     f"{certificate.confidence:g} (Bonferroni over ≤ {certificate.rounds_max} rounds)"))
    lines = ["| quantity | r [m/s] | note |", "|---|---|---|"] + [f"| {a} | {b} | {c} |" for a, b, c in rows]
    return "\n".join(lines) + "\n"


def _r(value) -> str:
    return "—" if value is None else f"{value:.5f}"


def figure(history: Mapping[str, np.ndarray], spec: TuneSpec, summary: Mapping[str, Any], path: Path,
           certificate: Certificate | None = None) -> None:
    """Loss and r over the iterations with the analytic bound and the empirical minimum; the certification rounds."""
    from ismpc_jax import plots

    panels = 3 if certificate is not None else 2
    fig, axes = plots.new_figure(1, panels, size=(5.0 * panels, 3.6))
    it = np.arange(len(history["loss"]))
    ax = axes.flat[0]
    ax.plot(it, history["loss"], color="black", label="J")
    ax.set_xlabel("Adam iteration")
    ax.set_ylabel("loss J")
    ax.set_yscale("log")
    ax.legend(loc="best")
    ax = axes.flat[1]
    r = np.asarray(history["theta"])[:, slope_index(spec)]
    ax.plot(it, r, color="black", marker=".", label="r")
    ax.plot([summary["best_step"]], [summary["tuned_r"]], "o", mfc="none", color="black", ms=10, label="tuned (least J)")
    ax.axhline(summary["analytic_r"], color="tab:red", ls="--", label=f"analytic bound {summary['analytic_rule']}")
    ax.axhline(summary["discrete_r"], color="tab:red", ls=":", label="discrete-QP bound")
    if summary["empirical_r"] is not None:
        ax.axhline(summary["empirical_r"], color="tab:cyan", ls="-", label="empirical minimum (bisection)")
    if certificate is not None:
        ax.axhline(certificate.rounds[-1].r, color="tab:green", ls="-.", label=f"{certificate.verdict} r")
    ax.set_xlabel("Adam iteration")
    ax.set_ylabel("r [m/s]")
    ax.legend(loc="best", fontsize=8)
    if certificate is not None:
        ax = axes.flat[2]
        j = [rnd.index for rnd in certificate.rounds]
        ax.plot(j, [rnd.upper for rnd in certificate.rounds], "o-", color="black", label="Clopper–Pearson upper bound")
        ax.plot(j, [rnd.rate for rnd in certificate.rounds], "s--", color="0.5", label="observed failure rate")
        ax.axhline(certificate.target_failure, color="tab:red", ls="--", label="target ε")
        for rnd in certificate.rounds:
            ax.annotate(f"r = {rnd.r:.4f}", (rnd.index, rnd.upper), fontsize=7, textcoords="offset points",
                        xytext=(4, 4))
        ax.set_xlabel("certification round")
        ax.set_ylabel("failure probability")
        ax.set_xticks(j)
        ax.legend(loc="best", fontsize=8)
    fig.suptitle("ismpc tune: restriction slope r" + (f" ({certificate.verdict})" if certificate is not None else ""))
    plots.save(fig, path)
