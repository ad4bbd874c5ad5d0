"""ρ-update rules in float32, A/B in one process: ``solver.rho_update = "osqp"`` against ``"floor_aware"``.

Three workloads (docs/architecture.md#rho-floor):

* ``two_mass``: the two-mass closed loop of tests/test_two_mass.py (configs/nao_two_mass.toml, 1.2 s, a vmapped
  batch over the mass fraction 0, 0.15, 0.3, 0.45), float32 under each rule and a float64 reference (OSQP's rule);
* ``nao``: the nao basic closed loop of the closed-loop benchmark's batch (``closed_loop.batch_config``, B
  instances, 1 s), float32 under each rule; instance 0 also in float64 (OSQP's rule) as the CoM reference
  (issue 16's accuracy rule: within 1e-5 m);
* ``cold``: B cold IS-MPC-shaped QPs (``qp_solvers.instance``, C samples) on the structured operator, vmapped,
  float32 under each rule; the first ``--osqp`` of them against OSQP at 1e-9 with polishing (max |x − x*|).

Per closed-loop run: mean ADMM iterations, the mean over steps of the batch's largest (what a vmapped step costs),
the largest, the steps at the cap (status MAX_ITER or SOLVED_INACCURATE, or iterations = max_iter), statuses,
the share of steps whose ρ moved, max ‖ΔCoM‖ against the float64 reference, and the process CPU time of one call
(median of ``--repeats``; the machine is shared, so CPU time is the steadier number).

    PYTHONPATH=. python experiments/benchmarks/rho_floor.py                      # all three, CPU
    PYTHONPATH=. python experiments/benchmarks/rho_floor.py --sections cold --B 32

Writes ``results/benchmarks/rho_floor.md`` (``--out``) and a .json beside it.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from collections import Counter  # noqa: E402
from pathlib import Path  # noqa: E402

import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)  # float64 references beside the float32 runs

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

try:
    from experiments.benchmarks import closed_loop, common, qp_solvers
except ImportError:  # run as a file without PYTHONPATH
    sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
    from experiments.benchmarks import closed_loop, common, qp_solvers

from ismpc_jax import config, ismpc, qp  # noqa: E402
from ismpc_jax.qp import structured  # noqa: E402
from ismpc_jax.qp.problem import Status  # noqa: E402

RULES = ("osqp", "floor_aware")
FRACTIONS = (0.0, 0.15, 0.3, 0.45)
CAP = (Status.MAX_ITER, Status.SOLVED_INACCURATE)


def _record(acc, state, out, detail):
    """Per step: iterations, status, CoM (x, y), ρ before and after the step's solve, the residuals."""
    sol = detail.solution
    return acc, dict(iterations=out.iterations, status=out.status, com=out.com[:2], rho_in=state.rho,
                     rho_out=detail.next.rho, prim=sol.primal_residual, dual=sol.dual_residual)


def _loop(dtype):
    return jax.jit(jax.vmap(lambda c: ismpc.rollout(c, reduce=_record, init=0, dtype=dtype).records))


def _cpu_time(fn, arg, repeats: int) -> tuple[float, object]:
    """Median process CPU seconds of ``fn(arg)`` (compiled on the first call, which is not timed)."""
    out = jax.block_until_ready(fn(arg))
    samples = []
    for _ in range(repeats):
        start = time.process_time()
        out = jax.block_until_ready(fn(arg))
        samples.append(time.process_time() - start)
    return float(np.median(samples)), jax.device_get(out)


def loop_stats(rec: dict, max_iter: int, reference: np.ndarray | None) -> dict:
    """Figures of a batched closed loop's records (B, K)."""
    it, st = np.asarray(rec["iterations"]), np.asarray(rec["status"])
    attempted = st != Status.SKIPPED
    moved = np.asarray(rec["rho_in"]) != np.asarray(rec["rho_out"])
    row = dict(iters_mean=float(it.mean()), iters_batch_max=float(it.max(axis=0).mean()), iters_max=int(it.max()),
               per_instance_mean=[float(v) for v in it.mean(axis=1)], per_instance_max=[int(v) for v in it.max(axis=1)],
               cap=int(np.sum(np.isin(st, CAP) | (it >= max_iter))),
               statuses={Status(int(k)).name: int(v) for k, v in sorted(Counter(st.ravel().tolist()).items())},
               rho_moved=float(np.mean(moved[attempted])), steps=int(st.size))
    if reference is not None:
        com = np.asarray(rec["com"], float)
        row["com_diff"] = float(np.max(np.abs(com[: reference.shape[0]] - reference)))
        row["com_diff_per_instance"] = [float(v) for v in np.max(np.abs(com[: reference.shape[0]] - reference), axis=(1, 2))]
    return row


