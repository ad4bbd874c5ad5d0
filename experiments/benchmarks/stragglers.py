"""Straggler cost of batched closed loops: mean against per-step batch-max ADMM iterations, per solver setting.

The default compacts the stragglers (``solver.compaction_levels``, qp/compaction.py): its iteration counts are
the plain loop's ("no compaction"), its time is not.

A vmapped ``lax.while_loop`` runs until the slowest instance of the batch stops, so a batched MPC step costs
the batch's largest iteration count, not the mean. This runs the closed-loop benchmark's batch (nao, basic
scheme, instances differing in v_x, CoM height and initial CoM: ``closed_loop.batch_config``) under solver
variants and reports, per variant: mean iterations, the mean over steps of the batch's largest (what the
batch runs), the largest, the share of SOLVED_INACCURATE steps, feasibility, the wall time of one call and
max ‖ΔCoM‖ against the first variant (how much the trajectories move).

    PYTHONPATH=. python experiments/benchmarks/stragglers.py               # CPU, B = 64, 1 s walks
    PYTHONPATH=. python experiments/benchmarks/stragglers.py --gpu --B 16384 --duration 2

Writes ``results/benchmarks/stragglers.md`` (``--out``) and a .json beside it.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

try:
    from experiments.benchmarks import closed_loop, common
except ImportError:  # run as a file without PYTHONPATH
    sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
    from experiments.benchmarks import closed_loop, common

from ismpc_jax import config, ismpc  # noqa: E402

VARIANTS = {  # name: solver overrides
    "default": {},
    "no compaction": {"solver.compaction_levels": 0},
    "compaction 2 levels": {"solver.compaction_levels": 2},
    "rho interval 25": {"solver.adaptive_rho_interval": 25},
    "rho interval 10": {"solver.adaptive_rho_interval": 10},
    "inaccurate after 50": {"solver.inaccurate_after": 50},
    "inaccurate after 25": {"solver.inaccurate_after": 25},
    "rho 10 + inaccurate 50": {"solver.adaptive_rho_interval": 10, "solver.inaccurate_after": 50},
    "osqp rho rule": {"solver.rho_update": "osqp"},  # the default is "floor_aware": docs/architecture.md#rho-floor
}


def run_all(B: int, duration: float, device, variants: list[str], repeats: int) -> list[dict]:
    rows, reference = [], None
    for name in variants:
        cfg = config.override(closed_loop.scheme_config("nao", "basic", duration), VARIANTS[name])
        arg = jax.device_put(closed_loop.batch_config(cfg, B, 0), device)
        compiled, compile_s = common.compile_timed(lambda c: jax.vmap(closed_loop.summary)(c), arg)
        seconds, _, out = common.median_time(compiled, arg, repeats=repeats)
        cpu = []  # process CPU time of a call: on a shared CPU it is what the call costs, whatever else runs
        for _ in range(repeats if device.platform == "cpu" else 0):
            start = time.process_time()
            jax.block_until_ready(compiled(arg))
            cpu.append(time.process_time() - start)
        out = jax.device_get(out)
        com = np.asarray(out["com"])  # (B, K, 2)
        if reference is None:
            reference = com
        row = dict(variant=name, B=B, K=ismpc.steps_in(cfg), compile=compile_s, seconds=seconds,
                   cpu_seconds=float(np.median(cpu)) if cpu else None,
                   throughput=B * ismpc.steps_in(cfg) / seconds, com_diff=float(np.max(np.abs(com - reference))),
                   **closed_loop.iteration_stats(out["iterations"], out["status"], out["failed_step"]))
        rows.append(row)
        print(f"{name}: iters mean {row['iters_mean']:.1f}, batch max/step {row['iters_batch_max']:.1f}, "
              f"max {row['iters_max']}, {row['throughput']:,.0f} inst-steps/s, ΔCoM {row['com_diff']:.1e}", flush=True)
    return rows


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--gpu", action="store_true")
    p.add_argument("--B", type=int, default=64)
    p.add_argument("--duration", type=float, default=1.0, help="walk [s]")
    p.add_argument("--variants", nargs="+", default=list(VARIANTS), choices=list(VARIANTS))
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--out", type=Path, default=Path("results/benchmarks/stragglers.md"))
    args = p.parse_args(argv)
    device = jax.devices("gpu")[0] if args.gpu else jax.devices("cpu")[0]
    info = common.machine_info(device, jnp.float32)
    rows = run_all(args.B, args.duration, device, args.variants, args.repeats)
    info["load average at end (1, 5, 15 min)"] = ", ".join(f"{v:.2f}" for v in os.getloadavg())
    base = rows[0]
    body = [[r["variant"], r["B"], r["K"], f"{r['iters_mean']:.1f}", f"{r['iters_batch_max']:.1f}",
             f"{r['iters_batch_max'] / r['iters_mean']:.2f}", r["iters_max"], closed_loop._feasible(r),
             common.format_time(r["seconds"]), common.format_time(r["cpu_seconds"]), f"{r['throughput']:,.0f}",
             common.format_ratio(r["throughput"] / base["throughput"]), f"{r['com_diff']:.1e}"] for r in rows]
    table = common.markdown_table(["variant", "B", "K", "iters mean", "batch max per step", "max / mean", "max",
                                   "solved", "time/call", "CPU time/call (process)", "instance-steps/s", f"vs {base['variant']}", f"max ‖ΔCoM‖ vs {base['variant']} [m]"],
                                  body)
    text = "\n".join(["# Straggler cost of batched closed loops (nao, basic)", "", *common.header_lines(info), "",
                      table, ""])
    print(text)
    common.write_report(args.out, text, dict(info=info, rows=rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())
