"""Push-recovery map: the largest survivable push against its direction and the gait phase, per scheme.

Each scheme is an MJX experiment config (``--scheme NAME=FILE``, repeatable; default: fixed footsteps,
configs/mjx_nao_push_recovery.toml, against automatic footstep placement, configs/mjx_nao_push_recovery_afp.toml;
both open loop with the observer of Sect. 7.5, so that the MPC learns of the push from the measured CoM and
ZMP). All (direction, phase) instances of a scheme run in one compiled, vmapped rollout; the push force is
bisected per instance between a survived and a fallen value (``--iterations`` rounds). Survival: no fall
and no MPC failure until the end of the run. The push lasts ``mjx.push_duration``; the map reports the
impulse F × duration [N s]. The default grid (4 directions × 2 phases, 5 rounds) is reduced to fit a
loaded 2-core CPU (about 15 min); ``--directions 8 --phases 0 0.25 0.5 0.75 --iterations 6`` is the full one.

Writes results/mjx_push_recovery/{push_map.png, push_map.md, push_map.npz, config_<scheme>.toml}. Exit 1
when some instance survives the upper bracket or the unpushed walk does not survive (the map would be
meaningless), else 0.

    python experiments/mjx_push_recovery.py [--directions 4] [--phases 0.25 0.75] [--iterations 5]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scheme", action="append", metavar="NAME=FILE",
                   help="scheme name and its config (default: 'fixed footsteps'=configs/mjx_nao_push_recovery.toml)")
    p.add_argument("--directions", type=int, default=4, help="push azimuths, evenly spaced from 0 (forward)")
    p.add_argument("--phases", type=float, nargs="+", default=[0.25, 0.75],
                   help="phases of the pushed step (0: its single support starts; ds_end: 1)")
    p.add_argument("--step", type=int, default=3, help="index of the pushed support phase (0: initial double support)")
    p.add_argument("--max-force", type=float, default=None, help="upper bracket [N] (default: 2 m g)")
    p.add_argument("--iterations", type=int, default=5, help="bisection rounds")
    p.add_argument("--out", type=Path, default=ROOT / "results")
    args = p.parse_args(argv)

    import jax
    import numpy as np

    from ismpc_jax.sim import options, plots, rollout

    default = [f"fixed footsteps={ROOT / 'configs' / 'mjx_nao_push_recovery.toml'}",
               f"automatic placement={ROOT / 'configs' / 'mjx_nao_push_recovery_afp.toml'}"]
    schemes = [s.split("=", 1) for s in (args.scheme or default)]
    out = args.out / "mjx_push_recovery"
    out.mkdir(parents=True, exist_ok=True)
    directions = 2 * np.pi * np.arange(args.directions) / args.directions
    phases = np.asarray(args.phases)
    largest, log, problems = {}, [], []
    for name, path in schemes:
        cfg, opts = options.load(path)
        slug = "".join(c if c.isalnum() else "_" for c in name)
        (out / f"config_{slug}.toml").write_text(options.to_toml(cfg, opts))
        opts = options.from_dict({"record": False}, base=opts)
        starts = np.array([rollout.push_time(cfg, args.step, float(ph)) for ph in phases])
        mass = float(cfg.robot.mass)
        lo = np.zeros((phases.size, directions.size))
        hi = np.full_like(lo, args.max_force or 2 * mass * 9.81)
        rb = rollout.robot(cfg.robot.name)  # loaded outside the trace (it is cached)
        run = jax.jit(jax.vmap(lambda o, cfg=cfg: rollout.rollout(rb, cfg, o).summary))
        grid_start = np.broadcast_to(starts[:, None], lo.shape)
        grid_dir = np.broadcast_to(directions[None, :], lo.shape)

        def survives(force):
            # one more instance, unpushed: the map is meaningless unless the plain walk survives
            rows = [(float(f), float(d), float(s)) for f, d, s in zip(force.ravel(), grid_dir.ravel(), grid_start.ravel())]
            batch = options.stack([options.from_dict({"push_force": f, "push_direction": d, "push_start": s}, base=opts)
                                   for f, d, s in rows + [(0.0, 0.0, 0.0)]])
            survived = np.asarray(run(batch).survived)
            return survived[:-1].reshape(force.shape), bool(survived[-1])

        t0 = time.perf_counter()
        top, unpushed = survives(hi)
        if top.any():
            problems.append(f"{name}: {int(top.sum())} instances survive the upper bracket {hi.max():.0f} N; raise --max-force")
        for _ in range(args.iterations):
            mid = (lo + hi) / 2
            ok, walked = survives(mid)
            unpushed &= walked
            lo, hi = np.where(ok, mid, lo), np.where(ok, hi, mid)
        if not unpushed:
            problems.append(f"{name}: the unpushed walk did not survive")
        wall = time.perf_counter() - t0
        duration = float(opts.push_duration)
        largest[name] = lo * duration
        log.append((name, path, wall, duration, starts, float(args.max_force or 2 * mass * 9.81)))
        print(f"{name}: {lo.size} instances × {args.iterations + 1} rollouts in {wall:.0f} s", file=sys.stderr)

    np.savez(out / "push_map.npz", directions=directions, phases=phases,
             **{f"impulse_{''.join(c if c.isalnum() else '_' for c in k)}": v for k, v in largest.items()})
    plots.save(plots.push_map(directions, phases, largest), out / "push_map.png")
    lines = ["# Push-recovery map: largest survivable push impulse [N s]", ""]
    for name, path, wall, duration, starts, bracket in log:
        cfg, _ = options.load(path)
        lines += [f"## {name} ({Path(path).name})", "",
                  f"Robot {cfg.robot.name}, push of {duration} s on the torso in support phase {args.step} "
                  f"(starts {', '.join(f'{s:.3f}' for s in starts)} s for phases {', '.join(f'{p:g}' for p in phases)}); "
                  f"bisection in [0, {bracket:.0f}] N, {args.iterations} rounds (resolution {bracket * duration / 2 ** args.iterations:.3g} N s); "
                  f"{wall:.0f} s wall.", "",
                  "| phase \\ direction [deg] | " + " | ".join(f"{np.degrees(d):.0f}" for d in directions) + " |",
                  "|---|" + "---:|" * directions.size]
        for k, phase in enumerate(phases):
            lines.append(f"| {phase:g} | " + " | ".join(f"{v:.2f}" for v in largest[name][k]) + " |")
        lines.append("")
    lines += [f"Problem: {p}" for p in problems]
    text = "\n".join(lines) + "\n"
    (out / "push_map.md").write_text(text)
    print(text)
    for p in problems:
        print(p, file=sys.stderr)
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
