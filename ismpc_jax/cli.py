"""`ismpc` command line: thin, it parses arguments and calls the library."""

from __future__ import annotations

import argparse
import sys
import time

__all__ = ["main"]


def _demo(args: argparse.Namespace) -> int:
    import jax
    import jax.numpy as jnp
    import numpy as np

    from ismpc_jax import config, qp
    from ismpc_jax.qp import families

    cfg = config.preset("hrp4")
    print(config.to_toml(cfg))
    C = cfg.mpc.control_samples
    rng = np.random.default_rng(cfg.simulation.seed)
    prob = families.ismpc_shaped(rng, C, delta=cfg.mpc.sampling_time, com_height=float(cfg.robot.com_height),
                                 box=float(cfg.robot.zmp_box_x) * 4, step_samples=int(0.8 / cfg.mpc.sampling_time),
                                 ds_samples=int(0.32 / cfg.mpc.sampling_time))
    solve = jax.jit(lambda *a: qp.solve(*a, cfg.solver))
    args_ = [jnp.asarray(prob[k]) for k in "PqAlu"]
    sol = solve(*args_)
    sol.x.block_until_ready()
    t = time.perf_counter()
    sol = solve(*args_)
    sol.x.block_until_ready()
    dt = time.perf_counter() - t
    print(f"IS-MPC-sized QP: n = {prob['A'].shape[1]}, m = {prob['A'].shape[0]}, status {qp.Status(int(sol.status)).name}, "
          f"{int(sol.iterations)} iterations, {dt * 1e3:.1f} ms, primal residual {float(sol.primal_residual):.2e}")
    return 0 if int(sol.status) == qp.Status.SOLVED else 1


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="ismpc", description="Intrinsically Stable MPC gait generation in JAX")
    sub = parser.add_subparsers(dest="command", required=True)
    demo = sub.add_parser("demo", help="run the main job on the embedded default configuration")
    demo.set_defaults(func=_demo)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except Exception as exc:  # noqa: BLE001 - the CLI reports errors in one line
        from ismpc_jax.config import ConfigError

        if isinstance(exc, (ConfigError, FileNotFoundError, ValueError)):
            print(f"ismpc: error: {exc}", file=sys.stderr)
            return 2
        raise


if __name__ == "__main__":
    sys.exit(main())
