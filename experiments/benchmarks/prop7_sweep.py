"""Timing of a 100,000-instance Prop. 7 sweep: wall time of N random draws of ``configs/nao_robust_prop7.toml``.

Issue 6's target: a 100,000-instance Prop. 7 sweep in under 2 minutes on one H100. The sweep engine has no
task that feeds a config's ``[disturbance]`` draws into the closed loop, so this times the same check as
``tests/test_robust.py::test_prop7_check_reduced`` at full size: robust IS-MPC (linear restriction, r from
``robust.slope_rule`` = corollary1, (7.21)) against N disturbance realizations of the class (7.1)/(7.2)
(``disturbances.from_config(cfg, key)``, one PRNG key per draw), ``jax.jit(jax.vmap(simulate))`` over the
keys in chunks of ``--chunk``, each instance reduced to (failed_step, iterations mean, iterations max).

Reported: the total wall time (compile included, the way a user waits for it), the compile time, the
steady-state time of the chunks after the first, instance-steps/s, and the failure rate with its
Clopper–Pearson 95 % upper bound (Prop. 7 says 0 failures).

    PYTHONPATH=. python experiments/benchmarks/prop7_sweep.py --instances 256 --chunk 128   # CPU smoke run
    PYTHONPATH=. python experiments/benchmarks/prop7_sweep.py --gpu                          # 100,000 draws

Writes ``results/benchmarks/prop7_sweep.md`` (``--out``) and a .json beside it.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

try:
    from experiments.benchmarks import common
except ImportError:  # run as a file without PYTHONPATH
    sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
    from experiments.benchmarks import common

from ismpc_jax import config, disturbances, ismpc, lip, robust, stats  # noqa: E402

CONFIG = Path(__file__).resolve().parents[2] / "configs" / "nao_robust_prop7.toml"


def outcome(cfg: config.Config, key: jax.Array) -> dict:
    """One draw: failed step (−1: none), mean and max ADMM iterations over the steps."""
    traj = ismpc.simulate(cfg, disturbances.from_config(cfg, key))
    it = traj.steps.iterations
    return dict(failed_step=traj.final.failed_step, iterations_mean=jnp.mean(it.astype(jnp.float32)),
                iterations_max=jnp.max(it))


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--gpu", action="store_true", help="run on the first CUDA device")
    p.add_argument("--instances", type=int, default=100_000)
    p.add_argument("--chunk", type=int, default=25_000, help="draws per device call")
    p.add_argument("--seed", type=int, default=2024)
    p.add_argument("--out", type=Path, default=Path("results/benchmarks/prop7_sweep.md"))
    args = p.parse_args(argv)
    device = jax.devices("gpu")[0] if args.gpu else jax.devices("cpu")[0]
    cfg = config.load(CONFIG)
    K = ismpc.steps_in(cfg)
    eta = float(lip.eta(cfg.robot.com_height, cfg.robot.gravity))
    r = float(robust.restriction_slope(cfg, eta))
    n_chunks = -(-args.instances // args.chunk)
    keys = jax.random.split(jax.random.PRNGKey(args.seed), n_chunks * args.chunk).reshape(n_chunks, args.chunk, -1)
    fn = jax.vmap(outcome, in_axes=(None, 0))
    started = time.perf_counter()
    with jax.default_device(device):
        arg = jax.device_put(config.cast(cfg), device)
        compiled, compile_s = common.compile_timed(fn, arg, jax.device_put(keys[0], device))
        chunk_s, outs = [], []
        for c in range(n_chunks):
            t0 = time.perf_counter()
            out = jax.device_get(compiled(arg, jax.device_put(keys[c], device)))
            chunk_s.append(time.perf_counter() - t0)
            outs.append(out)
    total_s = time.perf_counter() - started
    out = {k: np.concatenate([o[k] for o in outs])[: args.instances] for k in outs[0]}
    failures = int(np.sum(out["failed_step"] >= 0))
    upper = stats.upper_bound(failures, args.instances)
    steady = float(np.median(chunk_s[1:])) if len(chunk_s) > 1 else chunk_s[0]
    rate = args.chunk * K / steady
    info = common.machine_info(device, jnp.float32, {"config": CONFIG.name})
    rows = [["draws", f"{args.instances:,}", "chunk", f"{args.chunk:,}"],
            ["MPC steps per draw (K)", K, "C / P", f"{cfg.mpc.control_samples} / {cfg.mpc.preview_samples}"],
            ["r (corollary1, (7.21)) [m/s]", f"{r:.4f}", "Δ_max [m/s²]", f"{cfg.robust.disturbance_range:g}"],
            ["total wall time (compile included)", common.format_time(total_s), "compile", common.format_time(compile_s)],
            ["chunk times", ", ".join(common.format_time(s) for s in chunk_s), "steady instance-steps/s", f"{rate:,.0f}"],
            ["iterations mean / max", f"{out['iterations_mean'].mean():.1f} / {int(out['iterations_max'].max())}",
             "failures (95 % upper bound)", f"{failures} ({upper:.2e})"]]
    verdict = "met" if total_s < 120 and args.instances >= 100_000 else ("missed" if args.instances >= 100_000 else "not measured (fewer draws)")
    text = "\n".join(["# Prop. 7 sweep timing", "", *common.header_lines(info), "",
                      common.markdown_table(["quantity", "value", "quantity", "value"], rows), "",
                      f"- Target: a 100,000-instance Prop. 7 sweep in under 2 minutes on one H100: **{verdict}** "
                      f"({common.format_time(total_s)} on {info['device']}, compile included).",
                      "- Not through the sweep engine: it has no task that draws the config's `[disturbance]`; "
                      "this is jit(vmap(simulate)) over PRNG keys, the check of tests/test_robust.py at full size.", ""])
    print(text)
    common.write_report(args.out, text, dict(info=info, K=K, r=r, total_s=total_s, compile_s=compile_s,
                                             chunk_s=chunk_s, rate=rate, failures=failures, upper=upper,
                                             instances=args.instances, chunk=args.chunk))
    return 0


if __name__ == "__main__":
    sys.exit(main())
