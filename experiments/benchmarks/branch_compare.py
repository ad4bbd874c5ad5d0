"""Two source trees side by side on one device (issue 16): batched closed loops and the cold QP, same run.

Measures, with the ``ismpc_jax`` (and ``experiments.benchmarks``) of whichever tree is first on PYTHONPATH:

* the closed loop (``closed_loop.batched_summary`` on ``closed_loop.batch_config``), nao basic and with
  automatic footstep placement, at each B: compile time (AOT lower + compile), median time of a call,
  instance-steps/s, iterations (mean, the mean over steps of the batch's largest, the largest), the share of
  solved steps, and instance 0's CoM trajectory;
* the cold IS-MPC QP (``qp_solvers.batched_function`` of its default variant on ``qp_solvers.batch_arrays``) at
  C and B: compile, median time, QP/s, iterations (mean, max), solved share;
* ``reference``: instance 0 of each closed loop in float64 on the CPU (run in its own process: x64 is global).

``report`` joins the JSON of two trees (and their float64 references) into one Markdown table with instance 0's
max |ΔCoM| against the float64 reference of its own tree. Used by ``gpu_suite.sh perf``::

    PYTHONPATH=.base python experiments/benchmarks/branch_compare.py reference --out $OUT/perf/main_f64.json
    PYTHONPATH=.base python experiments/benchmarks/branch_compare.py measure --gpu --out $OUT/perf/main.json
    PYTHONPATH=. python experiments/benchmarks/branch_compare.py reference --out $OUT/perf/branch_f64.json
    PYTHONPATH=. python experiments/benchmarks/branch_compare.py measure --gpu --out $OUT/perf/branch.json
    python experiments/benchmarks/branch_compare.py report $OUT/perf/main.json $OUT/perf/branch.json --out $OUT/perf.md

Only names present in both trees are used (``closed_loop``, ``qp_solvers``, ``common``, ``config``, ``ismpc``).
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse  # noqa: E402
import dataclasses  # noqa: E402
import json  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402


def _tree() -> str:
    import ismpc_jax
    return str(Path(ismpc_jax.__file__).resolve().parents[1])


def _cases(args) -> list[tuple[str, float]]:
    return [(scheme, args.duration) for scheme in args.schemes]


def reference(args) -> dict:
    import jax
    jax.config.update("jax_enable_x64", True)
    from experiments.benchmarks import closed_loop
    out = {"tree": _tree(), "com": {}}
    with jax.default_device(jax.devices("cpu")[0]):
        for scheme, duration in _cases(args):
            cfg = closed_loop.scheme_config("nao", scheme, duration)
            res = jax.device_get(jax.jit(closed_loop.summary)(cfg))
            out["com"][scheme] = np.asarray(res["com"], float).tolist()
            print(f"float64 reference {scheme}: statuses {sorted(set(np.asarray(res['status']).tolist()))}", flush=True)
    return out


def _save(args, data: dict) -> None:
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(data))


def measure(args) -> dict:
    import jax
    import jax.numpy as jnp
    from experiments.benchmarks import closed_loop, common, qp_solvers
    from ismpc_jax import config, ismpc
    from ismpc_jax.qp.problem import Status
    device = common.bench_device(args.gpu)
    info = common.machine_info(device, jnp.float32)
    info["tree"] = _tree()
    rows = []
    overrides = dict(item.split("=", 1) for item in args.solver)
    info["solver overrides"] = ", ".join(args.solver) or "none"
    for scheme, duration in _cases(args):
        cfg = closed_loop.scheme_config("nao", scheme, duration)
        cfg = config.override(cfg, {f"solver.{k}": _value(v) for k, v in overrides.items()})
        K = ismpc.steps_in(cfg)
        for B in args.batch_sizes:
            arg = jax.device_put(closed_loop.batch_config(cfg, B, 0), device)
            compiled, compile_s = common.compile_timed(closed_loop.batched_summary, arg)
            seconds, samples, out = closed_loop.timed_calls(compiled, arg, args.repeats, args.budget)
            out = jax.device_get(out)
            row = dict(case=f"closed loop nao {scheme}", B=B, K=K, compile=compile_s, seconds=seconds, samples=samples,
                       throughput=B * K / seconds, com0=np.asarray(out["com"], float).tolist(),
                       **closed_loop.iteration_stats(out["iterations"], out["status"], out["failed_step"]))
            rows.append(row)
            _save(args, dict(info=info, rows=rows))  # a capped run keeps its rows
            print(f"{row['case']} B={B}: compile {compile_s:.1f} s, {row['throughput']:,.0f} inst-steps/s, iters "
                  f"{row['iters_mean']:.1f}/{row['iters_batch_max']:.1f}/{row['iters_max']}, solved {row['solved']:.3f}",
                  flush=True)
            del arg, out, compiled
    if args.qp_batch:
        qargs = qp_solvers.parse_args(["--gpu", "--C", str(args.C)])
        v = qp_solvers.our_variants(qargs)[0]
        v = dataclasses.replace(v, settings=dataclasses.replace(v.settings, **{k: _value(x) for k, x in overrides.items()}))
        fn = qp_solvers.batched_function(v)
        arrays = qp_solvers.batch_arrays(args.C, args.qp_batch, 0, args.workers)
        batch = tuple(jax.device_put(jnp.asarray(arrays[k], jnp.float32), device) for k in ("angles", "weights", "q", "l", "u"))
        compiled, compile_s = common.compile_timed(fn, *batch)
        seconds, samples, sol = common.median_time(compiled, *batch, repeats=args.repeats)
        its, status = np.asarray(sol.iterations), np.asarray(sol.status)
        rows.append(dict(case=f"cold QP C = {args.C} ({v.name})", B=args.qp_batch, K=1, compile=compile_s, seconds=seconds,
                         samples=samples, throughput=args.qp_batch / seconds, iters_mean=float(its.mean()),
                         iters_batch_max=float(its.max()), iters_max=int(its.max()),
                         solved=float(np.mean(status == Status.SOLVED)), status_counts=np.bincount(status).tolist()))
        print(f"cold QP B={args.qp_batch}: compile {compile_s:.1f} s, {args.qp_batch / seconds:,.0f} QP/s, iters "
              f"{its.mean():.1f}/{its.max()}", flush=True)
    return dict(info=info, rows=rows)


def _value(text: str):
    """A solver override's value: int, float, bool or string."""
    for cast in (int, float):
        try:
            return cast(text)
        except ValueError:
            pass
    return {"true": True, "false": False}.get(text.lower(), text)


