"""Shared helpers of the two-mass tests: d loss / d f through the closed loop against central differences."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from ismpc_jax import ismpc
from ismpc_jax._pytree import replace

# accurate QPs; the KKT solve of the implicit differentiation at its defaults (diff_regularization 1e-10, refined).
# 0.1 s: 10 steps of the initial double support from t = 0, where the KKT systems are worst conditioned; the
# unrefined solve (diff_regularization 1e-10) is still 5.9e-4 off there (fixed footsteps, measured), and 0.2 s ran
# 2.5 times the ADMM iterations (at eps 1e-11) for no other check
ACCURATE = {"simulation.duration": 0.1, "solver.eps_abs": 1e-11, "solver.eps_rel": 1e-11, "solver.max_iter": 40000}


def check_fraction_gradient(cfg, f0: float = 0.3, h: float = 1e-5, rel: float = 3e-6) -> float:
    """Assert d loss/d f at ``f0`` (implicit differentiation of each QP) = central differences; returns the gradient.

    ``rel``: the measured error of the refined KKT solve is ≤ 7e-7 (fixed footsteps and placement, 4 passes); the
    central difference itself moves by 3e-7 between h = 1e-5 and 1e-4. Unrefined (the solve before
    ``solver.diff_refinement_steps``) it was 1.3e-4 and 1.4e-4 (docs/deviations.md#kkt-refinement).

    The loss: Σ‖whole-body CoM (x, y)‖² + Σ‖total ZMP‖² + ‖final primary velocity‖² over the run of ``cfg`` (float64).
    """

    def loss(f):
        c = replace(cfg, two_mass=replace(cfg.two_mass, secondary_mass_fraction=f))
        traj = ismpc.simulate(c, differentiable=True)
        value = jnp.sum(traj.steps.com[:, :2] ** 2) + jnp.sum(traj.steps.zmp ** 2) + jnp.sum(traj.final.lip[:, 1] ** 2)
        return value, traj.steps.status

    value_and_grad = jax.jit(jax.value_and_grad(loss, has_aux=True))  # one compile for the values and the gradient
    (_, status), g = value_and_grad(f0)
    assert np.all(np.asarray(status) == 1)
    g = float(g)
    fd = float((value_and_grad(f0 + h)[0][0] - value_and_grad(f0 - h)[0][0]) / (2 * h))
    assert abs(g) > 1e-4
    assert g == pytest.approx(fd, rel=rel)
    return g
