"""Compile-time benchmark (issue 16): trace, XLA compile and steady run of the nao closed loop.

Cases, on JAX's default device: ``jax.jit`` of ``closed_loop.summary`` (``ismpc.simulate`` reduced) on the nao preset,
basic scheme and automatic footstep placement (``footstep_placement.automatic = true``), and a ``jax.vmap`` over B = 4
distinct instances (``closed_loop.batch_config``) of the basic scheme. For each: **lower** (tracing to StableHLO), **compile** (XLA: optimisation and one LLVM kernel per
fusion on the CPU), the optimised HLO's **fusion** and **while-loop** counts, and the **run** time of one call (median of
``--repeats`` after a warm-up); the compile is the median of ``--compile-repeats``. Times are process CPU seconds (``time.process_time``, all threads; on a shared machine the
less noisy clock), ``--clock wall`` for wall time. The CoM of instance 0 is kept in the .json, so two runs (two trees)
can be compared for equal results (``--compare OTHER.json``: max |ΔCoM| per case).

Usage::

    PYTHONPATH=. python experiments/benchmarks/compile_time.py            # float32 (JAX's default)
    PYTHONPATH=. python experiments/benchmarks/compile_time.py --x64      # float64

Writes ``results/benchmarks/compile_time_<dtype>.md`` (``--out``) and the raw numbers in a .json beside it.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # as closed_loop.py; must precede numpy and JAX
os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse  # noqa: E402
import json  # noqa: E402
import re  # noqa: E402
import sys  # noqa: E402
from pathlib import Path  # noqa: E402

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

try:
    from experiments.benchmarks import closed_loop, common
except ImportError:  # run as a file without PYTHONPATH
    sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
    from experiments.benchmarks import closed_loop, common

CASES = ("basic", "afp", "basic_b4")


def hlo_counts(text: str) -> dict:
    """Fused kernels (fusion instructions) and while loops of an optimised HLO module's text."""
    ops = re.findall(r"^\s*(?:ROOT )?%\S+ = .*? (fusion|while)\(", text, re.M)  # a tuple type has spaces
    return {"fusions": ops.count("fusion"), "while_loops": ops.count("while")}


def measure(case: str, duration: float, repeats: int, compile_repeats: int) -> dict:
    """Lower, compile (median of ``compile_repeats``) and run one case; seconds on ``common.now``'s clock."""
    scheme = "afp" if case.startswith("afp") else "basic"
    cfg = closed_loop.scheme_config("nao", scheme, duration)
    if case.endswith("_b4"):
        arg, fn = closed_loop.batch_config(cfg, 4, seed=0), closed_loop.batched_summary
    else:
        arg, fn = cfg, closed_loop.summary
    lowers, compiles = [], []
    for _ in range(compile_repeats):
        jax.clear_caches()  # a lowering keeps its executable: trace and compile anew each time
        start = common.now()
        lowered = jax.jit(fn).lower(arg)
        lowered_at = common.now()
        compiled = lowered.compile()
        lowers.append(lowered_at - start)
        compiles.append(common.now() - lowered_at)
    row = dict(case=case, lower=float(np.median(lowers)), compile=float(np.median(compiles)), compile_samples=compiles,
               **hlo_counts(compiled.as_text()))
    seconds, samples, out = common.median_time(compiled, arg, repeats=repeats)
    out = jax.device_get(out)
    row.update(run=seconds, run_samples=samples, K=int(np.shape(out["status"])[-1]),
               iterations_mean=float(np.mean(out["iterations"])), failed_step=np.asarray(out["failed_step"]).tolist(),
               com=np.asarray(out["com"]).tolist())
    print(f"{case}: lower {row['lower']:.2f} s, compile {row['compile']:.2f} s, fusions {row['fusions']}, "
          f"while {row['while_loops']}, run {seconds * 1e3:.1f} ms", flush=True)
    return row


def compare(rows: list[dict], other: Path) -> list[str]:
    """Lines 'case: max |ΔCoM| = …' against another run's .json."""
    theirs = {r["case"]: r for r in json.loads(other.read_text())["rows"]}
    lines = []
    for r in rows:
        if r["case"] in theirs:
            d = np.max(np.abs(np.asarray(r["com"]) - np.asarray(theirs[r["case"]]["com"])))
            lines.append(f"- {r['case']}: max |ΔCoM| against `{other.name}` = {d:.3g} m")
    return lines


def parse_args(argv=None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--x64", action="store_true", help="float64 (default float32)")
    p.add_argument("--cases", nargs="+", default=list(CASES), choices=CASES)
    p.add_argument("--duration", type=float, default=1.0, help="walk length, s (nao: 100 MPC steps per second)")
    p.add_argument("--repeats", type=int, default=5, help="timed calls (median) after one warm-up")
    p.add_argument("--compile-repeats", type=int, default=3, help="traces and XLA compiles of each case (medians)")
    p.add_argument("--clock", default="process", choices=tuple(common.CLOCKS))
    p.add_argument("--out", type=Path, default=None)
    p.add_argument("--compare", type=Path, default=None, help="another run's .json: report max |ΔCoM| against it")
    return p.parse_args(argv)


def main(argv=None) -> None:
    args = parse_args(argv)
    common.use_clock(args.clock)
    if args.x64:
        jax.config.update("jax_enable_x64", True)
    dtype = jnp.float64 if args.x64 else jnp.float32
    out = args.out or Path("results/benchmarks") / f"compile_time_{np.dtype(dtype).name}.md"
    info = common.machine_info(jax.devices()[0], dtype, {"clock": args.clock})  # the default device runs the cases
    rows = [measure(case, args.duration, args.repeats, args.compile_repeats) for case in args.cases]
    info["load average at end (1, 5, 15 min)"] = ", ".join(f"{v:.2f}" for v in os.getloadavg())
    table = common.markdown_table(
        ["case", "K", "lower", "XLA compile (median)", "fusions", "while loops", "run (one call)", "ADMM iters mean"],
        [[r["case"], r["K"], common.format_time(r["lower"]), common.format_time(r["compile"]), r["fusions"],
          r["while_loops"], common.format_time(r["run"]), f"{r['iterations_mean']:.1f}"] for r in rows])
    lines = ["# Compile time of the nao closed loop (issue 16)", "", *common.header_lines(info), "", table, ""]
    if args.compare:
        lines += compare(rows, args.compare) + [""]
    text = "\n".join(lines)
    common.write_report(out, text, {"info": info, "args": {k: str(v) for k, v in vars(args).items()}, "rows": rows})
    print(text)


if __name__ == "__main__":
    main()
