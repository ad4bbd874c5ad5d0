"""Coupled loop of two trees in one process (A/B, process CPU time), and raw MJX stepping of the same model, interleaved.

Timings on a shared CPU move with the machine's load; two trees timed in one process, their runs interleaved with
the raw loop's, share it. The other tree's package is imported under another name: a copy of its ``ismpc_jax/``
folder as ``ismpc_jax_main/`` with its imports renamed, in the folder ``--other``::

    git archive main | tar -x -C BASE && mkdir OTHER && cp -r BASE/ismpc_jax OTHER/ismpc_jax_main
    grep -rl ismpc_jax OTHER/ismpc_jax_main | xargs sed -i 's/\\bismpc_jax\\b/ismpc_jax_main/g'
    python experiments/benchmarks/mjx_coupled_ab.py --other OTHER --batch 8 64 --periods 10 --repeats 5

Both trees run configs/mjx_nao_walk.toml with ``mjx.record = false`` and ``mjx.ideal_zmp = false`` (as
mjx_coupled.py), the same batch of small pushes; the raw loop is mjx_coupled.py's (constant targets, this tree).
Prints one Markdown row per B: medians of ``--repeats`` interleaved runs (process CPU, and wall), the ratios, and
the largest difference of the two trees' summaries.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
HEADER = ("| B | periods × substeps | raw [ms CPU] | main coupled [ms CPU] | this tree coupled [ms CPU] | main coupled/raw | "
          "this tree coupled/raw | main / this tree | wall raw / main / this tree [ms] | fallen / MPC failed | "
          "largest summary difference |\n|---:|---|---:|---:|---:|---:|---:|---:|---|---|---:|")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--other", type=Path, required=True, help="folder holding the other tree's package as ismpc_jax_main/")
    p.add_argument("--batch", type=int, nargs="+", default=[8, 64])
    p.add_argument("--periods", type=int, default=10)
    p.add_argument("--repeats", type=int, default=5)
    args = p.parse_args(argv)
    sys.path.insert(0, str(args.other.resolve()))
    import jax

    jax.config.update("jax_platforms", "cpu")
    import jax.numpy as jnp
    import numpy as np
    from mujoco import mjx

    import ismpc_jax
    import ismpc_jax_main

    print(f"this tree: {ismpc_jax.__file__}; main: {ismpc_jax_main.__file__}", flush=True)

    def setup(pkg):
        mod = lambda name: __import__(f"{pkg}.{name}", fromlist=["_"])  # noqa: E731
        options, rollout = mod("sim.options"), mod("sim.rollout")
        cfg, opts = options.load(ROOT / "configs" / "mjx_nao_walk.toml")
        opts = options.from_dict({"record": False, "ideal_zmp": False}, base=opts)
        return options, rollout, mod("sim.controller"), mod("_pytree").replace, cfg, opts, rollout.robot(cfg.robot.name)

    trees = {name: setup(name) for name in ("ismpc_jax_main", "ismpc_jax")}
    options, rollout, controller, _, cfg, opts, rb = trees["ismpc_jax"]
    n_sub, dtype = options.substeps(cfg, opts), rb.model.body_mass.dtype
    env_steps = args.periods * n_sub

    def batch_of(replace, o, B):
        rng = np.random.default_rng(B)  # mjx_coupled.py's batch
        b = jax.tree.map(lambda x: np.broadcast_to(np.asarray(x, dtype), (B,) + np.shape(x)), o)
        return replace(b, push_force=rng.uniform(0, 2, B).astype(dtype), push_start=rng.uniform(0, 0.1, B).astype(dtype),
                       push_direction=rng.uniform(-np.pi, np.pi, B).astype(dtype))

    def raw(opts_b):  # mjx_coupled.py's raw loop
        def one(o):
            m = rollout.instance_model(rb, o)
            half = float(cfg.gait.coronal_distance) / 2
            ref = controller.References(
                com=jnp.array([0.0, 0.0, float(cfg.robot.com_height)], dtype), zmp=jnp.zeros(2, dtype),
                soles=jnp.array([[0.0, half, 0.0], [0.0, -half, 0.0]], dtype), sole_yaws=jnp.zeros(2, dtype),
                torso_yaw=jnp.zeros((), dtype), support_side=jnp.zeros((), dtype), double_support=jnp.asarray(True),
                transfer=jnp.zeros((), dtype))
            posture = controller.joint_targets(rb.geometry, ref, controller.flat_floor(dtype), None, 8)
            data = mjx.make_data(m).replace(qpos=posture.qpos.astype(dtype), ctrl=posture.qpos[7:].astype(dtype))
            return jax.lax.scan(lambda d, _: (mjx.step(m, d), None), data, None, length=env_steps)[0].qpos

        return jax.vmap(one)(opts_b)

    print(HEADER, flush=True)
    for B in args.batch:
        fns, inputs, outs = {}, {}, {}
        for name, (_, r, _, replace, c, o, robot) in trees.items():
            inputs[name] = batch_of(replace, o, B)
            fns[name] = jax.jit(jax.vmap(lambda x, r=r, robot=robot, c=c: r.rollout(robot, c, x, steps=args.periods).summary))
        inputs["raw"], fns["raw"] = inputs["ismpc_jax"], jax.jit(raw)
        for name in fns:
            p0, w0 = time.process_time(), time.perf_counter()
            outs[name] = jax.block_until_ready(fns[name](inputs[name]))
            print(f"B={B} {name}: first call (compile + run) {time.process_time() - p0:.0f} s CPU, "
                  f"{time.perf_counter() - w0:.0f} s wall", file=sys.stderr, flush=True)
        cpu, wall = {n: [] for n in fns}, {n: [] for n in fns}
        for _ in range(args.repeats):  # interleaved: the machine's load falls on all three alike
            for name in fns:
                p0, w0 = time.process_time(), time.perf_counter()
                jax.block_until_ready(fns[name](inputs[name]))
                cpu[name].append(time.process_time() - p0)
                wall[name].append(time.perf_counter() - w0)
        c = {n: statistics.median(v) for n, v in cpu.items()}
        w = {n: statistics.median(v) for n, v in wall.items()}
        a, b = outs["ismpc_jax_main"], outs["ismpc_jax"]
        gap = max(float(np.max(np.abs(np.asarray(getattr(a, k), float) - np.asarray(getattr(b, k), float))))
                  for k in a.__dataclass_fields__)
        print(f"| {B} | {args.periods} × {n_sub} | {c['raw'] * 1e3:.0f} | {c['ismpc_jax_main'] * 1e3:.0f} | "
              f"{c['ismpc_jax'] * 1e3:.0f} | {c['raw'] / c['ismpc_jax_main']:.1%} | {c['raw'] / c['ismpc_jax']:.1%} | "
              f"{c['ismpc_jax_main'] / c['ismpc_jax']:.2f}× | {w['raw'] * 1e3:.0f} / {w['ismpc_jax_main'] * 1e3:.0f} / "
              f"{w['ismpc_jax'] * 1e3:.0f} | {int(np.sum(b.fallen))} / {int(np.sum(b.mpc_failed))} | {gap:.1e} |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
