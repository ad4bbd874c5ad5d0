"""The bias of d loss/d f (two-mass secondary-mass fraction) through the closed loop, against central differences.

float64, ``configs/nao_two_mass.toml`` for 0.2 s (20 MPC steps), f = 0.3, the loss of ``tests/two_mass_helpers.py``
(Σ‖whole-body CoM (x, y)‖² + Σ‖total ZMP‖² + ‖final primary velocity‖²). Each variant sets the ADMM tolerance
(eps_abs = eps_rel), the KKT regularization ``solver.diff_regularization`` and ``solver.diff_refinement_steps``
of the implicit differentiation; the reference is the central difference (h = 1e-5, and 1e-4 beside it) of the
loop at the most accurate tolerance asked for. Prints one JSON line per variant and a table
(docs/deviations.md#kkt-refinement). One compile per variant: 1–2 min each on a shared 2-core CPU.

    PYTHONPATH=. python experiments/two_mass_gradient_bias.py [--scheme fixed|placement] [--variants EPS:REG:PASSES,...]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
F0, H = 0.3, 1e-5
DEFAULT = "1e-11:1e-8:0,1e-11:1e-10:0,1e-11:1e-12:0,1e-11:1e-15:0,1e-11:1e-10:1,1e-11:1e-10:2,1e-11:1e-10:4,1e-4:1e-10:4"


def _cfg(scheme: str, eps: float, changes: dict):
    import jax.numpy as jnp

    from ismpc_jax import config

    ch = {"simulation.duration": 0.2, "solver.eps_abs": eps, "solver.eps_rel": eps, "solver.max_iter": 40000, **changes}
    if scheme == "placement":
        ch["footstep_placement.automatic"] = True
    return config.cast(config.override(config.load(ROOT / "configs" / "nao_two_mass.toml"), ch), jnp.float64)


def _loss(cfg):
    import jax.numpy as jnp

    from ismpc_jax import ismpc
    from ismpc_jax._pytree import replace

    def loss(f):
        c = replace(cfg, two_mass=replace(cfg.two_mass, secondary_mass_fraction=f))
        traj = ismpc.simulate(c, differentiable=True)
        value = jnp.sum(traj.steps.com[:, :2] ** 2) + jnp.sum(traj.steps.zmp ** 2) + jnp.sum(traj.final.lip[:, 1] ** 2)
        return value, traj.steps.status

    return loss


def central_difference(scheme: str, eps: float) -> tuple[float, float, bool]:
    """(h = 1e-5, h = 1e-4 central differences of the loss at F0, every QP SOLVED) for ADMM tolerance ``eps``."""
    import jax
    import numpy as np

    value = jax.jit(_loss(_cfg(scheme, eps, {})))
    (vp, sp), (vm, sm) = value(F0 + H), value(F0 - H)
    (wp, _), (wm, _) = value(F0 + 10 * H), value(F0 - 10 * H)
    ok = bool(np.all(np.asarray(sp) == 1) and np.all(np.asarray(sm) == 1))
    return float((vp - vm) / (2 * H)), float((wp - wm) / (20 * H)), ok


def gradient(scheme: str, eps: float, regularization: float, passes: int) -> tuple[float, bool]:
    """d loss/d f at F0 by implicit differentiation of each QP, and whether every QP was SOLVED."""
    import jax
    import numpy as np

    cfg = _cfg(scheme, eps, {"solver.diff_regularization": regularization, "solver.diff_refinement_steps": passes})
    (_, status), g = jax.jit(jax.value_and_grad(_loss(cfg), has_aux=True))(F0)
    return float(g), bool(np.all(np.asarray(status) == 1))


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scheme", choices=("fixed", "placement"), default="fixed")
    p.add_argument("--variants", default=DEFAULT, help="comma-separated EPS:REGULARIZATION:PASSES")
    args = p.parse_args(argv)
    import jax

    jax.config.update("jax_enable_x64", True)
    variants = [tuple(float(v) for v in item.split(":")) for item in args.variants.split(",") if item.strip()]
    t0 = time.perf_counter()
    reference = central_difference(args.scheme, min(v[0] for v in variants))
    print(json.dumps({"scheme": args.scheme, "reference_eps": min(v[0] for v in variants), "fd_h1e-5": reference[0],
                      "fd_h1e-4": reference[1], "solved": reference[2], "s": round(time.perf_counter() - t0, 1)}),
          flush=True)
    rows = []
    for eps, reg, passes in variants:
        t0 = time.perf_counter()
        g, ok = gradient(args.scheme, eps, reg, int(passes))
        err = abs(g - reference[0]) / abs(reference[0])
        rows.append((eps, reg, int(passes), g, err, ok))
        print(json.dumps({"eps": eps, "regularization": reg, "passes": int(passes), "grad": g, "rel_error": err,
                          "solved": ok, "s": round(time.perf_counter() - t0, 1)}), flush=True)
    print(f"| ADMM eps | KKT ε | passes | d loss/d f | rel. error ({args.scheme}) |\n|---|---|---|---|---|")
    for eps, reg, passes, g, err, ok in rows:
        print(f"| {eps:g} | {reg:g} | {passes} | {g:.10f} | {err:.1e}{'' if ok else ' (not all SOLVED)'} |")
    return 0 if reference[2] and all(r[5] for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
