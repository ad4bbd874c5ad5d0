"""Shared plumbing of the Ch. 8 planning scripts: plan a Sect. 8.3 world over seeds, check it, draw it.

Config: the hrp4 preset, whose [terrain] section holds the Sect. 8.3 planner settings (α 1, Δz_max 0.08 m,
h 0.02…0.12 m by 0.02 m, map resolution 0.02 m, goal radius 0.5 m, i_max 5000).
"""

from __future__ import annotations

import time

import numpy as np

FOOT_COLOURS = {True: "magenta", False: "cyan"}  # left, right: the thesis's colours


def solve(scenario, cfg, seeds: int = 16):
    """Plan the scenario for seeds 0…seeds−1 in one vmapped call; the lowest solved seed's plan (NumPy), or None.

    Returns (plan dict or None, settings, {compile_s, run_s, solved, seeds}).
    """
    import jax
    import jax.numpy as jnp

    from ismpc_jax.planner import PlannerSettings, plan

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
    one = jax.tree.map(lambda x: np.asarray(x[i]), result)
    n = int(one.count)
    data = {"seed": i, "footsteps": one.footsteps[:n], "is_left": one.is_left[:n], "apex": one.apex[:n],
            "iterations": int(one.iterations), "tree_size": int(one.tree.size),
            "tree_support": one.tree.support[: int(one.tree.size)], "tree_swing": one.tree.swing[: int(one.tree.size)],
            "tree_parent": one.tree.parent[: int(one.tree.size)], "boxes": scenario.boxes,
            "heights": np.asarray(emap.heights), "origin": scenario.origin, "size": scenario.size,
            "goal": scenario.goal}
    return data, settings, info


def check(data, settings) -> list[str]:
    """R1–R3 of the plan by the independent checker (against the boxes)."""
    from ismpc_jax.planner.checker import check_plan

    return check_plan(data["boxes"], data["footsteps"], data["apex"], len(data["footsteps"]), settings.foot_length,
                      settings.foot_width, settings.max_height_step, data["origin"], data["size"])


def sole_corners(pose, length, width):
    """Corners (4, 2) of a sole at (x, y, ·, θ)."""
    c, s = np.cos(pose[3]), np.sin(pose[3])
    local = np.array([[1, 1], [-1, 1], [-1, -1], [1, -1]]) * [length / 2, width / 2]
    return pose[:2] + local @ np.array([[c, s], [-s, c]])


def top_view(ax, data, settings, title):
    """Map heights, tree (midpoints and edges), footsteps and goal disc, seen from above."""
    from matplotlib.patches import Circle, Polygon

    lo, hi = data["origin"], data["origin"] + data["size"]
    image = ax.imshow(data["heights"].T, origin="lower", extent=(lo[0], hi[0], lo[1], hi[1]), cmap="Greys",
                      vmin=min(-0.3, data["heights"].min()), vmax=max(0.4, data["heights"].max()))
    mid = 0.5 * (data["tree_support"][:, :2] + data["tree_swing"][:, :2])
    for v, p in enumerate(data["tree_parent"]):
        if p >= 0:
            ax.plot(*np.stack([mid[p], mid[v]]).T, color="tab:orange", lw=0.3, alpha=0.5)
    for pose, left in zip(data["footsteps"], data["is_left"]):
        ax.add_patch(Polygon(sole_corners(pose, settings.foot_length, settings.foot_width), closed=True, fill=False,
                             edgecolor=FOOT_COLOURS[bool(left)], lw=1.0))
    ax.add_patch(Circle(data["goal"], settings.goal_radius, fill=False, edgecolor="green", lw=1.5))
    ax.set_aspect("equal")
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(title)
    return image


def side_view(ax, data, settings, title):
    """Boxes projected on the x–z plane, the soles and every swing trajectory (s sampled at 201 points)."""
    from matplotlib.patches import Rectangle

    from ismpc_jax.planner import swing_trajectory

    for x0, _, x1, _, top in data["boxes"]:  # raised boxes filled; every box's top drawn (ditch levels overlap)
        if top > 0:
            ax.add_patch(Rectangle((x0, 0.0), x1 - x0, top, color="0.8", zorder=0))
        ax.plot([x0, x1], [top, top], color="0.4", lw=1.0, zorder=0)
    steps, apex = data["footsteps"], data["apex"]
    s = np.linspace(0, 1, 201)
    for j in range(2, len(steps)):
        traj = np.asarray(swing_trajectory(steps[j - 2], steps[j], apex[j], s))
        ax.plot(traj[:, 0], traj[:, 2], color=FOOT_COLOURS[bool(data["is_left"][j])], lw=0.8)
    for pose, left in zip(steps, data["is_left"]):
        half = 0.5 * settings.foot_length * abs(np.cos(pose[3]))
        ax.plot([pose[0] - half, pose[0] + half], [pose[2], pose[2]], color=FOOT_COLOURS[bool(left)], lw=2.5)
    ax.axhline(0.0, color="0.5", lw=0.5)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("z [m]")
    ax.set_title(title)


def describe(name, data, info) -> str:
    """One Markdown-ish line per scenario."""
    if data is None:
        return f"{name}: no plan in {info['seeds']} seeds (run {info['run_s']:.1f} s)"
    z = data["footsteps"][:, 2]
    return (f"{name}: {info['solved']}/{info['seeds']} seeds solved; seed {data['seed']}: {len(z) - 2} steps, "
            f"{data['iterations']} iterations, tree of {data['tree_size']} vertices, footstep heights "
            f"{sorted(set(np.round(z.astype(float), 3).tolist()))}, apexes up to {data['apex'].max():.2f} m "
            f"(compile {info['compile_s']:.1f} s, run {info['run_s']:.1f} s)")


def run_worlds(argv, doc: str, name: str, draw, extra_checks, figsize) -> None:
    """Plan both worlds, check R1–R3 and ``extra_checks(world, data, settings, lines)`` (failures), draw, save, exit."""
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
    fig, axes = plt.subplots(2, 1, figsize=figsize)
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
