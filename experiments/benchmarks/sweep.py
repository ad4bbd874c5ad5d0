"""Sweep throughput: MPC instance-steps/s against batch size and horizon, per-instance memory, OSQP ratio.

The programs are the sweep engine's own (``sweep.make_program``: jit(vmap(closed_loop)) sharded
over every device of the backend), on the nao preset with distinct instances (random initial
CoM and reference velocity). Compile time is reported apart from the steady state; each
throughput is the median of --repeats timed calls. Per-instance memory comes from XLA's
memory analysis of the compiled program ((arguments + outputs + temporaries) / batch).

The peer: OSQP driving the same closed loop serially on the CPU (one instance after another,
solver set up once per instance and updated with the new bounds at each step, warm-started,
the same tolerances), the rest of the step (footsteps, timeline, QP data, plant) jitted. The
ratio of the best batched rate to OSQP's is printed in the same run.

    python experiments/benchmarks/sweep.py                 # CPU, small sizes (a few minutes here)
    python experiments/benchmarks/sweep.py --gpu           # CUDA GPU: batches up to 65536
    python experiments/benchmarks/sweep.py --batches 1,16,64 --horizons 0.5,1.0 --steps 50

Writes results/benchmarks/sweep/{table.md, results.json, scaling.png}.
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import sys
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from ismpc_jax import config, footsteps, ismpc, lip, sweep
from ismpc_jax._pytree import replace
from ismpc_jax.sweep import put_batch as _put
from ismpc_jax.sweep import materialize

SPEC = """
[sweep]
name = "bench"
base = "nao"
seed = 0
samples = {batch}
chunk_size = {batch}

[config]
simulation.duration = {duration}
mpc.control_horizon = {tc}
mpc.preview_horizon = {tp}
mpc.max_footsteps = {fmax}

