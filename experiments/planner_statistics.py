"""Beyond the thesis: batched planning statistics on both Sect. 8.3 worlds, success rate and plan length vs i_max.

For each world, one vmapped call plans ``--seeds`` seeds (keys 0…seeds−1) with i_max = ``--iterations``. A plan
is deterministic for its key and Algorithm 1 with a smaller i_max runs the same first iterations, so the seed
solved at iteration i counts as solved for every i_max ≥ i: one call gives the whole curve.

Writes results/planner_statistics/{planner_statistics.md, planner_statistics.npz, planner_statistics.png} and
prints the Markdown (machine, JAX version, device, compile and run wall times).

Run: ``python experiments/planner_statistics.py [--seeds 1000] [--iterations 1500] [--out results]``.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _common  # noqa: E402

NAME = "planner_statistics"


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=1000)
    parser.add_argument("--iterations", type=int, default=1500, help="i_max of the run (the curve's end)")
    parser.add_argument("--out", type=Path, default=_common.ROOT / "results")
    args = parser.parse_args(argv)
    import jax
    import jax.numpy as jnp
    import matplotlib
    import numpy as np

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ismpc_jax import config
    from ismpc_jax.planner import PlannerSettings, plan
    from ismpc_jax.terrain_scenarios import SCENARIOS

    out = _common.results_dir(args.out, NAME)
    cfg = config.preset("hrp4")
    settings = PlannerSettings.from_config(cfg, max_iterations=args.iterations)
    checkpoints = sorted({int(round(args.iterations * f)) for f in (0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.8, 1.0)})
    keys = jnp.stack([jax.random.key(i) for i in range(args.seeds)])
    rows, arrays = [], {}
    fig, ax = plt.subplots(figsize=(6, 4))
    for name, make in SCENARIOS.items():
        sc = make()
        emap = sc.elevation_map(float(cfg.terrain.map_resolution))

        def stats(key, emap=emap, sc=sc):
            r = plan(emap, sc.start, sc.goal, settings, key)
            return r.success, r.iterations, r.count - 2, r.tree.size

        fn = jax.jit(jax.vmap(stats))
        t0 = time.perf_counter()
        compiled = fn.lower(keys).compile()
        t1 = time.perf_counter()
        success, iterations, steps, size = map(np.asarray, jax.block_until_ready(compiled(keys)))
        t2 = time.perf_counter()
        arrays.update({f"{name}__success": success, f"{name}__iterations": iterations, f"{name}__steps": steps,
                       f"{name}__tree_size": size})
        grid = np.arange(1, args.iterations + 1)
        rate = (success[None, :] & (iterations[None, :] <= grid[:, None])).mean(axis=1)
        ax.plot(grid, rate, label=name)
        for i_max in checkpoints:
            solved = success & (iterations <= i_max)
            n = steps[solved]
            length = f"{np.median(n):.0f} ({np.percentile(n, 10):.0f}–{np.percentile(n, 90):.0f})" if n.size else "–"
            rows.append(f"| {name} | {i_max} | {solved.mean():.3f} | {length} |")
        rows.append(f"| {name} | wall time | compile {t1 - t0:.1f} s, run {t2 - t1:.1f} s "
                    f"({args.seeds * args.iterations / (t2 - t1):.0f} instance-iterations/s) | |")
    ax.set_xlabel("i_max")
    ax.set_ylabel("success rate")
    ax.set_title(f"{args.seeds} seeds per world")
    ax.legend()
    fig.tight_layout()
    fig.savefig(out / f"{NAME}.png", dpi=150)
    np.savez(out / f"{NAME}.npz", **arrays)
    machine = (f"{platform.processor() or platform.machine()}, {os.cpu_count()} CPUs visible, "
               f"affinity {len(os.sched_getaffinity(0))} core(s); JAX {jax.__version__} on {jax.devices()[0].device_kind}; "
               f"float32")
    text = "\n".join([
        "# Tree footstep planner: batched statistics (Sect. 8.3 worlds)", "",
        f"Machine: {machine}.", f"Seeds 0…{args.seeds - 1} per world, one vmapped call per world, i_max = {args.iterations}; "
        "the planner settings of Sect. 8.3 (hrp4 preset). A seed counts as solved at i_max when it reached the goal "
        "within i_max iterations (plans are deterministic per key).", "",
        "| world | i_max | success rate | steps: median (10th–90th percentile) |", "|---|---|---|---|", *rows, ""])
    (out / f"{NAME}.md").write_text(text)
    print(text)


if __name__ == "__main__":
    main()
