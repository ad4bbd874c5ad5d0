"""Where a batched ADMM iteration's time goes: device-kernel profile and iteration/check cost split (issue 16).

Two measurements of the structured IS-MPC QP (C = 100, cold, float32) at batch size B:

* **Iteration and check cost** from public solver settings only: the same batch is solved with a tolerance it
  cannot meet, so every instance runs exactly ``max_iter`` iterations, with (max_iter, check_every) =
  (N, 10), (2N, 10) and (2N, 5). With T = a + M·iteration + (M/k)·check, their differences give the seconds of
  one batched ADMM iteration and of one termination check (residuals, certificates, the loop's pass), against
  the bytes a fused iteration would have to move (the roofline floor). (A large check_every is no shortcut: the
  steps between checks are unrolled, and 50 unrolled steps ran 9× slower per step on the CPU.)
* **Kernel profile** (``--trace``): ``jax.profiler`` traces a few calls of the cold solve and, with
  ``--closed-loop``, of the nao closed loop; the device plane's kernels are summed by name (count and time per
  call) and against the wall time of the calls (what is left is launch gaps and host work).

    PYTHONPATH=. python experiments/benchmarks/kernel_profile.py --B 256                       # CPU (no kernels)
    PYTHONPATH=. python experiments/benchmarks/kernel_profile.py --gpu --B 32768 --trace --closed-loop 16384

Writes ``--out`` (.md) and a .json beside it.
"""

from __future__ import annotations

import argparse
import collections
import dataclasses
import glob
import sys
import tempfile
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from experiments.benchmarks import closed_loop, common, qp_solvers  # noqa: E402

DEFAULT_OUT = Path("results/benchmarks/kernel_profile.md")


def _cold_batch(args, device) -> tuple:
    """The qp_solvers family's cold batch (angles, weights, q, l, u), float32 on ``device``."""
    arrays = qp_solvers.batch_arrays(args.C, args.B, 0, args.workers)
    return tuple(jax.device_put(jnp.asarray(arrays[k], jnp.float32), device) for k in ("angles", "weights", "q", "l", "u"))


def iteration_split(args, device) -> dict:
    """Seconds per batched iteration and per termination check, from three fixed-length solves of one batch."""
    base = qp_solvers.our_variants(qp_solvers.parse_args(["--C", str(args.C)]))[0]
    # an unreachable tolerance and no infeasibility detection: every instance runs to max_iter
    unreachable = dict(eps_abs=1e-30, eps_rel=1e-30, eps_primal_infeasible=1e-30, eps_dual_infeasible=1e-30,
                       compaction_levels=0, adaptive_rho=False)
    batch = _cold_batch(args, device)
    N = args.iterations
    out = {}
    for name, (max_iter, check_every) in {"N/10": (N, 10), "2N/10": (2 * N, 10), "2N/5": (2 * N, 5)}.items():
        v = dataclasses.replace(base, settings=dataclasses.replace(base.settings, max_iter=max_iter, check_every=check_every, **unreachable))
        compiled, compile_s = common.compile_timed(qp_solvers.batched_function(v), *batch)
        seconds, samples, sol = common.median_time(compiled, *batch, repeats=args.repeats)
        its = np.asarray(sol.iterations)
        out[name] = dict(seconds=seconds, samples=samples, compile=compile_s, iterations=int(its.max()),
                         iterations_min=int(its.min()))
        print(f"{name}: {seconds * 1e3:.2f} ms (iterations {its.min()}–{its.max()}), compile {compile_s:.1f} s", flush=True)
    check = (out["2N/5"]["seconds"] - out["2N/10"]["seconds"]) / (N / 5)
    iteration = (out["2N/10"]["seconds"] - out["N/10"]["seconds"] - N / 10 * check) / N
    n, m = 2 * args.C, 2 * args.C + 2
    # a fused iteration reads x, z, y, q, l, u and writes x, z, y (float32); the shared V, L stay in cache
    floor_bytes = args.B * 4 * (3 * n + 3 * m + 3 * (n + 2 * m)) / 3
    return dict(runs=out, iteration_s=iteration, check_s=check, floor_bytes=floor_bytes, n=n, m=m)


def _device_planes(data) -> list:
    return [p for p in data.planes if p.name.startswith("/device:")]


def kernel_table(trace_dir: str, calls: int) -> dict:
    """Device kernels of a trace, summed by name: {name: (count per call, µs per call)}, and their total."""
    from jax.profiler import ProfileData
    files = glob.glob(f"{trace_dir}/**/*.xplane.pb", recursive=True)
    if not files:
        return dict(kernels={}, total_us=0.0, count=0, lines={})
    data = ProfileData.from_file(files[0])
    kernels: dict = collections.defaultdict(lambda: [0, 0.0])
    lines: dict = collections.defaultdict(lambda: [0, 0.0])
    for plane in _device_planes(data):
        for line in plane.lines:
            for event in line.events:
                lines[line.name][0] += 1
                lines[line.name][1] += event.duration_ns / 1e3
                if "Stream" in line.name:  # the kernels themselves (other lines are XLA modules and ops)
                    kernels[event.name][0] += 1
                    kernels[event.name][1] += event.duration_ns / 1e3
    kernels = {k: (c / calls, us / calls) for k, (c, us) in kernels.items()}
    total = sum(us for _, us in kernels.values())
    count = sum(c for c, _ in kernels.values())
    return dict(kernels=kernels, total_us=total, count=count,
                lines={k: (c / calls, us / calls) for k, (c, us) in lines.items()})