[axes."simulation.initial_com[1]"]
uniform = [-0.005, 0.005]
[axes."reference.vx[0]"]
uniform = [0.05, 0.15]
"""


def _spec(batch: int, steps: int, tc: float):
    delta = 0.01  # nao
    tp = 2 * tc
    fmax = int(np.ceil(tp / 0.3)) + 3
    return sweep.loads_spec(SPEC.format(batch=batch, duration=round(steps * delta, 6), tc=tc, tp=tp, fmax=fmax))


def measure(batch: int, steps: int, tc: float, devices, repeats: int) -> dict:
    spec = _spec(batch, steps, tc)
    group = spec.groups()[0]
    B = -(-batch // len(devices)) * len(devices)
    idx = np.arange(batch)
    idx = np.concatenate([idx, np.full(B - batch, batch - 1)])
    b = materialize(spec, group, idx)
    program, sharding, compile_s = sweep.make_program(spec, group, devices, b)
    args = _put(b, sharding, np.dtype(spec.dtype))
    out = program(*args)
    jax.block_until_ready(out)  # warm-up
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = program(*args)
        jax.block_until_ready(out)
        times.append(time.perf_counter() - t0)
    med = statistics.median(times)
    mem = None
    try:
        ma = program.memory_analysis()
        if ma is not None:
            mem = (ma.argument_size_in_bytes + ma.output_size_in_bytes + ma.temp_size_in_bytes) / B
    except Exception:  # noqa: BLE001 - not every backend reports it
        mem = None
    K = ismpc.steps_in(group.cfg)
    o = {k: np.asarray(v)[:batch] for k, v in out.items()}
    return {"batch": batch, "padded": B, "steps": K, "tc": tc, "C": group.cfg.mpc.control_samples,
            "P": group.cfg.mpc.preview_samples, "compile_s": compile_s, "median_s": med, "runs": times,
            "inst_steps_per_s": batch * K / med, "bytes_per_instance": mem,
            "iterations_mean": float(np.mean(o["iterations_mean"])), "feasible": float(np.mean(o["feasible"])),
            "dtype": spec.dtype}


def osqp_closed_loop(instances: int, steps: int, tc: float) -> dict:
    """The same closed loop with OSQP (CPU, serial): rate and the share of time inside OSQP."""
    import osqp
    import scipy.sparse as sp

    from ismpc_jax.timeline import timeline

    spec = _spec(instances, steps, tc)
    group = spec.groups()[0]
    b = materialize(spec, group, np.arange(instances))
    s = group.cfg.solver

    def one(i):
        return jax.tree.map(lambda a: a[i], b.cfg)

    def prepare(cfg):
        return ismpc.prepare(config.cast(cfg))

    @jax.jit
    def qp_data(cfg, model, state):
        cfg = config.cast(cfg)
        C, P, delta = cfg.mpc.control_samples, cfg.mpc.preview_samples, cfg.mpc.sampling_time
        plan = footsteps.plan(cfg, state.gait, state.time, given=None)
        tl = timeline(plan, state.time, delta, P)
        op, q, l, u = ismpc.build_qp(cfg, model, state, tl)
        return q, l, u, plan

    @jax.jit
    def advance(cfg, model, state, u0, plan):
        cfg = config.cast(cfg)
        period = cfg.mpc.period
        new_lip = jax.vmap(lambda st, v: lip.step(st, v, model.eta, period))(state.lip, u0)
        return replace(state, lip=new_lip, gait=footsteps.advance(state.gait, plan, state.time + period),
                       time=state.time + period, step=state.step + 1)

    @jax.jit
    def dense(cfg, model, state):
        cfg = config.cast(cfg)
        C, P, delta = cfg.mpc.control_samples, cfg.mpc.preview_samples, cfg.mpc.sampling_time
        plan = footsteps.plan(cfg, state.gait, state.time, given=None)
        tl = timeline(plan, state.time, delta, P)
        op, _, _, _ = ismpc.build_qp(cfg, model, state, tl)
        return op.dense()

    solve_s, total_s, n_steps, failures = 0.0, 0.0, 0, 0
    # warm-up compile outside the timing
    cfg0 = one(0)
    m0 = prepare(cfg0)
    st0 = ismpc.initial_state(config.cast(cfg0))
    jax.block_until_ready(dense(cfg0, m0, st0))
    for _ in range(3):  # the state's types settle after the first step: compile every variant here
        q, l, u, plan = qp_data(cfg0, m0, st0)
        st0 = advance(cfg0, m0, st0, jnp.asarray(np.zeros(2)), plan)
    jax.block_until_ready(st0.lip)
    compiles = (qp_data._cache_size(), advance._cache_size())
    for i in range(instances):
        cfg = one(i)
        model = prepare(cfg)
        state = ismpc.initial_state(config.cast(cfg))
        Pd, Ad = (np.asarray(m, float) for m in dense(cfg, model, state))
        t_inst = time.perf_counter()
        solver = osqp.OSQP()
        q, l, u, plan = qp_data(cfg, model, state)
        solver.setup(sp.csc_matrix(np.triu(Pd)), np.asarray(q, float), sp.csc_matrix(Ad), np.asarray(l, float),
                     np.asarray(u, float), eps_abs=s.eps_abs, eps_rel=s.eps_rel, max_iter=s.max_iter, rho=s.rho,
                     sigma=s.sigma, alpha=s.alpha, adaptive_rho=True, warm_starting=True, verbose=False, polishing=False)
        C = group.cfg.mpc.control_samples
        for k in range(steps):
            if k:
                q, l, u, plan = qp_data(cfg, model, state)
                solver.update(l=np.asarray(l, float), u=np.asarray(u, float))
            t0 = time.perf_counter()
            res = solver.solve(raise_error=False)
            solve_s += time.perf_counter() - t0
            if res.info.status != "solved":
                failures += 1
                break
            u0 = jnp.asarray([res.x[0], res.x[C]])
            state = advance(cfg, model, state, u0, plan)
            n_steps += 1
        jax.block_until_ready(state.lip)
        total_s += time.perf_counter() - t_inst
    if (qp_data._cache_size(), advance._cache_size()) != compiles:
        raise RuntimeError("the OSQP loop recompiled inside the timed region")
    return {"instances": instances, "steps": n_steps, "total_s": total_s, "solve_s": solve_s,
            "inst_steps_per_s": n_steps / total_s, "solve_only_steps_per_s": n_steps / solve_s, "failures": failures}


def _fmt_bytes(b):
    if b is None:
        return "—"
    for unit in ("B", "KiB", "MiB", "GiB"):
        if b < 1024:
            return f"{b:.1f} {unit}"
        b /= 1024
    return f"{b:.1f} TiB"


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--gpu", action="store_true", help="run on the CUDA GPU(s) instead of the CPU")
    p.add_argument("--batches", default=None, help="comma-separated batch sizes")
    p.add_argument("--horizons", default=None, help="comma-separated control horizons T_c [s] (T_p = 2 T_c)")
    p.add_argument("--steps", type=int, default=None, help="MPC steps per instance")
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--osqp-instances", type=int, default=2)
    p.add_argument("--out", default="results/benchmarks/sweep")
    args = p.parse_args(argv)
    if args.gpu:
        try:
            devices = jax.devices("gpu")
        except RuntimeError as exc:
            print(f"--gpu: no CUDA device ({exc})", file=sys.stderr)
            return 2
        batches = [int(x) for x in (args.batches or "256,1024,4096,16384,65536").split(",")]
        scale_batch = 8192
        steps = args.steps or 200
    else:
        devices = jax.devices("cpu")
        batches = [int(x) for x in (args.batches or "1,4,16,64").split(",")]
        scale_batch = 16
        steps = args.steps or 50
    horizons = [float(x) for x in (args.horizons or "0.5,1.0,2.0").split(",")]
    dev = sweep.device_description(devices)
    print(f"device: {dev['count']} x {', '.join(dev['kinds'])}; jax {jax.__version__}; {platform.processor() or platform.machine()}; "
          f"dtype {'float64' if jax.config.read('jax_enable_x64') else 'float32'}", flush=True)
    rows = []
    for B in batches:
        r = measure(B, steps, 1.0, devices, args.repeats)
        r["series"] = "batch"
        rows.append(r)
        print(f"  batch {B:6d}, T_c 1.0: {r['inst_steps_per_s']:.3g} inst-steps/s (compile {r['compile_s']:.1f} s)", flush=True)
    for tc in horizons:
        if tc == 1.0 and scale_batch in batches:
            continue
        r = measure(scale_batch, steps, tc, devices, args.repeats)
        r["series"] = "horizon"
        rows.append(r)
        print(f"  batch {scale_batch:6d}, T_c {tc}: {r['inst_steps_per_s']:.3g} inst-steps/s", flush=True)
    peer = osqp_closed_loop(args.osqp_instances, steps, 1.0)
    best = max(r["inst_steps_per_s"] for r in rows if r["series"] == "batch")
    lines = [f"Sweep throughput, nao preset, closed loop (sweep engine programs); device: {dev['count']} x "
             f"{', '.join(dev['kinds'])}; jax {jax.__version__}; median of {args.repeats}", "",
             "| series | batch | T_c [s] | C | P | steps | compile [s] | median [s] | instance-steps/s | memory / instance | ADMM it. mean | feasible |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['series']} | {r['batch']} | {r['tc']} | {r['C']} | {r['P']} | {r['steps']} | {r['compile_s']:.1f} | "
                     f"{r['median_s']:.3f} | {r['inst_steps_per_s']:.3g} | {_fmt_bytes(r['bytes_per_instance'])} | "
                     f"{r['iterations_mean']:.1f} | {r['feasible']:.2f} |")
    lines += ["", f"OSQP (CPU, serial, {peer['instances']} instances x {steps} steps, T_c 1.0): "
              f"{peer['inst_steps_per_s']:.3g} instance-steps/s ({peer['solve_only_steps_per_s']:.3g}/s counting only "
              f"the OSQP solves); {peer['failures']} failed.",
              f"Ratio (best batched / OSQP serial): {best / peer['inst_steps_per_s']:.3g}x "
              f"({best / peer['solve_only_steps_per_s']:.3g}x against OSQP's solve time alone)."]
    # projection for a 100,000-instance sweep of the nao preset (10 s at 100 Hz = 1000 steps)
    lines.append(f"At {best:.3g} instance-steps/s, 100,000 nao instances x 1000 steps take {1e8 / best:.3g} s "
                 f"(target on one H100: >= 1e6 instance-steps/s, i.e. <= 100 s).")
    table = "\n".join(lines) + "\n"
    print(table)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "table.md").write_text(table)
    (out / "results.json").write_text(json.dumps({"device": dev, "rows": rows, "osqp": peer}, indent=1, default=float))
    try:
        _plot(rows, peer, out / "scaling.png", dev)
    except ImportError:
        pass
    return 0


def _plot(rows, peer, path, dev):
    from ismpc_jax.sweep.plots import BLACK, CYAN, MAGENTA, pyplot as _pyplot

    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6, 4), constrained_layout=True)
    br = [r for r in rows if r["series"] == "batch"]
    ax.loglog([r["batch"] for r in br], [r["inst_steps_per_s"] for r in br], "o-", color=BLACK, label="batch (T_c 1 s)")
    hr = [r for r in rows if r["series"] == "horizon"]
    if hr:
        ax2 = ax.twiny()
        ax2.loglog([r["P"] for r in hr], [r["inst_steps_per_s"] for r in hr], "s--", color=MAGENTA,
                   label=f"horizon P (batch {hr[0]['batch']})")
        ax2.set_xlabel("preview samples P", color=MAGENTA)
        ax2.legend(loc="lower right", fontsize=7)
    ax.axhline(peer["inst_steps_per_s"], color=CYAN, ls=":", label="OSQP serial (CPU)")
    ax.set_xlabel("batch (instances per call)")
    ax.set_ylabel("MPC instance-steps/s")
    ax.set_title(f"{dev['count']} x {', '.join(dev['kinds'])}", fontsize=9)
    ax.legend(loc="upper left", fontsize=7)
    fig.savefig(path, dpi=130)
    plt.close(fig)


if __name__ == "__main__":
    sys.exit(main())
