"""The chance-constrained tuner at scale: 10⁴ draws per Adam step and certification on 10⁵ fresh draws (GPU).

Config: configs/tune_restriction_slope.toml (nao-robust in Prop. 7's setting, Δ_max = 0.10 m/s²
about a constant mid-range, 3 s walks), with ε = --target-failure (0.01) at --confidence (0.95).
Phases, each timed and written as soon as it ends (so a hard time cap keeps what finished):
  1. certification throughput: the hard closed loop on --certify-draws (10⁵) fresh draws at the analytic r,
     in chunks of --certify-chunk (``tune.count_failures``): wall time with and without the compile;
  2. Adam steps on --batch (10⁴) draws per step, in chunks of --chunk (per-draw implicit gradients):
     seconds per step (the first one compiles);
  3. the full ``tune.run``: --steps Adam steps, then certification rounds of --certify-draws draws
     (``DIR/result.json``), unless phases 1–2 used more than --budget seconds.
Writes DIR/tune_at_scale.json (phases' timings) and DIR/tune_restriction_slope/ (``tune.run``'s files).

Run (GPU): ``timeout 470 python experiments/tune_at_scale.py --out $OUT``; a reduced CPU smoke:
``python experiments/tune_at_scale.py --batch 4 --chunk 2 --certify-draws 32 --certify-chunk 16 --steps 1
--target-failure 0.2 --confidence 0.9 --duration 1.0``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
NAME = "tune_at_scale"


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", type=Path, default=ROOT / "results")
    p.add_argument("--batch", type=int, default=10_000, help="training draws per Adam step")
    p.add_argument("--chunk", type=int, default=2500, help="draws per gradient evaluation")
    p.add_argument("--steps", type=int, default=12, help="Adam steps of phase 3")
    p.add_argument("--timing-steps", type=int, default=3, help="Adam steps timed in phase 2")
    p.add_argument("--certify-draws", type=int, default=100_000)
    p.add_argument("--certify-chunk", type=int, default=25_000)
    p.add_argument("--certify-rounds", type=int, default=3)
    p.add_argument("--target-failure", type=float, default=0.01)
    p.add_argument("--confidence", type=float, default=0.95)
    p.add_argument("--duration", type=float, default=None, help="walking time per draw [s] (default: the config's 3 s)")
    p.add_argument("--budget", type=float, default=240.0, help="skip phase 3 if phases 1-2 took longer [s]")
    args = p.parse_args(argv)
    import jax

    jax.config.update("jax_enable_x64", True)
    import jax.numpy as jnp
    import numpy as np

    from ismpc_jax import config, tune

    start = time.perf_counter()
    spec = tune.load_spec(ROOT / "configs" / "tune_restriction_slope.toml")
    base = spec.base if args.duration is None else config.override(spec.base, {"simulation.duration": args.duration})
    spec = dataclasses.replace(spec, base=base, batch=args.batch, chunk=args.chunk, steps=args.steps,
                               target_failure=args.target_failure, confidence=args.confidence,
                               certify_draws=args.certify_draws, certify_chunk=args.certify_chunk,
                               certify_rounds=args.certify_rounds, bisection_iterations=0)
    tune.check_spec(spec)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    device = jax.devices()[0]
    report = {"device": f"{device.device_kind} ({device.platform})", "batch": spec.batch, "chunk": spec.chunk,
              "certify_draws": spec.certify_draws, "certify_chunk": spec.certify_chunk,
              "duration_s": float(spec.base.simulation.duration), "target_failure": spec.target_failure,
              "confidence": spec.confidence}

    def save():
        report["wall_s"] = time.perf_counter() - start
        (out / f"{NAME}.json").write_text(json.dumps(report, indent=2) + "\n")
        print(json.dumps(report), flush=True)

    cfg = config.cast(spec.base)
    bounds = tune.analytic_bounds(cfg)
    failure = tune.lip_failure(spec, cfg)
    theta = np.asarray([bounds["analytic"]])
    # phase 1: certification throughput (the compile on one chunk first, then all draws)
    t0 = time.perf_counter()
    tune.count_failures(failure, theta, tune.indexed_keys(spec.seed, 10**9, spec.certify_chunk), spec.certify_chunk)
    compile_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    failed = tune.count_failures(failure, theta, tune.indexed_keys(spec.seed, 2 * 10**9, spec.certify_draws),
                                 spec.certify_chunk)
    report["certification"] = {"r": float(theta[0]), "draws": spec.certify_draws, "failures": int(failed.sum()),
                               "seconds": time.perf_counter() - t0, "first_chunk_with_compile_s": compile_s,
                               "draws_per_second": spec.certify_draws / (time.perf_counter() - t0)}
    save()
    # phase 2: Adam steps of 10⁴ draws
    vg = tune.value_and_grad_fn(spec, cfg, tune.training_keys(spec))
    times = []
    th = jnp.asarray([0.0])
    for _ in range(args.timing_steps):
        t0 = time.perf_counter()
        (J, aux), g = vg(th)
        float(J)
        times.append(time.perf_counter() - t0)
    report["gradient_step"] = {"draws": spec.batch, "seconds": times, "solved_draws": int(np.sum(aux["status_ok"])),
                               "violating_draws_at_r0": int(np.sum(np.asarray(aux["violation"]) > spec.violation_scale))}
    save()
    if time.perf_counter() - start > args.budget:
        report["tune_run"] = f"skipped: phases 1-2 took more than --budget {args.budget:g} s"
        save()
        return 0
    # phase 3: the whole run, certification rounds included
    t0 = time.perf_counter()
    summary = tune.run(spec, out / "tune_restriction_slope",
                       lambda s, h: print(f"  step {s}: r = {h['theta'][-1][0]:.5f}, J = {h['loss'][-1]:.4g}, "
                                          f"violating {h['violating_draws'][-1]}/{spec.batch}, {h['seconds'][-1]:.1f} s",
                                          flush=True),
                       lambda rnd: print(f"  round {rnd.index}: r = {rnd.r:.5f}, {rnd.failures}/{rnd.draws}, "
                                         f"U = {rnd.upper:.4g} ({rnd.seconds:.1f} s)", flush=True))
    report["tune_run"] = {k: summary[k] for k in ("tuned_r", "certified_r", "verdict", "upper_bound", "rounds",
                                                  "analytic_r", "tune_seconds", "certify_seconds")}
    report["tune_run"]["seconds"] = time.perf_counter() - t0
    save()
    return 0


if __name__ == "__main__":
    sys.exit(main())
