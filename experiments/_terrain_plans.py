"""Shared plumbing of the Ch. 8 planning scripts: plan a Sect. 8.3 world over seeds, check it, draw it.

Config: the hrp4 preset, whose [terrain] section holds the Sect. 8.3 planner settings (α 1, Δz_max 0.08 m,
h 0.02…0.12 m by 0.02 m, map resolution 0.02 m, goal radius 0.5 m, i_max 5000).
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np


def solve(scenario, cfg, seeds: int = 16):
    """Plan the scenario for seeds 0…seeds−1 in one vmapped call; the lowest solved seed's plan (NumPy), or None.

    Returns (plan dict or None, settings, {compile_s, run_s, solved, seeds}).
    """
    import jax
    import jax.numpy as jnp

    from ismpc_jax.planner import PlannerSettings, plan
    from ismpc_jax.planner.plots import plan_record

    settings = PlannerSettings.from_config(cfg)
    emap = scenario.elevation_map(float(cfg.terrain.map_resolution))
    fn = jax.jit(jax.vmap(lambda k: plan(emap, scenario.start, scenario.goal, settings, k)))
    keys = jnp.stack([jax.random.key(i) for i in range(seeds)])
    t0 = time.perf_counter()
    compiled = fn.lower(keys).compile()
    t1 = time.perf_counter()
    result = jax.block_until_ready(compiled(keys))
    t2 = time.perf_counter()
    success = np.asarray(result.success)
    info = {"compile_s": t1 - t0, "run_s": t2 - t1, "solved": int(success.sum()), "seeds": seeds}
    if not success.any():
        return None, settings, info
    i = int(np.argmax(success))
    data = plan_record(scenario, emap.heights, jax.tree.map(lambda x: np.asarray(x[i]), result), seed=i)
    return data, settings, info


def check(data, settings) -> list[str]:
    """R1–R3 of the plan by the independent checker (against the boxes)."""
    from ismpc_jax.planner.checker import check_plan

    return check_plan(data["boxes"], data["footsteps"], data["apex"], len(data["footsteps"]), settings.foot_length,
                      settings.foot_width, settings.max_height_step, data["origin"], data["size"])


def walk(data):
    """Walk the plan with the 3-D IS-MPC (configs/hrp4_stairs.toml's gait and MPC) under jit.

    Returns (the walk's config, its ``terrain_walk.box_records``, the margins of ``terrain_walk.walk_margins``, wall s).
    """
    import jax

    from ismpc_jax import config, ismpc, terrain_walk

    cfg = config.load(Path(__file__).resolve().parent.parent / "configs" / "hrp4_stairs.toml")
    walk_cfg = terrain_walk.walk_config(cfg, data["footsteps"], data["is_left"], len(data["footsteps"]), data["apex"])
    t0 = time.perf_counter()
    records = jax.jit(lambda c: ismpc.rollout(c, reduce=terrain_walk.box_records(c)).records)(walk_cfg)
    records = jax.block_until_ready(records)
    return walk_cfg, records, terrain_walk.walk_margins(walk_cfg, records), time.perf_counter() - t0


def closed_loop(world, data, lines, com_height_tolerance: float = 0.03, walked=None) -> list[str]:
    """Failures of the plan's walk (``walk``; or ``walked``, its result): feasible throughout, the ZMP inside (8.1)
    (within 2 mm: the solver's tolerance in float32), the CoM height within ``com_height_tolerance`` [m] of the
    patch under it plus z̄_c. Appends a line of measured margins to ``lines``."""
    walk_cfg, records, m, wall = walk(data) if walked is None else walked
    failed = np.asarray(records.output.failed)
    outcome = ("feasible throughout" if not failed.any() else
               f"FAILED at t = {float(np.asarray(records.output.time)[np.argmax(failed)]):.2f} s")
    lines.append(f"{world}: closed loop {walk_cfg.simulation.duration:g} s, {outcome}; "
                 f"ZMP beyond (8.1) by at most {m['zmp_xy'] * 1e3:+.2f} mm (x, y), {m['zmp_z'] * 1e3:+.2f} mm (z); "
                 f"max |z_c − z_f − z̄_c| {m['com_height'] * 1e3:.1f} mm ({wall:.1f} s)")
    out = [f"{world}: the closed loop fails"] if failed.any() else []
    out += [f"{world}: the ZMP leaves (8.1)"] if max(m["zmp_xy"], m["zmp_z"]) > 2e-3 else []
    return out + ([f"{world}: the CoM height leaves the patches by {m['com_height']:.3f} m"]
                  if m["com_height"] > com_height_tolerance else [])


def describe(name, data, info) -> str:
    """One Markdown-ish line per scenario."""
    if data is None:
        return f"{name}: no plan in {info['seeds']} seeds (run {info['run_s']:.1f} s)"
    z = data["footsteps"][:, 2]
    return (f"{name}: {info['solved']}/{info['seeds']} seeds solved; seed {data['seed']}: {len(z) - 2} steps, "
            f"{data['iterations']} iterations, tree of {data['tree_size']} vertices, footstep heights "
            f"{sorted(set(np.round(z.astype(float), 3).tolist()))}, apexes up to {data['apex'].max():.2f} m "
            f"(compile {info['compile_s']:.1f} s, run {info['run_s']:.1f} s)")


def run_worlds(argv, doc: str, name: str, draw, extra_checks, figsize, columns: int = 1) -> None:
    """Plan both worlds, check R1–R3 and ``extra_checks(world, data, settings, lines)`` (failures), draw, save, exit.

    One row of ``columns`` axes per world; ``draw(fig, ax, world, data, settings)`` gets the row's axis (its array
    when columns > 1). ``extra_checks`` may add arrays to ``data``: they are drawn and saved with the plan."""
    import _common

    args = _common.parse_args(doc.splitlines()[0], "float32", argv)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ismpc_jax import config
    from ismpc_jax.terrain_scenarios import SCENARIOS

    out = _common.results_dir(args.out, name)
    cfg = config.preset("hrp4")
    _common.write_config(out / "config.toml", cfg)
    fig, axes = plt.subplots(2, columns, figsize=figsize, squeeze=False)
    axes = [row[0] if columns == 1 else row for row in axes]
    lines, failures, runs = [], [], {}
    for ax, (world, make) in zip(axes, SCENARIOS.items()):
        data, settings, info = solve(make(), cfg)
        lines.append(describe(world, data, info))
        if data is None:
            failures.append(f"{world}: no plan")
            continue
        failures += [f"{world}: {p}" for p in check(data, settings)] + extra_checks(world, data, settings, lines)
        draw(fig, ax, world, data, settings)
        runs[world] = data
    fig.tight_layout()
    fig.savefig(out / f"{name}.png", dpi=150)
    _common.savez(out / f"{name}.npz", runs)
    _common.finish(not failures, "\n".join(lines), failures)
