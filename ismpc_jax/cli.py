"""`ismpc` command line: thin, it parses arguments and calls the library.

* ``ismpc walk --config FILE [--duration S] [--out DIR] [--dtype float32|float64]`` runs the closed loop
  of a config, its ``[disturbance]`` on the plant, and writes DIR/walk.npz (``ismpc.to_numpy``), DIR/config.toml (the resolved config),
  DIR/top_view.png and DIR/time_series.png, then prints a summary. DIR defaults to
  results/<config file stem>. With ``[footsteps] mode = "planned"`` it first plans the ``[terrain]`` world
  (``terrain_walk``: key simulation.seed, R1–R3 checked) and walks the plan for its own duration; no plan: exit 1.
* ``ismpc plan --config FILE [--out DIR]`` plans the footsteps of the config's ``[terrain]`` world (key
  simulation.seed), checks R1–R3, writes DIR/plan.npz (``planner.plots.plan_record`` and the checker's
  problems), DIR/config.toml, DIR/top_view.png and DIR/side_view.png; exit 1 when no checked plan reached the goal.
* ``ismpc demo [--duration S] [--out DIR] [--dtype ...]`` does the same on the embedded HRP-4 preset
  (the Ch. 10 L-walk, 10 s); DIR defaults to results/demo.
* ``ismpc simulate --config FILE --out DIR`` and ``ismpc render --out FILE.gif|.mp4`` couple IS-MPC to an MJX
  humanoid and render a rollout (``ismpc_jax.sim.cli``).

* ``ismpc tune CONFIG [--out DIR] [--steps N] [--batch B] [--seed S]`` tunes the restriction slope r
  by gradient (``ismpc_jax.tune``; float64) and writes config.toml, tune.toml, history.npz,
  summary.json, tune.md and tune.png under DIR (default results/<config stem>). With
  ``--target-failure ε [--confidence 1−β] [--certify-draws N] [--certify-rounds R]`` it tunes the
  chance-constrained objective and certifies the result on fresh draws (DIR/result.json); exit 1
  when the verdict is ``not certified``.

Only what the user passes is overridden (``--duration`` sets ``simulation.duration``). A config is a
file or a preset name (``ismpc walk --config nao``). Before anything is traced, the run's memory is
estimated (``ismpc_jax.memory``) and refused above the limit. Every error is one line
``ismpc: error: ...`` with its own exit status (``ismpc_jax.exit_codes``, printed by ``--help``):
0 ok, 1 the gait's QP failed during the run (the results are written), 2 usage or config error,
3 output error, 4 memory, 5 damaged results folder, 6 missing system facility, 70 a bug (traceback).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from ismpc_jax.exit_codes import EPILOG, ExitCode, HelpFormatter, OutputError, add_memory_limit, prepare_output, subcommand
from ismpc_jax.exit_codes import run as run_command

__all__ = ["main", "build_parser", "walk", "plan_command", "summary"]


def summary(data, cfg, timing: dict[str, float], source: str) -> str:
    """A short report of a run: feasibility, distance walked, CoM-ZMP deviation, solver iterations, speed."""
    import numpy as np

    from ismpc_jax import schemes
    from ismpc_jax.qp import Status

    K = len(data["time"])
    k_fail = int(data["failed_step"])
    n = K if k_fail < 0 else k_fail + 1
    com = np.asarray(data["com"])[:n, :2]
    path = float(np.sum(np.linalg.norm(np.diff(com, axis=0), axis=1)))
    net = com[-1] - com[0]
    dev = np.max(np.abs(com - np.asarray(data["zmp"])[:n, :2]), axis=0)  # a 3-D run: x, y
    solved = np.asarray(data["iterations"])[: n if k_fail < 0 else k_fail]
    m = cfg.mpc
    lines = [
        f"ismpc: {source}: robot {cfg.robot.name}, scheme {schemes.scheme_name(cfg)}, tail {m.tail}, "
        f"{cfg.simulation.duration:g} s = {K} MPC steps of {m.period * 1e3:g} ms (T_c {m.control_horizon:g} s, T_p {m.preview_horizon:g} s)",
        ("  feasible throughout" if k_fail < 0 else
         f"  FAILED at t = {float(data['time'][k_fail]):.3f} s (step {k_fail}, QP status "
         f"{Status(int(data['status'][k_fail])).name}); the state is frozen from there"),
        f"  distance walked: CoM path {path:.3f} m, net ({net[0]:+.3f}, {net[1]:+.3f}) m; "
        f"max |x_c − x_z| {dev[0]:.4f} m, |y_c − y_z| {dev[1]:.4f} m",
        (f"  solver iterations: mean {np.mean(solved):.1f}, max {int(np.max(solved))}" if solved.size else
         "  solver iterations: none solved"),
        f"  compile {timing['compile_s']:.1f} s, run {timing['run_s']:.2f} s = {K / max(timing['run_s'], 1e-9):.0f} MPC steps/s",
    ]
    return "\n".join(lines)


def _output_with_config(out: Path, cfg) -> Path:
    """Prepare the output folder and write the resolved config.toml in it (OutputError when it cannot)."""
    from ismpc_jax import config

    out = prepare_output(out)
    try:
        (out / "config.toml").write_text(config.to_toml(cfg))
    except OSError as exc:
        raise OutputError(f"--out {out}: cannot write config.toml ({exc.strerror or exc})") from None
    return out


def walk(cfg, out: Path, source: str, dtype: str | None = None, memory_limit: float | None = None) -> int:
    """Run the closed loop of ``cfg``, write the results under ``out`` and print a summary. Returns the exit status.

    Before tracing: the config's eager checks, the memory estimate against ``memory_limit`` [GiB] (default:
    ``memory.limit_bytes``) and the output folder; each raises an error the CLI maps to its exit code.
    """
    import jax
    import numpy as np

    from ismpc_jax import disturbances, ismpc, memory, plots

    if dtype == "float64":
        jax.config.update("jax_enable_x64", True)
    if cfg.footsteps.mode == "planned":
        cfg = _plan_footsteps(cfg, source)
        if cfg is None:
            return ExitCode.RUN_FAILED
    ismpc.validate(cfg)
    memory.check(cfg, batch=1, itemsize=np.dtype(dtype or jax.numpy.zeros(()).dtype).itemsize, limit_gib=memory_limit)
    out = _output_with_config(out, cfg)
    t0 = time.perf_counter()
    # the plant feels the config's [disturbance] (zero by default), as in the sweeps' closed-loop task
    compiled = jax.jit(lambda c: ismpc.simulate(c, disturbances.from_config(c), dtype=dtype)).lower(cfg).compile()
    t1 = time.perf_counter()
    traj = compiled(cfg)
    jax.block_until_ready(traj)
    t2 = time.perf_counter()
    data = ismpc.to_numpy(traj)
    np.savez(out / "walk.npz", **data)
    ax = plots.top_view(data, cfg, boxes=True, title=f"{source}: top view")
    plots.save(ax.figure, out / "top_view.png")
    plots.save(plots.time_series(data, cfg, title=f"{source}: ZMP and CoM against the ZMP constraint"), out / "time_series.png")
    print(summary(data, cfg, {"compile_s": t1 - t0, "run_s": t2 - t1}, source))
    print(f"  wrote {out}/{{walk.npz, config.toml, top_view.png, time_series.png}}")
    return ExitCode.OK if int(data["failed_step"]) < 0 else ExitCode.RUN_FAILED


def _plan_footsteps(cfg, source: str):
    """footsteps.mode = "planned": plan the [terrain] world (key simulation.seed), check R1–R3; the config walking
    the plan, or None (printed why) when no plan reached the goal or the checker rejected it."""
    import jax

    from ismpc_jax import terrain_walk

    terrain_walk.check_walkable(cfg)
    world = terrain_walk.world_from_config(cfg)
    result, problems = terrain_walk.plan_world(cfg, world, jax.random.key(cfg.simulation.seed))
    steps = int(result.count) - 2
    if not bool(result.success):
        print(f"{source}: no footstep plan reached the goal in {int(result.iterations)} iterations "
              f"(planner status {int(result.status)}, terrain.max_iterations = {cfg.terrain.max_iterations}); nothing walked")
        return None
    if problems:
        print(f"{source}: the plan of {steps} steps fails the R1–R3 check: {'; '.join(problems)}; nothing walked")
        return None
    print(f"{source}: planned {steps} steps in {int(result.iterations)} iterations (seed {cfg.simulation.seed}), "
          "R1–R3 checked; walking them")
    return terrain_walk.walk_config(cfg, result.footsteps, result.is_left, int(result.count), result.apex)


def plan_command(cfg, out: Path, source: str) -> int:
    """Plan the ``[terrain]`` world of ``cfg`` (key simulation.seed), check R1–R3, write plan.npz, config.toml,
    top_view.png and side_view.png under ``out``. Exit 0 for a checked plan to the goal, 1 otherwise (all written)."""
    import jax
    import numpy as np

    from ismpc_jax import plots, terrain_walk
    from ismpc_jax.planner import PlannerSettings, PlannerStatus
    from ismpc_jax.planner import plots as plan_plots

    world = terrain_walk.world_from_config(cfg)
    settings = PlannerSettings.from_config(cfg)
    out = _output_with_config(out, cfg)
    t0 = time.perf_counter()
    result, problems = terrain_walk.plan_world(cfg, world, jax.random.key(cfg.simulation.seed))
    elapsed = time.perf_counter() - t0
    data = plan_plots.plan_record(world, world.elevation_map(float(cfg.terrain.map_resolution)).heights, result,
                                  seed=cfg.simulation.seed)
    np.savez(out / "plan.npz", problems=np.asarray(problems, dtype=str), **data)
    title = f"{source}: {data['count'] - 2} steps"
    fig, axes = plots.new_figure(size=(8.0, 4.0))
    plan_plots.top_view(axes[0, 0], data, settings, f"{title}, top view")
    plots.save(fig, out / "top_view.png")
    fig, axes = plots.new_figure(size=(8.0, 3.0))
    plan_plots.side_view(axes[0, 0], data, settings, f"{title}, side view")
    plots.save(fig, out / "side_view.png")
    status = PlannerStatus(data["status"]).name
    print(f"ismpc: {source}: planner {status} after {data['iterations']} iterations (seed {data['seed']}, "
          f"i_max {cfg.terrain.max_iterations}), {data['count'] - 2} steps, tree of {data['tree_size']} vertices, "
          f"{elapsed:.1f} s")
    if data["success"]:
        print("  R1–R3 by the independent checker: " + ("met" if not problems else "; ".join(problems)))
    print(f"  wrote {out}/{{plan.npz, config.toml, top_view.png, side_view.png}}")
    return ExitCode.OK if data["success"] and not problems else ExitCode.RUN_FAILED


def _plan(args: argparse.Namespace) -> int:
    from ismpc_jax import config

    cfg = config.load(args.config)
    out = args.out if args.out is not None else Path("results") / (Path(args.config).stem + "_plan")
    return plan_command(cfg, out, str(args.config))


def _overrides(args: argparse.Namespace) -> dict:
    changes = {}
    if args.duration is not None:
        changes["simulation.duration"] = args.duration
    return changes


def _walk(args: argparse.Namespace) -> int:
    from ismpc_jax import config

    cfg = config.load(args.config)  # a file, or a preset name
    changes = _overrides(args)
    if changes:
        cfg = config.override(cfg, changes)
    out = args.out if args.out is not None else Path("results") / Path(args.config).stem
    return walk(cfg, out, str(args.config), args.dtype, args.memory_limit)


def _demo(args: argparse.Namespace) -> int:
    from ismpc_jax import config

    cfg = config.preset("hrp4")
    changes = _overrides(args)
    if changes:
        cfg = config.override(cfg, changes)
    out = args.out if args.out is not None else Path("results") / "demo"
    return walk(cfg, out, "demo (preset hrp4)", args.dtype, args.memory_limit)


def _tune(args: argparse.Namespace) -> int:
    import dataclasses

    import jax

    jax.config.update("jax_enable_x64", True)  # the implicit gradients are checked in float64
    from ismpc_jax import config, tune

    spec = tune.load_spec(config.find_config(args.config, "tune"))  # a file, or a shipped tune spec's name
    changes = {k: getattr(args, k) for k in _TUNE_FLAGS if getattr(args, k) is not None}
    if changes:
        try:
            spec = dataclasses.replace(spec, **changes)
            tune.check_spec(spec)  # before anything runs: ε, 1 − β, enough certification draws
        except tune.TuneError as exc:
            raise tune.TuneError(f"{args.config}: {exc}") from None
    if spec.target_failure is None and any(k in changes for k in _CERTIFY_FLAGS):
        raise tune.TuneError("--confidence, --certify-draws, --certify-rounds and --certify-chunk need --target-failure "
                             "(or [tune] target_failure)")
    out = prepare_output(args.out if args.out is not None else Path("results") / Path(args.config).stem)

    def progress(step, hist):
        if not args.quiet:
            theta = ", ".join(f"{v:.5g}" for v in hist["theta"][-1])
            print(f"  step {step:3d}: θ = ({theta}), J = {hist['loss'][-1]:.4g}, violating draws "
                  f"{hist['violating_draws'][-1]}/{spec.batch} ({hist['seconds'][-1]:.1f} s)", flush=True)

    def certify_progress(rnd):
        if not args.quiet:
            print(f"  certification round {rnd.index}: r = {rnd.r:.5g}, {rnd.failures}/{rnd.draws} fail, "
                  f"upper bound {rnd.upper:.4g} at {rnd.confidence:.4g} ({rnd.seconds:.1f} s)", flush=True)

    summary = tune.run(spec, out, progress, certify_progress)
    print((out / "tune.md").read_text(), end="")
    files = "config.toml, tune.toml, history.npz, summary.json, tune.md, tune.png"
    if spec.chance:
        print(f"  {summary['verdict']}: r = {summary['certified_r']:.5g} m/s, failure probability <= "
              f"{spec.target_failure:g} at confidence {spec.confidence:g} (upper bound {summary['upper_bound']:.4g}, "
              f"{summary['rounds']} round(s))")
        files += ", result.json"
    print(f"  wrote {out}/{{{files}}}")
    return 0 if not spec.chance or summary["verdict"] == "certified" else 1


_TUNE_FLAGS = ("steps", "batch", "seed", "target_failure", "confidence", "certify_draws", "certify_rounds", "chunk",
               "certify_chunk")
_CERTIFY_FLAGS = ("confidence", "certify_draws", "certify_rounds", "certify_chunk")


def _common_options(p: argparse.ArgumentParser, default_out: str) -> None:
    p.add_argument("--duration", type=float, default=None, metavar="S",
                   help="simulated time [s] (overrides simulation.duration)")
    p.add_argument("--out", type=Path, default=None, metavar="DIR", help=f"output directory (default {default_out})")
    p.add_argument("--dtype", choices=("float32", "float64"), default=None,
                   help="floating dtype of the run (default: JAX's, float32 unless x64 is enabled)")
    add_memory_limit(p)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="ismpc", description="Intrinsically Stable MPC gait generation in JAX",
                                     epilog=EPILOG, formatter_class=HelpFormatter)
    parser.add_argument("--compilation-cache", type=Path, default=None, metavar="DIR",
                        help="keep compiled programs in DIR and reuse them in later runs (default: the environment "
                             "variable ISMPC_COMPILATION_CACHE, else off)")
    sub = parser.add_subparsers(dest="command", required=True)
    walk_p = subcommand(sub, "walk", help="run the closed loop of a config file and write trajectories, config and plots")
    walk_p.add_argument("--config", required=True, metavar="FILE|PRESET",
                        help="TOML config (may extend a preset), or a preset name: " + ", ".join(_preset_names()))
    _common_options(walk_p, "results/<config stem>")
    walk_p.set_defaults(func=_walk)
    plan_p = subcommand(sub, "plan", help="plan the footsteps of a [terrain] world (Sect. 8.1) and write the plan, "
                                          "its tree and top and side views")
    plan_p.add_argument("--config", required=True, metavar="FILE|PRESET",
                        help="a config with [terrain] world, or boxes, map_origin, map_size, start and goal")
    plan_p.add_argument("--out", type=Path, default=None, metavar="DIR",
                        help="output folder (default results/<config stem>_plan)")
    plan_p.set_defaults(func=_plan)
    demo = subcommand(sub, "demo", help="run the main job on the embedded default configuration (HRP-4 L-walk)")
    _common_options(demo, "results/demo")
    demo.set_defaults(func=_demo)
    tune_p = subcommand(sub, "tune", help="tune the ZMP restriction slope r by gradient (optax) over sampled disturbances",
                        description="Minimize the slack surrogate of ismpc_jax.tune over a seeded batch of "
                                    "disturbances of the class (7.1)/(7.2); report r against Prop. 7. With "
                                    "--target-failure EPS: a CVaR surrogate of the failure rate, then a one-sided "
                                    "Clopper-Pearson certificate on fresh draws, round by round (DIR/result.json; exit 1 "
                                    "when not certified).")
    tune_p.add_argument("config", metavar="CONFIG",
                        help="tune TOML, or the name of a shipped one: " + ", ".join(_preset_names("tune")))
    tune_p.add_argument("--out", type=Path, default=None, metavar="DIR", help="output directory (default results/<stem>)")
    tune_p.add_argument("--steps", type=int, default=None, help="Adam iterations (overrides [tune] steps)")
    tune_p.add_argument("--batch", type=int, default=None, help="disturbance draws (overrides [tune] batch)")
    tune_p.add_argument("--seed", type=int, default=None, help="seed of the draws (overrides [tune] seed)")
    tune_p.add_argument("--target-failure", type=float, default=None, metavar="EPS",
                        help="tune the chance constraint P(failure) <= EPS in (0, 1) and certify it on fresh draws "
                             "(overrides [tune] target_failure)")
    tune_p.add_argument("--confidence", type=float, default=None, metavar="1-BETA",
                        help="confidence of the certificate, in (0, 1) (default 0.95)")
    tune_p.add_argument("--certify-draws", type=int, default=None, metavar="N", help="fresh draws per certification round")
    tune_p.add_argument("--certify-rounds", type=int, default=None, metavar="R",
                        help="most certification rounds (beta is split over them)")
    tune_p.add_argument("--chunk", type=int, default=None, metavar="C",
                        help="draws per gradient evaluation (0: the whole batch)")
    tune_p.add_argument("--certify-chunk", type=int, default=None, metavar="C", help="draws per certification evaluation")
    tune_p.add_argument("--quiet", action="store_true", help="no per-step lines")
    tune_p.set_defaults(func=_tune)
    from ismpc_jax.sweep import cli as sweep_cli  # sweeps and statistical verification

    sweep_cli.add_parsers(sub)
    from ismpc_jax.sim import cli as sim_cli  # MJX rollouts; mujoco is imported only when one runs

    sim_cli.add_parsers(sub)
    return parser


def _preset_names(kind: str = "") -> list[str]:
    from ismpc_jax import config

    return config.preset_names(kind)


def main(argv: list[str] | None = None) -> int:
    """Parse ``argv`` and run the sub-command; returns its exit status (``exit_codes.ExitCode``)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    return run_command(lambda: _with_cache(args))


def _with_cache(args: argparse.Namespace) -> int | None:
    """The sub-command, with the persistent compilation cache of --compilation-cache or ISMPC_COMPILATION_CACHE."""
    from ismpc_jax import compilation_cache

    if args.compilation_cache is not None:
        compilation_cache.enable(args.compilation_cache)
    else:
        compilation_cache.from_environment()
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