def _fmt_rate(v: float) -> str:
    return f"{v:.3g}" if v < 1e4 else f"{v:.2e}"


def report(args) -> str:
    args.runs = [p for p in args.runs if Path(p).exists()]  # a run that did not finish has no rows
    runs = [json.loads(Path(p).read_text()) for p in args.runs]
    refs = {}
    for p in args.runs:
        # a variant NAME_x.json of a tree shares that tree's NAME_f64.json
        ref = Path(p).with_name(Path(p).stem.split("_")[0] + "_f64.json")
        refs[p] = json.loads(ref.read_text())["com"] if ref.exists() else {}
    labels = [Path(p).stem for p in args.runs]
    lines = ["# Branch against main, same device call (issue 16)", ""]
    for label, run in zip(labels, runs):
        info = run["info"]
        lines.append(f"- **{label}**: tree `{info['tree']}`, {info['device']}, jax {info['jax']}, {info['date']}, solver "
                     f"overrides: {info.get('solver overrides', 'none')}")
    lines += ["", "| case | B | tree | compile | time/call | throughput (inst-steps/s or QP/s) | vs first | iters mean / "
              "batch max per step / max | solved | instance-0 max ‖ΔCoM‖ vs float64 [m] |", "|" + "---|" * 10]
    base = {(r["case"], r["B"]): r for r in runs[0]["rows"]}
    for key in base:
        for label, run, path in zip(labels, runs, args.runs):
            r = next((r for r in run["rows"] if (r["case"], r["B"]) == key), None)
            if r is None:
                continue
            scheme = r["case"].split()[-1]
            err = "–"
            if "com0" in r and scheme in refs[path]:
                a, b = np.asarray(r["com0"]), np.asarray(refs[path][scheme])
                err = f"{np.max(np.abs(a - b)):.1e}" if a.shape == b.shape else "– (other walk)"
            ratio = r["throughput"] / base[key]["throughput"]
            lines.append(f"| {r['case']} | {r['B']} | {label} | {r['compile']:.1f} s | {r['seconds'] * 1e3:.1f} ms | "
                         f"{_fmt_rate(r['throughput'])} | {ratio:.2f}× | {r['iters_mean']:.1f} / {r['iters_batch_max']:.1f}"
                         f" / {r['iters_max']} | {r['solved']:.1%} | {err} |")
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = p.add_subparsers(dest="command", required=True)
    for name in ("measure", "reference"):
        s = sub.add_parser(name)
        s.add_argument("--gpu", action="store_true")
        s.add_argument("--schemes", nargs="+", default=["basic", "afp"])
        s.add_argument("--duration", type=float, default=1.0, help="closed-loop walk [s]")
        s.add_argument("--batch-sizes", type=int, nargs="+", default=[1024, 16384])
        s.add_argument("--C", type=int, default=100)
        s.add_argument("--qp-batch", type=int, default=32768, help="cold QP batch; 0: skip")
        s.add_argument("--repeats", type=int, default=3)
        s.add_argument("--budget", type=float, default=20.0, help="seconds of timed calls per point")
        s.add_argument("--workers", type=int, default=8)
        s.add_argument("--solver", nargs="*", default=[], metavar="KEY=VALUE",
                       help="solver settings overrides (names of this tree's [solver] section)")
        s.add_argument("--out", type=Path, required=True)
    r = sub.add_parser("report")
    r.add_argument("runs", nargs="+", help="measure JSONs; NAME_f64.json beside NAME.json is its float64 reference")
    r.add_argument("--out", type=Path, required=True)
    args = p.parse_args(argv)
    start = time.perf_counter()
    if args.command == "report":
        text = report(args)
        args.out.write_text(text)
        print(text)
        return 0
    data = reference(args) if args.command == "reference" else measure(args)
    data["wall_s"] = time.perf_counter() - start
    _save(args, data)
    return 0


if __name__ == "__main__":
    sys.exit(main())