def two_mass(args) -> list[dict]:
    cfg = config.override(config.load("configs/nao_two_mass.toml"), {"simulation.duration": args.two_mass_duration})

    def batch_of(rule):
        c = config.override(cfg, {"solver.rho_update": rule})
        return config.stack([config.override(c, {"two_mass.secondary_mass_fraction": f}) for f in FRACTIONS])

    ref = _loop(jnp.float64)(batch_of("osqp"))
    reference = np.asarray(ref["com"], float)
    rows = [dict(workload="two_mass", rule="osqp", dtype="float64", **loop_stats(ref, cfg.solver.max_iter, reference))]
    for rule in RULES:
        cpu, rec = _cpu_time(_loop(jnp.float32), batch_of(rule), args.repeats)
        rows.append(dict(workload="two_mass", rule=rule, dtype="float32", cpu_seconds=cpu,
                         **loop_stats(rec, cfg.solver.max_iter, reference)))
        _print(rows[-1])
    return rows


def nao(args) -> list[dict]:
    cfg = closed_loop.scheme_config("nao", "basic", args.nao_duration)
    one = closed_loop.batch_config(config.override(cfg, {"solver.rho_update": "osqp"}), 1, 0)  # instance 0: ``cfg``
    ref = _loop(jnp.float64)(one)
    reference = np.asarray(ref["com"], float)
    rows = [dict(workload="nao", rule="osqp", dtype="float64", B=1, **loop_stats(ref, cfg.solver.max_iter, reference))]
    for rule in RULES:
        b = closed_loop.batch_config(config.override(cfg, {"solver.rho_update": rule}), args.B, 0)
        cpu, rec = _cpu_time(_loop(jnp.float32), b, args.repeats)
        rows.append(dict(workload="nao", rule=rule, dtype="float32", B=args.B, cpu_seconds=cpu,
                         **loop_stats(rec, cfg.solver.max_iter, reference)))
        _print(rows[-1])
    return rows


def cold(args) -> list[dict]:
    data = qp_solvers.batch_arrays(args.C, args.B, 0, 1)
    base = [np.asarray(data[k], float) for k in ("angles", "weights", "q", "l", "u")]
    refs = []
    for i in range(min(args.osqp, args.B)):
        prob = qp_solvers.instance(args.C, 0, i)
        x_ref, status = _osqp(prob)
        assert status == "solved", (i, status)
        refs.append(x_ref)
    rows = []
    for rule, dtype in [(r, jnp.float32) for r in RULES] + [("osqp", jnp.float64)]:  # float64: what eps 1e-4 gives
        s = qp.Settings(rho_update=rule)
        arrays = [jnp.asarray(a, dtype) for a in base]

        def one(angles, weights, q, l, u):
            op = structured.zmp_operator(angles, qp_solvers.DELTA, weights, s)
            return qp.solve_operator(op, q, l, u, s)

        fn = jax.jit(jax.vmap(one))
        cpu, sol = _cpu_time(lambda a: fn(*a), arrays, args.repeats)
        it, st = np.asarray(sol.iterations), np.asarray(sol.status)
        x = np.asarray(sol.x, float)
        errs = [float(np.max(np.abs(x[i] - r))) for i, r in enumerate(refs)]
        rows.append(dict(workload="cold", rule=rule, dtype=np.dtype(dtype).name, B=args.B, C=args.C, cpu_seconds=cpu,
                         iters_mean=float(it.mean()), iters_max=int(it.max()),
                         cap=int(np.sum(np.isin(st, CAP) | (it >= s.max_iter))),
                         statuses={Status(int(k)).name: int(v) for k, v in sorted(Counter(st.tolist()).items())},
                         osqp_err_max=max(errs) if errs else None, osqp_err_median=float(np.median(errs)) if errs else None,
                         osqp_count=len(errs)))
        _print(rows[-1])
    return rows


def _osqp(prob: dict, eps: float = qp_solvers.REFERENCE_EPS):
    """OSQP at ``eps`` with polishing (the benchmark's reference): (x, status string)."""
    import osqp
    import scipy.sparse as sp

    solver = osqp.OSQP()
    l = np.where(np.isinf(prob["l"]), -1e30, prob["l"])
    u = np.where(np.isinf(prob["u"]), 1e30, prob["u"])
    solver.setup(sp.csc_matrix(np.triu(prob["P"])), prob["q"], sp.csc_matrix(prob["A"]), l, u, eps_abs=eps, eps_rel=eps,
                 polishing=True, max_iter=400000, verbose=False)
    res = solver.solve()
    return res.x, res.info.status


