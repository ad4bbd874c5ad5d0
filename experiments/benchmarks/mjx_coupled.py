"""Throughput of the coupled loop (IS-MPC + IK + MJX) against raw MJX stepping of the same model, same run.

Environment steps are physics steps: an instance advances ``periods × substeps`` of them per run. The
coupled loop is ``sim.rollout.rollout`` with ``mjx.record = false`` (summary only), vmapped over B
instances; the raw loop is a vmapped ``lax.scan`` of ``mjx.step`` over the same per-instance models from
the same standing posture with constant joint targets. Compile time is measured separately (lower +
compile); the steady state is the median of ``--repeats`` runs. Target (issue 7): at B >= 1024 on a GPU,
coupled >= 50 % of raw (the MPC and IK cost at most 1x raw stepping).

    python experiments/benchmarks/mjx_coupled.py                      # CPU, B = 1, 8, 64
    python experiments/benchmarks/mjx_coupled.py --gpu                # CUDA, B = 1024, 4096, 64, 1 (in that order)
    python experiments/benchmarks/mjx_coupled.py --robot hrp4 --batch 1 16

Each batch size is compiled twice (raw, coupled), so compile time dominates short runs: the GPU
defaults (4 batch sizes, 50 MPC periods, 3 repeats) and ``--budget`` (default 240 s on the GPU) keep
the whole run within about 5 minutes; a batch size that would not fit in what is left of the budget
is skipped and listed as such. Rows are printed as they complete, and the Markdown table
(results/benchmarks/mjx_coupled[_gpu].md) is rewritten after every row, so an interrupted run keeps
what it measured.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
CONFIGS = {"nao": ROOT / "configs" / "mjx_nao_walk.toml", "hrp4": ROOT / "configs" / "mjx_hrp4_walk.toml"}


def parse(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--gpu", action="store_true", help="run on a CUDA GPU (JAX with CUDA); default CPU")
    p.add_argument("--robot", choices=tuple(CONFIGS), default="nao")
    p.add_argument("--batch", type=int, nargs="+", help="batch sizes (default CPU: 1 8 64; GPU: 1 64 1024 4096)")
    p.add_argument("--periods", type=int, default=None, help="MPC periods per run (default CPU 20, GPU 50)")
    p.add_argument("--repeats", type=int, default=None, help="timed runs per batch size (default CPU 5, GPU 3)")
    p.add_argument("--budget", type=float, default=None,
                   help="wall-time budget [s] for all batch sizes (default: none on the CPU, 240 on the GPU)")
    p.add_argument("--set", action="append", metavar="SECTION.KEY=VALUE",
                   help="override a setting of the walk config (repeatable), e.g. mjx.ideal_zmp=true")
    p.add_argument("--out", type=Path, default=None, help="Markdown file (default results/benchmarks/mjx_coupled[_gpu].md)")
    return p.parse_args(argv)


def machine(jax, device) -> str:
    import mujoco

    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return (f"device: {device.device_kind} ({device.platform}); host CPU: {cpu}, {os.cpu_count()} logical cores; "
            f"Python {platform.python_version()}, JAX {jax.__version__}, MuJoCo/MJX {mujoco.__version__}")


def main(argv=None) -> int:
    args = parse(argv)
    import jax

    jax.config.update("jax_platforms", "cuda" if args.gpu else "cpu")
    try:
        device = jax.devices()[0]
    except Exception as exc:  # noqa: BLE001 - RuntimeError, or an AssertionError from JAX when no backend initialised
        print(f"mjx_coupled: no {'CUDA GPU' if args.gpu else 'CPU'} device for JAX ({exc}); for --gpu install "
              "jax[cuda12] on a machine with an NVIDIA GPU", file=sys.stderr)
        return 2
    import jax.numpy as jnp
    import numpy as np
    from mujoco import mjx

    from ismpc_jax._pytree import replace
    from ismpc_jax.sim import controller, options, rollout

    # on the GPU the target sizes (B >= 1024) come first, so that the budget never skips them
    batches = args.batch or ([1024, 4096, 64, 1] if args.gpu else [1, 8, 64])
    periods = args.periods or (50 if args.gpu else 20)
    repeats = args.repeats or (3 if args.gpu else 5)
    budget = args.budget if args.budget is not None else (240.0 if args.gpu else float("inf"))
    out_path = args.out or ROOT / "results" / "benchmarks" / f"mjx_coupled{'_gpu' if args.gpu else ''}.md"
    out_path.parent.mkdir(parents=True, exist_ok=True)
    from ismpc_jax.sim import cli

    cfg, opts = options.load(CONFIGS[args.robot])
    # the control loop only: no recording, and no ideal-ZMP measurement unless the inner loop needs its inverse
    # dynamics anyway (mjx.inner_loop = "feedforward") or --set asks for it
    opts = options.from_dict({"record": False, "ideal_zmp": False}, base=opts)
    changes = cli.parse_changes(args.set)
    if changes:
        cfg, opts = options.override(cfg, opts, changes)
    rb = rollout.robot(cfg.robot.name)
    n_sub = options.substeps(cfg, opts)
    env_steps = periods * n_sub
    dtype = rb.model.body_mass.dtype

    def coupled(opts_b):
        return jax.vmap(lambda o: rollout.rollout(rb, cfg, o, steps=periods).summary, in_axes=0)(opts_b)

    def raw(opts_b):
        def one(o):
            m = rollout.instance_model(rb, o)
            # the rollout's initial standing posture, held by constant targets
            ik_ref = controller.References(
                com=jnp.array([0.0, 0.0, float(cfg.robot.com_height)], dtype),
                zmp=jnp.zeros(2, dtype),
                soles=jnp.array([[0.0, float(cfg.gait.coronal_distance) / 2, 0.0], [0.0, -float(cfg.gait.coronal_distance) / 2, 0.0]], dtype),
                sole_yaws=jnp.zeros(2, dtype), torso_yaw=jnp.zeros((), dtype), support_side=jnp.zeros((), dtype),
                double_support=jnp.asarray(True), transfer=jnp.zeros((), dtype))
            floor = controller.flat_floor(dtype)
            posture = controller.joint_targets(rb.geometry, ik_ref, floor, None, 8)
            data = mjx.make_data(m).replace(qpos=posture.qpos.astype(dtype), ctrl=posture.qpos[7:].astype(dtype))
            data = jax.lax.scan(lambda d, _: (mjx.step(m, d), None), data, None, length=env_steps)[0]
            return data.qpos

        return jax.vmap(one)(opts_b)

    def table(rows, skipped) -> str:
        lines = [
            f"# MJX coupled loop vs raw MJX ({'GPU' if args.gpu else 'CPU'})",
            "",
            machine(jax, device),
            "",
            f"Robot {cfg.robot.name} ({CONFIGS[args.robot].name}): MPC period {cfg.mpc.period} s, C = {cfg.mpc.control_samples}, "
            f"physics timestep {opts.timestep} s ({n_sub} substeps), {periods} MPC periods = {env_steps} env-steps per instance "
            f"per run, dtype {jnp.dtype(dtype).name}, IK iterations {opts.ik_iterations}, inner loop {opts.inner_loop}, "
            f"ideal-ZMP measurement {'on' if opts.ideal_zmp else 'off'}. Median of {repeats} runs; "
            "compile (lower + compile) timed separately. Coupled/raw is the throughput ratio (target >= 50 % at B >= 1024 on a GPU).",
            "",
            "| B | raw env-steps/s | coupled env-steps/s | coupled/raw | raw run [ms] | coupled run [ms] | raw compile [s] | coupled compile [s] | MPC failed / fallen |",
            "|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
        ]
        for r in sorted(rows, key=lambda r: r["B"]):
            lines.append(f"| {r['B']} | {r['raw']:.3g} | {r['coupled']:.3g} | {r['ratio']:.1%} | {r['raw_ms']:.1f} | "
                         f"{r['coupled_ms']:.1f} | {r['raw_compile']:.1f} | {r['coupled_compile']:.1f} | {r['failed']} / {r['fallen']} |")
        if skipped:
            lines += ["", f"Skipped for the time budget ({budget:.0f} s): B = {', '.join(map(str, skipped))}."]
        return "\n".join(lines) + "\n"

    rows, skipped = [], []
    began, last_cost = time.perf_counter(), 0.0
    for B in batches:
        elapsed = time.perf_counter() - began
        # the next batch costs at least what the last one did (compiles dominate; runs grow with B)
        if rows and elapsed + 1.5 * last_cost > budget:
            skipped.append(B)
            print(f"B={B}: skipped (budget {budget:.0f} s, {elapsed:.0f} s used)", file=sys.stderr, flush=True)
            continue
        batch_began = time.perf_counter()
        # instances differ (small pushes at different times), so the batch is not B copies of one problem
        rng = np.random.default_rng(B)
        batch = jax.tree.map(lambda x: np.broadcast_to(np.asarray(x, dtype), (B,) + np.shape(x)), opts)
        batch = replace(batch, push_force=rng.uniform(0, 2, B).astype(dtype), push_start=rng.uniform(0, 0.1, B).astype(dtype),
                        push_direction=rng.uniform(-np.pi, np.pi, B).astype(dtype))
        batch = jax.device_put(batch, device)
        result = {}
        for name, fn in (("raw", raw), ("coupled", coupled)):
            t0 = time.perf_counter()
            compiled = jax.jit(fn).lower(batch).compile()
            compile_s = time.perf_counter() - t0
            jax.block_until_ready(compiled(batch))  # warm-up
            times = []
            for _ in range(repeats):
                t0 = time.perf_counter()
                out = jax.block_until_ready(compiled(batch))
                times.append(time.perf_counter() - t0)
            median = statistics.median(times)
            result[name] = dict(compile=compile_s, median=median, rate=B * env_steps / median, out=out)
        summary = result["coupled"]["out"]
        rows.append(dict(B=B, raw=result["raw"]["rate"], coupled=result["coupled"]["rate"],
                         ratio=result["coupled"]["rate"] / result["raw"]["rate"],
                         raw_ms=1e3 * result["raw"]["median"], coupled_ms=1e3 * result["coupled"]["median"],
                         raw_compile=result["raw"]["compile"], coupled_compile=result["coupled"]["compile"],
                         failed=int(np.sum(np.asarray(summary.mpc_failed))), fallen=int(np.sum(np.asarray(summary.fallen)))))
        r = rows[-1]
        last_cost = time.perf_counter() - batch_began
        print(f"B={B}: raw {r['raw']:.3g} env-steps/s, coupled {r['coupled']:.3g} ({r['ratio']:.1%}); "
              f"compile raw {r['raw_compile']:.0f} s, coupled {r['coupled_compile']:.0f} s; {last_cost:.0f} s for this B",
              file=sys.stderr, flush=True)
        out_path.write_text(table(rows, skipped))

    text = table(rows, skipped)
    print(text)
    out_path.write_text(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
