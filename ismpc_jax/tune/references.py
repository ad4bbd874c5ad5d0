"""What a tuned r is compared with: Prop. 7's analytic bounds and the empirical minimum of a batch of draws."""

from __future__ import annotations

import numpy as np

from ismpc_jax import robust
from ismpc_jax.config import Config

__all__ = ["analytic_bounds", "empirical_min_slope"]


def analytic_bounds(cfg: Config) -> dict[str, float]:
    """Prop. 7's smallest r for the sampled class: (7.11), or (7.21) for a constant mid-range, and its discrete-QP form.

    Δ_max = disturbance.random_range (the class the draws come from), 𝒯_max from (7.19) with
    robust.tail_velocity_max and T_p; also r_max = d/(2T_c) of (7.7), d the smaller box side.
    """
    from ismpc_jax import lip

    eta = float(lip.eta(cfg.robot.com_height, cfg.robot.gravity))
    m = cfg.mpc
    delta_max = float(cfg.disturbance.random_range)
    constant = cfg.disturbance.random == "constant"
    tail = float(robust.tail_error_bound(eta, m.sampling_time, m.preview_horizon, cfg.robust.tail_velocity_max))
    d = min(float(cfg.robot.zmp_box_x), float(cfg.robot.zmp_box_y))
    return {
        "analytic": float(robust.min_restriction_slope(eta, m.sampling_time, m.control_horizon, delta_max, tail, constant)),
        "discrete": float(robust.min_discrete_restriction_slope(eta, m.sampling_time, m.control_samples, delta_max,
                                                                tail, constant)),
        "max": float(robust.max_restriction_slope(d, m.control_horizon)),
        "rule": "(7.21)" if constant else "(7.11)",
    }


def empirical_min_slope(cfg: Config, keys, upper: float, iterations: int = 12):
    """Per-draw smallest r [m/s] (B,) whose hard closed loop stays feasible, by bisection on [0, upper].

    ``restriction_search.slope_bisection`` per draw (the one bisection of the package), vmapped over the draws:
    resolution upper/2^iterations. A draw feasible at r = 0 gets 0; one infeasible at ``upper`` gets
    inf. The batch's empirical minimum is the max over draws.
    """
    import jax
    import jax.numpy as jnp

    from ismpc_jax import disturbances, restriction_search

    dtype = jnp.zeros(()).dtype
    probes = jnp.asarray([0.0, upper], dtype)

    def one(key):
        return restriction_search.slope_bisection(cfg, disturbances.from_config(cfg, key), probes, jnp.asarray(upper, dtype),
                                                  iterations)

    res = jax.jit(jax.vmap(one))(keys)
    out = np.array(res["high"], float)
    failed = np.asarray(res["failed"])
    out[~failed[:, 0]] = 0.0
    out[failed[:, 1]] = np.inf
    return out
