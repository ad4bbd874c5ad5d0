"""Issue 13, map 1: the MJX survive/fall map of CoM velocity kicks beside Prop. 4's region, per gait phase.

Runs (or resumes) the sweep configs/sweeps/mjx_feasibility_region.toml (``--reduced``: a CPU-sized copy, fewer
kicks and phases, into results/mjx_feasibility_map_reduced_<kicks>x<kicks>x<phases>; labelled as such), or reads
a finished results folder
(``--results DIR``, e.g. of ``ismpc sweep configs/sweeps/mjx_feasibility_region.toml --out DIR``), then writes
into --out: ``mjx_feasibility_map.png`` (one panel per phase: survived / fell / MPC failed per kick, Prop. 4's
region outlined, ``sim.feasibility_map.draw``) and ``mjx_feasibility_map.md`` (the agreement per phase:
overlap, boundary distances, ``sim.feasibility_map.agreement``).

    python experiments/mjx_feasibility_map.py --reduced --out experiments/results/mjx_feasibility_map_reduced
    python experiments/mjx_feasibility_map.py --results DIR --out experiments/results/mjx_feasibility_map
"""

from __future__ import annotations

import argparse
import re
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SPEC = ROOT / "configs" / "sweeps" / "mjx_feasibility_region.toml"
NOTE = ("The MPC is told of the kick (docs/deviations.md#mjx-kick) and Prop. 4's region is exact for its QP: the last "
        "column gives the share of kicks outside the region whose MPC failed, and in brackets those whose QP failed at "
        "the kick's own step (nan: a results folder without failure times). The disagreement inside the region: the "
        "robot fell, or a later QP failed (Prop. 4 speaks of t_k only). Columns: docs/mjx_models.md#feasibility-map.")


def reduced_spec(kicks: int, phases: list[float]) -> str:
    """The sweep TOML at CPU size: ``kicks`` × ``kicks`` velocities and ``phases`` (of step 3, 3.5 s rollouts, as
    the full sweep); ``base`` made absolute, so that the copy loads from anywhere."""
    text = SPEC.read_text()
    text = text.replace('base = "../nao_robust.toml"', f'base = "{(ROOT / "configs" / "nao_robust.toml").as_posix()}"')
    text = text.replace('name = "mjx_feasibility_region"', 'name = "mjx_feasibility_region_reduced"')
    text = re.sub(r"linspace = \[-0.4, 0.4, 41\]", f"linspace = [-0.4, 0.4, {kicks}]", text)
    text = re.sub(r"values = \[0.0, 0.2, 0.4, 0.6, 0.8, 0.9\]", f"values = {phases}", text)
    text = re.sub(r"chunk_size = \d+", f"chunk_size = {kicks * kicks}", text)
    return text


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--results", type=Path, help="a finished (or partial) results folder of the sweep")
    p.add_argument("--reduced", action="store_true",
                   help="run the CPU-sized copy first (into results/mjx_feasibility_map_reduced_*)")
    p.add_argument("--kicks", type=int, default=8, help="--reduced: kicks per axis")
    p.add_argument("--phases", type=float, nargs="+", default=[0.2, 0.8], help="--reduced: phases of step 3")
    p.add_argument("--out", type=Path, default=ROOT / "experiments" / "results" / "mjx_feasibility_map")
    p.add_argument("--devices", default=None)
    args = p.parse_args(argv)

    import jax

    jax.config.update("jax_enable_x64", True)  # the sweep's dtype
    from ismpc_jax import sweep
    from ismpc_jax.sim import feasibility_map

    args.out.mkdir(parents=True, exist_ok=True)
    wall = None
    if args.reduced:
        text = reduced_spec(args.kicks, args.phases)
        spec = sweep.loads_spec(text, origin=args.out / "reduced.toml")
        start = time.perf_counter()
        folder = ROOT / "results" / f"mjx_feasibility_map_reduced_{args.kicks}x{args.kicks}x{len(args.phases)}"
        results = sweep.run(spec, folder, devices=args.devices, plots=False)
        wall = time.perf_counter() - start
    elif args.results:
        results = sweep.load(args.results)
    else:
        p.error("give --results DIR or --reduced")
    maps = feasibility_map.maps(results)
    title = results.manifest.get("name", "")
    figure = feasibility_map.draw(maps, title=f"MJX kicks vs Prop. 4: {title}")
    figure.savefig(args.out / "mjx_feasibility_map.png", dpi=110)
    table = feasibility_map.table(maps)
    device = ", ".join(sorted({f"{d.platform}:{getattr(d, 'device_kind', '?')}" for d in jax.devices()}))
    lines = [f"# MJX feasibility map ({title})", "",
             f"{results.index.size} rollouts; {'wall time %.0f s (compile included); ' % wall if wall else ''}{device}", "",
             table, "", NOTE]
    (args.out / "mjx_feasibility_map.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
