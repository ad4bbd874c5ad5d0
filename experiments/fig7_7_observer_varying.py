"""Fig. 7.7: an unknown slowly varying force F = 2 + 3.8 sin(0.45 π t) N on x and y; nominal vs observer-based IS-MPC.

Config: configs/nao_robust_observer_varying.toml (nao-robust; δ 0.05 s re-solved every 0.01 s; the
force fades in over 1 s from t = 1 s; the controller is told nothing; observer poles −20…−24 /s;
ŵ in (7.3); no restriction; 10 s).

At the LIP level the thesis's magnitude is out of reach of every variant of the scheme, the
force known exactly included: it needs a lean of up to (2 + 3.8)/(m η²) = 43 mm (m = 4.5 kg) with
d/2 = 25 mm, and the constant-w conjecture of (7.3) misses ẇ/η³ ≈ 7 mm against a feasibility
margin of about 4 mm in y for this gait. So the script runs the force scaled by k ∈ K (vmapped,
one compile per variant) for four variants: "nominal" (compensation none), "observer" (the
thesis: ŵ in (7.3)), "observer_rate" (ŵ + ŵ̇/η, the bounded solution for the observer's ramp
exosystem) and "known" (the true w in (7.3)).
Outcome checked (exit 1 otherwise): for some k on the grid the nominal scheme goes infeasible and
the observer-based one (ŵ, as in the thesis) stays feasible for the whole run; the largest such k
is reported, with what happens at k = 1. The figure shows nominal and observer at that k, and the
observer at k = 1.

Run: ``python experiments/fig7_7_observer_varying.py [--out results]``.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import fig7_common as common  # noqa: E402

NAME = "fig7_7_observer_varying"
SCALES = (0.1, 0.2, 0.25, 0.3, 0.4, 0.5, 0.75, 1.0)
VARIANTS = {
    "nominal": {"robust.compensation": "none"},
    "observer": {},
    "observer_rate": {"robust.observer_rate": True},
    "known": {"robust.compensation": "known", "disturbance.seen": "true"},
}


def scaled_runs(cfg, scales):
    """Trajectories (leading axis: k) of cfg with its forces scaled by each k."""
    import jax
    import jax.numpy as jnp

    from ismpc_jax import config, disturbances, ismpc
    from ismpc_jax._pytree import replace

    c = config.cast(cfg)

    def one(k):
        d = replace(c.disturbance, force=k * c.disturbance.force, sinusoid_force=k * c.disturbance.sinusoid_force)
        return ismpc.simulate(c, disturbances.from_config(replace(c, disturbance=d)))

    traj = jax.jit(jax.vmap(one))(jnp.asarray(scales, c.robot.mass.dtype))
    return jax.device_get(traj)


def main(argv=None) -> None:
    args = common.parse_args(__doc__.splitlines()[0], argv)
    import numpy as np

    from ismpc_jax import ismpc

    start = time.perf_counter()
    out = common.results_dir(args.out, NAME)
    base = common.load("nao_robust_observer_varying")
    common.write_config(out / "config.toml", base)
    survive, first_fail, trajs, lines = {}, {}, {}, []
    for run, changes in VARIANTS.items():
        cfg = common.load("nao_robust_observer_varying", changes)
        common.write_config(out / f"config_{run}.toml", cfg)
        t0 = time.perf_counter()
        traj = scaled_runs(cfg, SCALES)
        fs = np.asarray(traj.final.failed_step)
        survive[run] = fs < 0
        first_fail[run] = np.where(fs < 0, np.nan, fs * cfg.mpc.period)
        trajs[run] = traj
        cells = ", ".join(f"k={k:g}: " + ("ok" if s else f"fails {f:.2f} s") for k, s, f in zip(SCALES, survive[run], first_fail[run]))
        lines.append(f"  {run:13s} {cells} ({time.perf_counter() - t0:.1f} s)")
    good = [i for i, k in enumerate(SCALES) if survive["observer"][i] and not survive["nominal"][i]]
    pick = good[-1] if good else None
    one = lambda run, i: {f: np.asarray(getattr(trajs[run].steps, f))[i] for f in trajs[run].steps.__dataclass_fields__} | \
        {"failed_step": np.asarray(trajs[run].final.failed_step)[i]}  # noqa: E731
    runs, titles = {}, {}
    if pick is not None:
        runs["nominal"], runs["observer"] = one("nominal", pick), one("observer", pick)
        titles["nominal"] = f"nominal, k = {SCALES[pick]:g}"
        titles["observer"] = f"observer (ŵ), k = {SCALES[pick]:g}"
    runs["observer_k1"] = one("observer", len(SCALES) - 1)
    titles["observer_k1"] = "observer (ŵ), k = 1 (thesis magnitude)"
    store = {name: d for name, d in runs.items()}
    store["scan"] = {"scales": np.asarray(SCALES)} | {f"{run}_survives": survive[run] for run in VARIANTS} | \
        {f"{run}_fails_at": first_fail[run] for run in VARIANTS}
    common.savez(out / f"{NAME}.npz", store)

    def panel(ax, name, d):
        for a, c in enumerate(("tab:blue", "tab:orange")):
            ax.plot(d["time"], d["disturbance"][:, a], color=c, lw=1.0, label=f"w_{'xy'[a]}")
            ax.plot(d["time"], d["compensation"][:, a], color=c, ls="--", lw=1.0, label=f"ŵ_{'xy'[a]}")
        ax.set_ylabel("w [m/s²]")
        ax.legend(fontsize=7)

    common.plot_runs(out / f"{NAME}.png", runs, titles, "Fig. 7.7 (LIP): F = k (2 + 3.8 sin 0.45πt) N on x and y", panel)
    failures = []
    if pick is None:
        failures.append("no scale k on the grid where nominal fails and observer-based IS-MPC survives")
    summary = "\n".join(
        [f"{NAME}: {base.simulation.duration:g} s, δ {base.mpc.sampling_time:g} s re-solved every {base.mpc.period:g} s; "
         f"force k (2 + 3.8 sin 0.45πt) N on x and y from 1 s (1 s fade-in), m = {base.robot.mass:g} kg"] + lines +
        [f"  reproduced (nominal fails, observer survives) for k in {[SCALES[i] for i in good]}; "
         f"largest k = {SCALES[pick] if pick is not None else None}",
         f"  thesis magnitude k = 1: observer {'survives' if survive['observer'][-1] else 'fails'}, known w "
         f"{'survives' if survive['known'][-1] else 'fails'}: NOT reproduced at the LIP level (see the docstring)",
         f"  wrote {out}; total {time.perf_counter() - start:.1f} s"])
    del ismpc
    common.finish(not failures, summary, failures)


if __name__ == "__main__":
    main()