def traced(fn, arg_tuple, calls: int) -> dict:
    """Kernel table and wall seconds of ``calls`` calls of the compiled ``fn`` (warmed up)."""
    jax.block_until_ready(fn(*arg_tuple))
    with tempfile.TemporaryDirectory() as d:
        with jax.profiler.trace(d):
            start = time.perf_counter()
            for _ in range(calls):
                jax.block_until_ready(fn(*arg_tuple))
            wall = (time.perf_counter() - start) / calls
        table = kernel_table(d, calls)
    table["wall_us"] = wall * 1e6
    return table


def profile_cold(args, device) -> dict:
    v = qp_solvers.our_variants(qp_solvers.parse_args(["--C", str(args.C)]))[0]
    batch = _cold_batch(args, device)
    compiled, _ = common.compile_timed(qp_solvers.batched_function(v), *batch)
    sol = compiled(*batch)
    table = traced(compiled, batch, args.calls)
    table["iterations_max"] = int(np.asarray(sol.iterations).max())
    table["iterations_mean"] = float(np.asarray(sol.iterations).mean())
    return table


def profile_closed_loop(args, device) -> dict:
    cfg = closed_loop.scheme_config("nao", args.scheme, args.duration)
    arg = jax.device_put(closed_loop.batch_config(cfg, args.closed_loop, 0), device)
    compiled, _ = common.compile_timed(closed_loop.batched_summary, arg)
    return traced(compiled, (arg,), 1)


def _table_lines(title: str, table: dict, top: int) -> list[str]:
    lines = [f"### {title}", "",
             f"Wall per call {table['wall_us'] / 1e3:.2f} ms; device kernels {table['count']:.0f} per call, "
             f"{table['total_us'] / 1e3:.2f} ms busy ({table['total_us'] / max(table['wall_us'], 1e-9):.0%} of wall).", ""]
    if "iterations_max" in table:
        lines += [f"Batch's largest iteration count {table['iterations_max']} (mean {table['iterations_mean']:.1f}): "
                  f"{table['count'] / max(table['iterations_max'], 1):.1f} kernels and "
                  f"{table['wall_us'] / max(table['iterations_max'], 1):.1f} µs of wall per iteration of the loop.", ""]
    rows = sorted(table["kernels"].items(), key=lambda kv: -kv[1][1])[:top]
    lines += ["| kernel | count per call | µs per call | µs each | share of busy |", "|---|---|---|---|---|"]
    for name, (count, us) in rows:
        lines.append(f"| `{name[:90]}` | {count:.0f} | {us:.0f} | {us / max(count, 1e-9):.2f} | "
                     f"{us / max(table['total_us'], 1e-9):.1%} |")
    lines += ["", "Device plane lines (events per call, µs per call): " +
              "; ".join(f"{k}: {c:.0f}, {us:.0f}" for k, (c, us) in table["lines"].items()), ""]
    return lines


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--gpu", action="store_true")
    p.add_argument("--B", type=int, default=256, help="cold QP batch")
    p.add_argument("--C", type=int, default=100)
    p.add_argument("--iterations", type=int, default=100, help="N of the iteration/check split")
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--workers", type=int, default=8)
    p.add_argument("--trace", action="store_true", help="profile the cold solve's kernels")
    p.add_argument("--calls", type=int, default=3, help="traced calls of the cold solve")
    p.add_argument("--closed-loop", type=int, default=0, help="also profile the nao basic closed loop at this B")
    p.add_argument("--scheme", default="basic", choices=closed_loop.SCHEMES, help="closed loop's scheme")
    p.add_argument("--duration", type=float, default=1.0)
    p.add_argument("--no-split", action="store_true", help="skip the iteration/check split")
    p.add_argument("--top", type=int, default=25)
    p.add_argument("--out", type=Path, default=DEFAULT_OUT)
    args = p.parse_args(argv)
    device = common.bench_device(args.gpu)
    info = common.machine_info(device, jnp.float32)
    data = dict(info=info)
    lines = ["# Where a batched ADMM iteration's time goes (issue 16)", "", *common.header_lines(info), ""]
    if not args.no_split:
        data["split"] = sp = iteration_split(args, device)
        bandwidth = sp["floor_bytes"] / sp["iteration_s"] / 1e9
        lines += [f"## Iteration and check cost, cold IS-MPC QP, C = {args.C}, B = {args.B}", "",
                  "| solve (max_iter / check_every) | median | iterations |", "|---|---|---|"]
        lines += [f"| {k} (N = {args.iterations}) | {v['seconds'] * 1e3:.2f} ms | {v['iterations']} |" for k, v in sp["runs"].items()]
        lines += ["", f"- one batched ADMM iteration: **{sp['iteration_s'] * 1e6:.1f} µs** "
                  f"({sp['iteration_s'] / args.B * 1e9:.2f} ns per instance); a fused iteration's floor moves "
                  f"{sp['floor_bytes'] / 1e6:.1f} MB, so it runs at {bandwidth:.0f} GB/s of effective bandwidth",
                  f"- one termination check (every 5 iterations by default): **{sp['check_s'] * 1e6:.1f} µs** "
                  f"= {sp['check_s'] / sp['iteration_s']:.2f} iterations", ""]
    if args.trace:
        data["cold"] = profile_cold(args, device)
        lines += _table_lines(f"Kernels of the cold solve (default settings), B = {args.B}", data["cold"], args.top)
    if args.closed_loop:
        data["closed_loop"] = profile_closed_loop(args, device)
        lines += _table_lines(f"Kernels of the nao {args.scheme} closed loop, B = {args.closed_loop}, {args.duration} s",
                              data["closed_loop"], args.top)
    text = "\n".join(lines) + "\n"
    common.write_report(args.out, text, data)
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
