"""Built-in sweep families: parameters that are not config fields.

``plant``: the plant's CoM height differs from the model's by ``height_error`` [m] (the issue's
"z̄_c error" axis). The true LIP ẍ_c = η_true²(x_c − x_z) is the model's ẍ_c = η²(x_c − x_z) + w
with w = (η_true² − η²)(x_c − x_z), fed to the plant through ``ismpc.simulate``'s disturbance
hook (held over each re-solve period, so exact to O(δ)); the controller is not told (known w = 0).

Disturbance families of the robust scheme (pushes, slopes, w mid-range and Δ) follow the same
pattern: ``params`` with defaults, ``apply`` passing them through as task inputs, and a traced
``disturbance(cfg, inputs) -> fn(t, state) -> (true w, known w)``; the closed-loop task sums the
disturbances of every active family.
"""

from __future__ import annotations

from typing import Mapping

import jax.numpy as jnp
import numpy as np

from ismpc_jax import lip
from ismpc_jax.config import Config
from ismpc_jax.sweep_spec import Family, FamilyBatch, FamilyOutput, SweepError, register_family

__all__ = ["PLANT", "plant_disturbance"]


def _plant_apply(b: FamilyBatch) -> FamilyOutput:
    dz = b.params["height_error"]
    if np.any(b.cfg.robot.com_height + dz <= 0):
        raise SweepError("plant.height_error: the plant's CoM height z̄_c + height_error must stay > 0")
    return FamilyOutput(inputs={"plant.height_error": dz})


def plant_disturbance(cfg: Config, inputs: Mapping[str, jnp.ndarray]):
    """w = (η_true² − η²)(x_c − x_z) per axis, η_true from z̄_c + height_error."""
    g, z = cfg.robot.gravity, cfg.robot.com_height
    gain = lip.eta(z + inputs["height_error"], g) ** 2 - lip.eta(z, g) ** 2

    def fn(t, state):
        return gain * (state.lip[:, 0] - state.lip[:, 2]), None

    return fn


PLANT = register_family(Family(
    name="plant",
    params={"height_error": 0.0},
    apply=_plant_apply,
    disturbance=plant_disturbance,
    version="1",
    doc="plant/model mismatch: the true CoM height is z̄_c + height_error [m]",
))
