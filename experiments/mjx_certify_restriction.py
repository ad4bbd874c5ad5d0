"""Certify the LIP-tuned restriction slope r in MJX: the same Clopper–Pearson rounds on the Fig. 7.4 push family.

Input: DIR/result.json of ``ismpc tune … --target-failure ε --confidence 1−β`` (default: the committed
experiments/results/tune_restriction_slope/result.json, r tuned and certified on the LIP closed loop in Prop. 7's
setting), its certified θ. The MJX run: configs/mjx_nao_ch7.toml (Sect. 7.6's nao-robust set on the MJX NAO-like
model) with Fig. 7.4's scheme (experiments/mjx_fig7_4_push.py): robust.compensation = "known", the MPC told 90 % of
the true w (disturbance.seen = "affine", gain 0.9: the push is partly KNOWN to the MPC, its 10 % is not), the
saturated restriction (7.8) at the LIP's r, and the fidelity issue's coupling: mjx.feedback = "com" at the config's
gain 0.1. The family: Fig. 7.4's push drawn per key (``tune.physics.push_draws``, persistent): a force
F ~ U[0, 3.2 N × m_model/4.5 kg] (up to the thesis's w = 0.71 m/s²) at an azimuth ~ U[0, 2π) from an onset
~ U[2, 3] s (the thesis: +y at 2.5 s), faded in over 0.5 s and kept to the end of the 6 s walk. A draw fails when
the rollout does not survive (it fell, or an MPC step failed). ``tune.certify`` with ``tune.physics.mjx_failure``
runs the rounds: the same ε, confidence, draws per round and rounds as the LIP certificate, r raised by the tuner's
rule r ← max(margin_factor · r, r_max/10) after a round that does not certify.

Writes OUT/mjx_certify_restriction/{result.json, summary.md, config.toml, lip_result.json} and prints the summary:
the LIP bound, the MJX bound, each verdict, the LIP-to-MJX gap (the difference of the measured failure rates, with
both two-sided 95 % Clopper–Pearson intervals), and, when MJX does not certify, why: every failing draw's force,
azimuth, onset and what ended it. While it runs, OUT/mjx_certify_restriction/rounds_partial.json holds the rounds
finished so far (a run stopped by a time cap keeps them).

    python experiments/mjx_certify_restriction.py [LIP_RESULT] [--out results] [--draws N] [--rounds R] [--seed S]
    python experiments/mjx_certify_restriction.py --reduced --draws 2 --rounds 1 --duration 2 --start 0.5 1.0

--reduced allows too few draws to ever certify ε (the bound is still computed; the summary says REDUCED and how many
draws a certificate needs). Exit status: 0 certified in MJX, 1 not certified, 2 bad input (before anything runs).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path
from typing import Any, Mapping, Sequence

ROOT = Path(__file__).resolve().parents[1]
NAME = "mjx_certify_restriction"
LIP_RESULT = ROOT / "experiments" / "results" / "tune_restriction_slope" / "result.json"
CONFIG = ROOT / "configs" / "mjx_nao_ch7.toml"
SLOPE, MARGIN = "robust.restriction_slope", "robust.restriction_margin"
FIRST_DRAW = 2**30  # key indices of the MJX draws: disjoint from the LIP's training, certification and held-out ones
# Fig. 7.4 (Sect. 7.6) and its MJX script's choices (experiments/mjx_fig7_4_push.py, docs/deviations.md#mjx-ch7)
THESIS = {"force": 3.2, "azimuth_deg": 90.0, "onset": 2.5, "ramp": 0.5, "told": 0.9, "dmax": 0.08, "duration": 6.0}
START = (2.0, 3.0)  # [s] onset range of the family: two steps (0.5 s each) of gait phases around the thesis's 2.5 s
SHOW_ALL = 20  # summary.md lists every draw of a run this small (a reduced one)
REQUIRED = ("verdict", "params", "certified", "target_failure", "confidence", "certification")


class CertifyError(ValueError):
    """Bad input to this script: the message names the argument, its value and what is allowed."""


def load_lip_result(path: str | Path) -> dict[str, Any]:
    """The LIP result.json of ``ismpc tune`` with a target failure, checked: certified, r among its params."""
    path = Path(path)
    if not path.is_file():
        raise CertifyError(f"LIP result {str(path)!r} does not exist: pass the result.json that `ismpc tune CONFIG --out "
                           f"DIR --target-failure EPS` wrote (DIR/result.json), default {LIP_RESULT.relative_to(ROOT)}")
    try:
        lip = json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise CertifyError(f"LIP result {str(path)!r} is not JSON ({exc})") from None
    missing = [k for k in REQUIRED if k not in lip] if isinstance(lip, dict) else list(REQUIRED)
    if missing:
        raise CertifyError(f"LIP result {str(path)!r} lacks {', '.join(missing)}: not a result.json of `ismpc tune "
                           "--target-failure` (the mean surrogate writes none)")
    if SLOPE not in lip["params"]:
        raise CertifyError(f"LIP result {str(path)!r}: params = {lip['params']} must include {SLOPE!r}")
    other = [p for p in lip["params"] if p not in (SLOPE, MARGIN)]
    if other:
        raise CertifyError(f"LIP result {str(path)!r}: params {other} do not act in the MJX run (the 'known' scheme of "
                           f"Fig. 7.4, saturated restriction): only {SLOPE!r} and {MARGIN!r} can be carried over")
    if lip["verdict"] != "certified":
        raise CertifyError(f"LIP result {str(path)!r}: verdict {lip['verdict']!r}; only an r certified on the LIP can be "
                           "certified in MJX (rerun `ismpc tune` until it certifies)")
    return lip


def lip_bound(lip: Mapping[str, Any]) -> dict[str, Any]:
    """The LIP certificate's last round (the certified r's): draws, failures, rate, upper bound, confidence, verdict."""
    c = lip["certification"]
    last = c["rounds"][-1]
    return {"r": float(last["r"]), "theta": list(last["theta"]), "draws": int(last["draws"]),
            "failures": int(last["failures"]), "rate": last["failures"] / last["draws"], "upper_bound": last["upper"],
            "per_round_confidence": last["confidence"], "confidence": c["confidence"], "rounds": len(c["rounds"]),
            "rounds_max": c["rounds_max"], "target_failure": c["target_failure"], "verdict": c["verdict"],
            "seed": c["seed"], "key_indices": last.get("key_indices")}


def needed_draws(target_failure: float, confidence: float, rounds: int) -> int:
    """Smallest n per round whose zero failures certify ε at 1 − β over ``rounds`` rounds (Bonferroni)."""
    from ismpc_jax import tune

    return tune.min_certify_draws(target_failure, tune.per_round_confidence(confidence, rounds))


def check_arguments(lip: Mapping[str, Any], target_failure: float | None, confidence: float | None, draws: int,
                    rounds: int, reduced: bool = False) -> tuple[float, float]:
    """(ε, 1 − β) of the MJX certificate: the LIP's (a different one is an error), and enough draws to ever certify
    (unless ``reduced``). Raises CertifyError before anything runs."""
    eps, conf = float(lip["target_failure"]), float(lip["confidence"])
    if target_failure is not None and not math.isclose(target_failure, eps, rel_tol=1e-12):
        raise CertifyError(f"--target-failure {target_failure:g} differs from the LIP certificate's ε = {eps:g}: the MJX "
                           "bound is checked on the same ε (omit the flag, or tune and certify the LIP at that ε)")
    if confidence is not None and not math.isclose(confidence, conf, rel_tol=1e-12):
        raise CertifyError(f"--confidence {confidence:g} differs from the LIP certificate's {conf:g}: the MJX bound is "
                           "checked at the same confidence (omit the flag)")
    for name, v in (("--draws", draws), ("--rounds", rounds)):
        if isinstance(v, bool) or not isinstance(v, int) or v < 1:
            raise CertifyError(f"{name} {v!r}: must be an integer >= 1")
    need = needed_draws(eps, conf, rounds)
    if draws < need and not reduced:
        from ismpc_jax import stats, tune

        best = stats.upper_bound(0, draws, tune.per_round_confidence(conf, rounds))
        raise CertifyError(f"--draws {draws}: too few to ever certify ε = {eps:g} at confidence {conf:g} over {rounds} "
                           f"round(s): even 0 failures give a Clopper–Pearson upper bound of {best:.4g} > ε; needs "
                           f"--draws >= {need} (or --reduced for a run that cannot certify)")
    return eps, conf


def rate_with_ci(failures: int, draws: int, confidence: float = 0.95) -> dict[str, Any]:
    """k/n with its two-sided Clopper–Pearson interval."""
    from ismpc_jax import stats

    lo, hi = stats.clopper_pearson(failures, draws, confidence)
    return {"failures": int(failures), "draws": int(draws), "rate": failures / draws, "ci": [lo, hi],
            "ci_confidence": confidence}


def gap(lip_failures: int, lip_draws: int, mjx_failures: int, mjx_draws: int, confidence: float = 0.95) -> dict[str, Any]:
    """The LIP-to-MJX gap: p̂_MJX − p̂_LIP, each rate with its two-sided CI at ``confidence``, and an interval of the
    difference that covers it at ≥ ``confidence`` (the two rates' intervals at 1 − (1 − confidence)/2, Bonferroni)."""
    from ismpc_jax import stats

    lip = rate_with_ci(lip_failures, lip_draws, confidence)
    mjx = rate_with_ci(mjx_failures, mjx_draws, confidence)
    joint = 1.0 - (1.0 - confidence) / 2
    l_lo, l_hi = stats.clopper_pearson(lip_failures, lip_draws, joint)
    m_lo, m_hi = stats.clopper_pearson(mjx_failures, mjx_draws, joint)
    return {"lip": lip, "mjx": mjx, "difference": mjx["rate"] - lip["rate"],
            "difference_ci": [m_lo - l_hi, m_hi - l_lo], "difference_ci_confidence": confidence,
            "difference_ci_method": f"each rate's two-sided Clopper–Pearson interval at {joint:g}, differenced "
                                    "(Bonferroni: both hold with probability >= "
                                    f"{confidence:g})"}


def outcome_text(d: Mapping[str, Any]) -> str:
    """What ended a draw: 'fell at t s', 'MPC failed at t s', both, or 'survived' (the Ch. 7 figures' wording)."""
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from mjx_fig7_common import outcome

    return outcome(d)


def draw_table(log: Sequence[Mapping[str, Any]], keys_of_round: Sequence[Any]) -> list[list[dict[str, Any]]]:
    """Per round, every draw's outcome (from ``physics.mjx_failure``'s log, matched by key; padding ignored)."""
    import numpy as np

    by_key = {}
    for entry in log:
        for i, key in enumerate(np.asarray(entry["keys"])):
            by_key[tuple(int(v) for v in key)] = {k: entry[k][i].item() for k in entry if k not in ("keys", "theta")}
    out = []
    for j, keys in enumerate(keys_of_round):
        rows = []
        for i, key in enumerate(np.asarray(keys)):
            d = dict(by_key[tuple(int(v) for v in key)])
            d["azimuth_deg"] = math.degrees(d.pop("azimuth"))
            rows.append({"round": j + 1, "draw": i, **d, "outcome": outcome_text(d)})
        out.append(rows)
    return out


def failure_reasons(rows: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """Counts of falls and MPC failures among ``rows`` (one round's draws), and the failing draws."""
    failing = [r for r in rows if not r["survived"]]
    return {"failures": len(failing), "fell": sum(bool(r["fallen"]) for r in failing),
            "mpc_failed": sum(bool(r["mpc_failed"]) for r in failing),
            "mpc_failed_first": sum(bool(r["mpc_failed"]) and (not r["fallen"] or r["mpc_failed_time"] <= r["fall_time"])
                                    for r in failing),
            "failing_draws": [{k: r[k] for k in ("draw", "force", "azimuth_deg", "start", "outcome")} for r in failing]}


def exceeds(failures: int, draws: int, confidence: float, target_failure: float) -> float | None:
    """The one-sided Clopper–Pearson lower bound on the failure rate at ``confidence`` when it exceeds ε, else None."""
    from ismpc_jax import stats

    lower = stats.clopper_pearson(failures, draws, confidence, "lower")[0]
    return lower if lower > target_failure else None


def verdict_line(certified: bool, reduced: bool, need: int, draws: int) -> str:
    """The MJX verdict's headline (REDUCED when the size could never certify)."""
    if certified:
        return "CERTIFIED IN MJX"
    if reduced and draws < need:
        return f"NOT CERTIFIED IN MJX (REDUCED: {draws} draws a round cannot certify; a certificate needs >= {need})"
    return "NOT CERTIFIED IN MJX"


def summary_markdown(rec: Mapping[str, Any]) -> str:
    """summary.md of a run's record (``main``'s result.json)."""
    lip, mjx, g, fam = rec["lip"], rec["mjx"], rec["gap"], rec["family"]
    eps, conf = mjx["target_failure"], mjx["confidence"]
    lines = [f"# The LIP-tuned r certified in MJX{' (REDUCED)' if rec['reduced'] else ''}", ""]
    if rec["reduced"]:
        lines += [f"REDUCED SIZE: {mjx['draws_per_round']} draws a round, {rec['setting']['duration']['value']:g} s walks; "
                  f"ε = {eps:g} at {conf:g} needs >= {mjx['needed_draws']} draws a round, so this run cannot certify "
                  "and its verdict is not a result about r.", ""]
    lines += [f"LIP result: `{rec['lip_result']}` (params {', '.join(rec['params'])}); MJX: `{rec['config']}` "
              f"(config.toml beside this file), seed {mjx['seed']}, key indices from {mjx['first_draw']}.", "",
              "| | r [m/s] | draws | failures | rate [95 % CI] | upper bound (confidence) | verdict at ε = "
              f"{eps:g} |", "|---|---:|---:|---:|---|---|---|"]
    lines.append(f"| LIP (Prop. 7 class, last round) | {lip['r']:.5f} | {lip['draws']} | {lip['failures']} | "
                 f"{g['lip']['rate']:.4f} [{g['lip']['ci'][0]:.4f}, {g['lip']['ci'][1]:.4f}] | {lip['upper_bound']:.4g} "
                 f"({lip['per_round_confidence']:.4g}) | {lip['verdict']} |")
    for rnd in mjx["rounds"]:
        ci = rnd["ci95"]
        lines.append(f"| MJX round {rnd['index']} (Fig. 7.4 family) | {rnd['r']:.5f} | {rnd['draws']} | {rnd['failures']} | "
                     f"{rnd['rate']:.4f} [{ci[0]:.4f}, {ci[1]:.4f}] | {rnd['upper']:.4g} ({rnd['confidence']:.4g}) | "
                     f"{'certified' if rnd['certified'] else 'not certified'} |")
    lines += ["", f"**MJX verdict: {mjx['headline']}** (confidence {conf:g} over at most {mjx['rounds_max']} rounds, "
              "Bonferroni).", ""]
    for rnd in mjx["rounds"]:
        lower = exceeds(rnd["failures"], rnd["draws"], rnd["confidence"], eps)
        if lower is not None:
            lines += [f"Round {rnd['index']} refutes ε at r = {rnd['r']:.5f}: its one-sided Clopper–Pearson lower bound "
                      f"{lower:.4g} at {rnd['confidence']:.4g} exceeds ε = {eps:g}, so the MJX failure probability on "
                      "this family is above ε at that confidence (a lower bound needs no minimum number of draws).", ""]
    lines += [
              f"LIP-to-MJX gap at the LIP's r = {lip['r']:.5f} (MJX round 1 against the LIP's last round): "
              f"p̂_MJX − p̂_LIP = {g['difference']:+.4f}, {g['difference_ci_confidence']:.0%} interval "
              f"[{g['difference_ci'][0]:+.4f}, {g['difference_ci'][1]:+.4f}] ({g['difference_ci_method']}). The two "
              "rates are measured on different families (the LIP's: the class (7.1)/(7.2) draws it was tuned on; "
              "MJX's: the Fig. 7.4 pushes below), so the gap is what carrying the LIP certificate into physics costs, "
              "plant and family together.", ""]
    for rnd in mjx["rounds"]:
        why = rnd["reasons"]
        if not why["failures"]:
            continue
        lines += [f"Round {rnd['index']} (r = {rnd['r']:.5f}): {why['failures']} of {rnd['draws']} draws failed: "
                  f"{why['fell']} fell, {why['mpc_failed']} lost the MPC ({why['mpc_failed_first']} of them before or "
                  "without a fall).", "", "| draw | force [N] | azimuth [deg] | onset [s] | outcome |",
                  "|---:|---:|---:|---:|---|"]
        lines += [f"| {d['draw']} | {d['force']:.2f} | {d['azimuth_deg']:.0f} | {d['start']:.2f} | {d['outcome']} |"
                  for d in why["failing_draws"]]
        lines.append("")
    every = [row for rnd in mjx["rounds"] for row in rnd["draws_detail"]]
    if len(every) <= SHOW_ALL:
        lines += ["Every MJX draw:", "", "| round | draw | force [N] | azimuth [deg] | onset [s] | outcome |",
                  "|---:|---:|---:|---:|---:|---|"]
        lines += [f"| {d['round']} | {d['draw']} | {d['force']:.2f} | {d['azimuth_deg']:.0f} | {d['start']:.2f} | "
                  f"{d['outcome']} |" for d in every]
        lines.append("")
    lines += ["Setting (this run's value beside the thesis's / the LIP certificate's):", "",
              "| parameter | this run | thesis / LIP | note |", "|---|---|---|---|"]
    for name, s in rec["setting"].items():
        lines.append(f"| {name} | {s['value']} | {s['reference']} | {s['note']} |")
    lines += ["", f"Family: {fam['text']}", "", f"Device {rec['device']}; wall {rec['wall_s']:.0f} s "
              f"(compile included); command `{rec['command']}`.", ""]
    return "\n".join(lines)


def setting_table(args, r_lip: float, scale: float, resolve_lip: float, resolve_mjx: float, gain: float,
                  lip: Mapping[str, Any], mjx_rounds_max: int, draws: int) -> dict[str, dict[str, Any]]:
    """Every parameter that differs from (or is chosen beside) the thesis's Fig. 7.4 or the LIP certificate."""
    fmax = THESIS["force"] * scale * args.force_fraction

    def row(value, reference, note=""):
        return {"value": value, "reference": reference, "note": note}

    return {
        "r": row(f"{r_lip:.5f} m/s (the LIP-certified)", "Fig. 7.4: 0.071 m/s ((7.11)); LIP: the same r",
                 "the object certified"),
        "push force": row(f"U[0, {fmax:.2f}] N", f"{THESIS['force']} N (thesis, 4.5 kg)",
                          f"× {scale:.3f} = m_model/4.5 kg: the same w ≤ 0.71 m/s² (docs/deviations.md#mjx-ch7)"
                          + ("" if args.force_fraction == 1 else f"; CHANGED: × {args.force_fraction:g} of it")),
        "push azimuth": row("U[0°, 360°)", "90° (+y, lateral)", "the family"),
        "push onset": row(f"U[{args.start[0]:g}, {args.start[1]:g}] s", f"{THESIS['onset']} s", "the family"),
        "push ramp": row(f"{args.ramp:g} s", f"{THESIS['ramp']} s (docs/deviations.md#fig-7-4-push)", ""),
        "told share of w": row(f"{args.told:g}", f"{THESIS['told']} (thesis: an underestimate of w_m)",
                               "compensation 'known', seen 'affine'"),
        "duration": row(args.duration, THESIS["duration"], "thesis's 6 s" if args.duration == THESIS["duration"]
                        else "CHANGED"),
        "MPC re-solved every": row(f"{resolve_mjx:g} s", f"{resolve_mjx:g} s (Sect. 7.6); LIP certificate: "
                                   f"{resolve_lip:g} s (Prop. 7's δ)", "Fig. 7.4's MJX setting"),
        "restriction": row("saturated min(r t, d/2)", "Fig. 7.4: saturated; LIP certificate: linear",
                           f"equal while r·T_c ≤ d/2 (r ≤ 0.025 m/s)"),
        "feedback": row(f"com, gain {gain:g}", "thesis: a dynamic simulation (Sect. 5.5 allows measured data)",
                        "the fidelity issue's coupling (docs/deviations.md#mjx-feedback-filter)"),
        "ε, confidence": row(f"{lip['target_failure']:g}, {lip['confidence']:g}", "LIP certificate's", "the same"),
        "draws a round": row(draws, lip["certification"]["rounds"][-1]["draws"], "LIP certificate's" if
                             draws == lip["certification"]["rounds"][-1]["draws"] else "CHANGED"),
        "rounds at most": row(mjx_rounds_max, lip["certification"]["rounds_max"], "LIP certificate's" if
                              mjx_rounds_max == lip["certification"]["rounds_max"] else "CHANGED"),
        "dtype": row(args.dtype, "float64 (Fig. 7.4's MJX script)", ""),
    }


def margin_factor(lip_path: Path) -> float:
    """The LIP run's margin_factor (its tune.toml beside result.json; 1.25, the tuner's default, without one)."""
    import tomllib

    toml = lip_path.parent / "tune.toml"
    if toml.is_file():
        return float(tomllib.loads(toml.read_text())["tune"].get("margin_factor", 1.25))
    return 1.25


def lip_resolve_period(lip_path: Path) -> float:
    """mpc.resolve_period [s] of the LIP run (its config.toml beside result.json; NaN without one)."""
    import tomllib

    toml = lip_path.parent / "config.toml"
    if not toml.is_file():
        return float("nan")
    return float(tomllib.loads(toml.read_text()).get("mpc", {}).get("resolve_period", float("nan")))


def shown(path: str | Path) -> str:
    """``path`` relative to the repository when inside it (results name no machine's folders), else as given."""
    path = Path(path)
    try:
        return str(path.resolve().relative_to(ROOT))
    except ValueError:
        return str(path)


def build_record(lip: Mapping[str, Any], cert, tables: Sequence[Sequence[Mapping[str, Any]]], *, args, params,
                 seed: int, family: Mapping[str, Any], setting: Mapping[str, Any], margin: tuple[float, float],
                 device: str, wall: float, command: str) -> dict[str, Any]:
    """OUT/result.json: the LIP bound, the MJX rounds (each with its draws and why they failed), the gap, the setting.

    ``cert``: the MJX ``tune.Certificate``; ``tables``: ``draw_table`` per round; ``family``: force_max [N],
    force_scale, mass [kg], start [s] (2,), ramp [s], told; ``margin``: (margin_factor, floor [m/s])."""
    eps, conf = cert.target_failure, cert.confidence
    draws, rounds = cert.rounds[0].draws, cert.rounds_max
    need = needed_draws(eps, conf, rounds)
    lb = lip_bound(lip)
    rounds_out = [{**rnd.as_dict(), "ci95": rate_with_ci(rnd.failures, rnd.draws)["ci"],
                   "reasons": failure_reasons(rows), "draws_detail": list(rows)}
                  for rnd, rows in zip(cert.rounds, tables)]
    f = family
    unknown = (1 - f["told"]) * f["force_max"] / f["mass"]  # [m/s²] the part of w the MPC is not told, at most
    return {
        "lip_result": shown(args.lip_result), "config": shown(args.config), "params": list(params),
        "reduced": args.reduced,
        "lip": lb,
        "mjx": {"verdict": cert.verdict, "headline": verdict_line(cert.certified, args.reduced, need, draws),
                "target_failure": eps, "confidence": conf, "rounds_max": rounds, "draws_per_round": draws,
                "needed_draws": need, "seed": seed, "first_draw": cert.rounds[0].first_draw, "r": cert.rounds[-1].r,
                "theta": list(cert.theta), "rounds": rounds_out, "margin_factor": margin[0], "margin_floor": margin[1]},
        "gap": gap(lb["failures"], lb["draws"], cert.rounds[0].failures, cert.rounds[0].draws),
        "family": {**f, "azimuth": [0.0, 2 * math.pi], "persistent": True, "unknown_max": unknown,
                   "text": f"force ~ U[0, {f['force_max']:.2f}] N through the whole-body CoM at azimuth ~ U[0, 2π) from "
                           f"an onset ~ U[{f['start'][0]:g}, {f['start'][1]:g}] s, faded in over {f['ramp']:g} s and "
                           f"kept to the end; the MPC is told {f['told']:.0%} of w (compensation 'known'); the rest, "
                           f"|w − w_told| ≤ {unknown:.3f} m/s², it is not told."},
        "setting": dict(setting), "device": device, "wall_s": wall, "command": command,
    }


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("lip_result", nargs="?", type=Path, default=LIP_RESULT, help="result.json of `ismpc tune`")
    p.add_argument("--out", type=Path, default=ROOT / "results")
    p.add_argument("--config", type=Path, default=CONFIG)
    p.add_argument("--draws", type=int, default=None, help="MJX draws a round (default: the LIP certificate's)")
    p.add_argument("--rounds", type=int, default=None, help="rounds at most (default: the LIP certificate's)")
    p.add_argument("--target-failure", type=float, default=None, help="ε (must equal the LIP's; default it)")
    p.add_argument("--confidence", type=float, default=None, help="1 − β (must equal the LIP's; default it)")
    p.add_argument("--seed", type=int, default=None, help="root key of the MJX draws (default: the LIP's seed)")
    p.add_argument("--first-draw", type=int, default=FIRST_DRAW, help="key index of the first MJX draw")
    p.add_argument("--duration", type=float, default=THESIS["duration"], help="walk [s] (thesis 6)")
    p.add_argument("--start", type=float, nargs=2, default=START, metavar=("MIN", "MAX"), help="push onset range [s]")
    p.add_argument("--ramp", type=float, default=THESIS["ramp"], help="push fade-in [s] (thesis setting 0.5)")
    p.add_argument("--force-fraction", type=float, default=1.0,
                   help="largest force as a share of the thesis's (1; 0: an undisturbed control run)")
    p.add_argument("--told", type=float, default=THESIS["told"], help="share of w the MPC is told (thesis 0.9)")
    p.add_argument("--chunk", type=int, default=None, help="rollouts per compiled call (default: a round's draws)")
    p.add_argument("--dtype", choices=("float32", "float64"), default="float64")
    p.add_argument("--reduced", action="store_true", help="allow too few draws to certify (a labelled smoke run)")
    p.add_argument("--summary-from", type=Path, default=None, metavar="RESULT_JSON",
                   help="only rewrite summary.md beside a result.json this script wrote (no MJX)")
    args = p.parse_args(argv)
    if args.summary_from is not None:
        rec = json.loads(args.summary_from.read_text())
        (args.summary_from.parent / "summary.md").write_text(summary_markdown(rec))
        print(summary_markdown(rec))
        return 0 if rec["mjx"]["verdict"] == "certified" else 1
    try:
        lip = load_lip_result(args.lip_result)
        c = lip["certification"]
        draws = c["rounds"][-1]["draws"] if args.draws is None else args.draws
        rounds = c["rounds_max"] if args.rounds is None else args.rounds
        eps, conf = check_arguments(lip, args.target_failure, args.confidence, draws, rounds, args.reduced)
        if not 0 <= args.start[0] <= args.start[1] < args.duration:
            raise CertifyError(f"--start {args.start[0]:g} {args.start[1]:g}: need 0 <= MIN <= MAX < --duration "
                               f"{args.duration:g} s (the push must begin inside the walk)")
        if not 0 <= args.told <= 1 or args.ramp < 0 or args.force_fraction < 0:
            raise CertifyError(f"--told {args.told:g} must be in [0, 1], --ramp {args.ramp:g} and --force-fraction "
                               f"{args.force_fraction:g} >= 0")
    except CertifyError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    seed = int(c["seed"]) if args.seed is None else args.seed
    chunk = draws if args.chunk is None else args.chunk
    import jax

    if args.dtype == "float64":
        jax.config.update("jax_enable_x64", True)
    import numpy as np

    from ismpc_jax import compilation_cache, robust, tune
    from ismpc_jax.sim import options
    from ismpc_jax.tune import physics

    sys.path.insert(0, str(Path(__file__).resolve().parent))
    import mjx_fig7_common as common  # noqa: E402

    compilation_cache.from_environment()  # ISMPC_COMPILATION_CACHE=DIR: a rerun loads the compiled rollout
    t_start = time.perf_counter()
    params = tuple(lip["params"])
    theta0 = np.asarray(lip["certified"]["theta"], float)
    base, opts = options.load(args.config)
    resolve_lip = lip_resolve_period(args.lip_result)
    scale = common.force_scale(base.robot.name)
    changes = {**common.PROGRAMS["known"], "robust.restriction_slope": float(theta0[params.index(SLOPE)]),
               "disturbance.seen_gain": [args.told, args.told], "disturbance.seen_bias": [0.0, 0.0],
               "robust.disturbance_range": THESIS["dmax"], "simulation.duration": args.duration,
               "mjx.force_ramp": args.ramp, "mjx.force_constant": [0.0, 0.0], "mjx.push_force": 0.0}
    cfg, opts = options.override(base, opts, changes)
    if opts.feedback != "com":
        print(f"error: {args.config}: mjx.feedback = {opts.feedback!r}; the fidelity coupling is 'com'", file=sys.stderr)
        return 2
    out = Path(args.out) / NAME
    out.mkdir(parents=True, exist_ok=True)
    (out / "config.toml").write_text(options.to_toml(cfg, opts))
    (out / "lip_result.json").write_text(json.dumps(lip, indent=2) + "\n")
    fmax = THESIS["force"] * scale * args.force_fraction
    log: list[dict[str, Any]] = []
    failure = physics.mjx_failure(cfg, opts, params, fmax, args.start[0], args.start[1], persistent=True, log=log)
    floor = 0.1 * float(robust.max_restriction_slope(min(float(cfg.robot.zmp_box_x), float(cfg.robot.zmp_box_y)),
                                                     cfg.mpc.control_horizon))
    spec = tune.TuneSpec(base=cfg, base_source=str(args.config), params=params,
                         margin_factor=margin_factor(args.lip_result))
    print(f"MJX certification of r = {theta0[params.index(SLOPE)]:.5f} m/s: {rounds} round(s) at most of {draws} draws, "
          f"ε = {eps:g} at {conf:g}; pushes U[0, {fmax:.2f}] N, azimuth U[0, 2π), onset U[{args.start[0]:g}, "
          f"{args.start[1]:g}] s, {args.duration:g} s walks", flush=True)

    done: list[dict[str, Any]] = []

    def progress(rnd):
        print(f"  round {rnd.index}: r = {rnd.r:.5f}, {rnd.failures}/{rnd.draws} fail, upper {rnd.upper:.4g} at "
              f"{rnd.confidence:.4g} ({rnd.seconds:.0f} s)", flush=True)
        # each round as it ends, with its failing draws: a run cut off by a time cap keeps what finished
        keys = tune.indexed_keys(seed, rnd.first_draw, rnd.draws)
        done.append({**rnd.as_dict(), "reasons": failure_reasons(draw_table(log, [keys])[0])})
        (out / "rounds_partial.json").write_text(json.dumps(done, indent=2, default=float) + "\n")

    cert = tune.certify(failure, theta0, target_failure=eps, confidence=conf, draws=draws, rounds=rounds, seed=seed,
                        start=args.first_draw, chunk=chunk, raise_margin=tune.margin_rule(spec, floor),
                        slope_at=params.index(SLOPE), progress=progress)
    keys = [tune.indexed_keys(seed, rnd.first_draw, rnd.draws) for rnd in cert.rounds]
    device = jax.devices()[0]
    family = {"force_max": fmax, "force_scale": scale, "mass": common.model_mass(base.robot.name),
              "start": list(args.start), "ramp": args.ramp, "told": args.told}
    rec = build_record(lip, cert, draw_table(log, keys), args=args, params=params, seed=seed, family=family,
                       setting=setting_table(args, float(theta0[params.index(SLOPE)]), scale, resolve_lip,
                                             float(cfg.mpc.resolve_period), float(opts.feedback_gain), lip, rounds,
                                             draws),
                       margin=(spec.margin_factor, floor), device=f"{device.device_kind} ({device.platform})",
                       wall=time.perf_counter() - t_start,
                       command=" ".join(["python", "experiments/mjx_certify_restriction.py",
                                         *(sys.argv[1:] if argv is None else list(argv))]))
    (out / "result.json").write_text(json.dumps(rec, indent=2, default=float) + "\n")
    text = summary_markdown(rec)
    (out / "summary.md").write_text(text)
    print(text)
    (out / "rounds_partial.json").unlink(missing_ok=True)  # result.json holds every round
    print(f"wrote {out}/{{result.json, summary.md, config.toml, lip_result.json}}")
    return 0 if rec["mjx"]["verdict"] == "certified" else 1


if __name__ == "__main__":
    sys.exit(main())