def _print(r: dict) -> None:
    keys = ("workload", "rule", "dtype", "iters_mean", "iters_batch_max", "iters_max", "cap", "statuses", "rho_moved",
            "com_diff", "osqp_err_max", "cpu_seconds")
    print(", ".join(f"{k} {r[k]:.4g}" if isinstance(r.get(k), float) else f"{k} {r[k]}" for k in keys if k in r), flush=True)


def _fmt(v, spec: str = ".1f") -> str:
    return "" if v is None else format(v, spec)


def report(info: dict, rows: list[dict]) -> str:
    lines = ["# ρ-update rules in float32: OSQP's against floor-aware (CPU)", "", *common.header_lines(info), ""]
    loops = [r for r in rows if r["workload"] != "cold"]
    if loops:
        body = [[r["workload"], r["rule"], r["dtype"], r.get("B", len(r["per_instance_mean"])), _fmt(r["iters_mean"]),
                 _fmt(r["iters_batch_max"]), r["iters_max"], r["cap"],
                 ", ".join(f"{k} {v}" for k, v in r["statuses"].items()), f"{r['rho_moved']:.2f}",
                 _fmt(r.get("com_diff"), ".1e"), common.format_time(r.get("cpu_seconds"))] for r in loops]
        lines += [common.markdown_table(["closed loop", "ρ update", "dtype", "B", "iters mean", "batch max per step",
                                         "max", "steps at the cap", "statuses (steps)", "share of steps ρ moved",
                                         "max ‖ΔCoM‖ vs float64 [m]", "CPU time/call (process)"], body), ""]
        for r in loops:
            if r["workload"] == "two_mass":
                lines.append(f"- two_mass {r['rule']} {r['dtype']}: per fraction {FRACTIONS} mean iterations "
                             f"{[round(v, 1) for v in r['per_instance_mean']]}, max {r['per_instance_max']}"
                             + (f", max ‖ΔCoM‖ {[f'{v:.1e}' for v in r['com_diff_per_instance']]}"
                                if r["dtype"] == "float32" else ""))
        lines.append("")
    colds = [r for r in rows if r["workload"] == "cold"]
    if colds:
        body = [[f"{r['rule']} ({r['dtype']})", r["C"], r["B"], _fmt(r["iters_mean"]), r["iters_max"], r["cap"],
                 ", ".join(f"{k} {v}" for k, v in r["statuses"].items()),
                 f"{_fmt(r['osqp_err_max'], '.1e')} ({r['osqp_count']})", _fmt(r["osqp_err_median"], ".1e"),
                 common.format_time(r["cpu_seconds"])] for r in colds]
        lines += [common.markdown_table(["cold QPs, ρ update", "C", "B", "iters mean", "max", "at the cap", "statuses",
                                         "max |x − x_OSQP| (instances)", "median |x − x_OSQP|", "CPU time/call (process)"],
                                        body), ""]
    return "\n".join(lines)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--sections", nargs="+", default=["two_mass", "nao", "cold"], choices=["two_mass", "nao", "cold"])
    p.add_argument("--B", type=int, default=64, help="nao closed-loop batch")
    p.add_argument("--cold-B", type=int, default=256, dest="cold_B")
    p.add_argument("--C", type=int, default=100, help="cold QPs' control horizon")
    p.add_argument("--osqp", type=int, default=32, help="cold QPs compared with OSQP")
    p.add_argument("--nao-duration", type=float, default=1.0, dest="nao_duration")
    p.add_argument("--two-mass-duration", type=float, default=1.2, dest="two_mass_duration")
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--out", type=Path, default=Path("results/benchmarks/rho_floor.md"))
    args = p.parse_args(argv)
    info = common.machine_info(jax.devices("cpu")[0], jnp.float32)
    rows = []
    for name in args.sections:
        if name == "cold":
            rows += cold(argparse.Namespace(**{**vars(args), "B": args.cold_B}))
        else:
            rows += {"two_mass": two_mass, "nao": nao}[name](args)
    info["load average at end (1, 5, 15 min)"] = ", ".join(f"{v:.2f}" for v in os.getloadavg())
    text = report(info, rows)
    print(text)
    common.write_report(args.out, text, dict(info=info, rows=rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())
