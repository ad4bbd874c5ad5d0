"""The scheme interface: what ``ismpc.mpc_step`` asks of an MPC scheme, with the planar single-mass defaults.

A scheme builds the QP of its step at t_k from the config, the run's ``Model``, the ``MpcState``,
the footstep plan, its timeline and the w the controller compensates (``build``), and reads the
first input and the footsteps back from the solution (``extract``). The rest of the step (the
plant, the observer, the gait, freezing a failed instance) is the loop's and is the same for
every scheme. The defaults are those of the planar LIP with axes (x, y): a scheme with a third,
vertical axis (Ch. 8) overrides ``axes``, ``initial_lip``, ``integrate``, ``com`` and ``swing_foot``; a scheme whose
ZMP box moves with a second mass (Ch. 9) overrides ``zmp_box``, ``relabel`` and ``body_outputs``.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from jax import Array

from ismpc_jax import lip, swing, zmp_geometry
from ismpc_jax._pytree import pytree_dataclass
from ismpc_jax.config import Config
from ismpc_jax.qp.problem import Solution, WarmStart
from ismpc_jax.timeline import Timeline

__all__ = ["QpParts", "Scheme", "reference_velocities", "shift_horizon", "shifted_warm_start"]


@pytree_dataclass
class QpParts:
    """A step's QP: operator (scaled form), unscaled q, l, u, the solver's reference point and the warm start."""

    op: object
    q: Array  # (n,)
    l: Array  # (m,)
    u: Array  # (m,)
    reference: Array  # (n,) x_ref that ADMM shifts to (qp.solve_operator's ``shift``)
    warm: WarmStart


def reference_velocities(tl: Timeline, zmp: Array, delta: float, C: int) -> Array:
    """ZMP velocities (axes·C,) that move the ZMP from x_z^k along the box midpoints: the solver's reference point."""
    path = jnp.concatenate([zmp[None], tl.center[1:C + 1]], axis=0)  # (C+1, axes)
    return (jnp.diff(path, axis=0) / delta).T.reshape(-1)


def shift_horizon(v: Array, C: int, k: int) -> Array:
    """Shift a per-coordinate horizon vector (k·C,) by one sample, repeating the last."""
    V = v.reshape(k, C)
    return jnp.concatenate([V[:, 1:], V[:, -1:]], axis=1).reshape(-1)


def shifted_warm_start(cfg: Config, state, axes: int) -> WarmStart:
    """The last solution shifted by one sample (its first axes·C entries and rows); unshifted when period ≠ δ."""
    C = cfg.mpc.control_samples
    if abs(cfg.mpc.period - cfg.mpc.sampling_time) > 1e-12:
        return WarmStart(state.warm_x, None, state.warm_y)  # the grid moved by a fraction of δ
    x, y = state.warm_x, state.warm_y
    x_u = shift_horizon(x[: axes * C], C, axes)
    y_zmp = shift_horizon(y[: axes * C], C, axes)
    return WarmStart(jnp.concatenate([x_u, x[axes * C:]]), None, jnp.concatenate([y_zmp, y[axes * C:]]))


class Scheme:
    """Base of the MPC schemes; subclasses set ``name`` and implement ``qp_size`` and ``build``.

    Every method acts on one instance and is traced (except ``qp_size`` and ``prepare``'s static
    choices); shapes may depend only on the config's static fields.
    """

    name: str = ""
    axes: int = 2  # LIP axes of the state (x, y); MpcState.lip is (axes, 3)
    stability_rows: int = 0  # trailing rows of l ≤ Az ≤ u that solve = "relaxed" may soften; 0: not relaxable

    def prepare(self, cfg: Config, eta: Array) -> object:
        """Time-invariant data of the scheme (a pytree, kept in ``Model.scheme``); None by default."""
        return None

    def qp_size(self, cfg: Config) -> tuple[int, int]:
        """(n, m): variables and rows of the step's QP."""
        raise NotImplementedError

    def zmp_box(self, cfg: Config, model, state, tl: Timeline) -> zmp_geometry.ZmpBox:
        """The constrained ZMP box over samples 1…C (half sizes after the restriction, offset)."""
        return zmp_geometry.box(cfg, tl, model.eta)

    def build(self, cfg: Config, model, state, plan, tl: Timeline, w: Array | None, tolerance: float) -> QpParts:
        """The QP at t_k; ``w`` (axes,) the compensated disturbance of (7.3)/(7.4) or None; ``tolerance`` of time tests [s]."""
        raise NotImplementedError

    def extract(self, cfg: Config, state, plan, solution: Solution, ok: Array) -> tuple[Array, Array, object]:
        """(first input u_0 (axes,) [m/s], footsteps chosen for slots 1…M (M, 3), the plan they update)."""
        C = cfg.mpc.control_samples
        return jnp.stack([solution.x[a * C] for a in range(self.axes)]), state.footsteps, plan

    def next_dual(self, cfg: Config, solution: Solution, switched: Array) -> Array:
        """The duals to warm-start the next step from (``switched``: the support changed)."""
        return solution.y

    def integrate(self, cfg: Config, model, state: Array, u: Array, w: Array, period: float) -> Array:
        """The LIP state (axes, 3) after one period with input u (axes,) and disturbance w (axes,): (5.7)/(7.4)."""
        eta = model.eta
        return jax.vmap(lambda s, v, wi: lip.step(s, v, eta, period, wi))(state, u, w)

    def relabel(self, cfg: Config, lip: Array, gait, new_gait, plan) -> Array:
        """The LIP state (axes, 3) at t_{k+1} once the gait moves from ``gait`` to ``new_gait`` on ``plan``: unchanged.

        A model whose masses change meaning at a support switch (Ch. 9's secondary mass, relabelled at lift-off)
        moves its state here.
        """
        return lip

    def initial_lip(self, cfg: Config) -> Array:
        """The initial LIP state (axes, 3): rows (x_c, ẋ_c, x_z) from ``simulation``."""
        sim = cfg.simulation
        com, vel, zmp = (jnp.asarray(v) for v in (sim.initial_com, sim.initial_com_velocity, sim.initial_zmp))
        return jnp.stack([com, vel, zmp], axis=-1)

    def body_outputs(self, cfg: Config, model, state, plan, tl: Timeline) -> tuple[Array, Array, Array]:
        """What the step reports of the robot at t_k: CoM (3,), CoM velocity (axes,) and ZMP (axes,); the LIP's by default.

        A model of several masses (Ch. 9) reports the whole-body CoM and the total ZMP here, which a
        kinematic controller tracks, while ``MpcState.lip`` stays its primary mass.
        """
        return self.com(cfg, state.lip), state.lip[:, 1], state.lip[:, 2]

    def swing_foot(self, cfg: Config, gait, plan, t: Array) -> Array:
        """Swing foot pose (4,) (x, y, z, θ) [m, rad] at t: ``swing.swing_foot`` with apex gait.step_height above the floor."""
        return swing.swing_foot(gait, plan, t, cfg.gait.step_height)[0]

    def com(self, cfg: Config, state: Array) -> Array:
        """CoM position (3,) p_c = (x_c, y_c, z̄_c) [m] of a LIP state (axes, 3)."""
        com = state[:, 0]
        return jnp.concatenate([com, jnp.asarray(cfg.robot.com_height, com.dtype)[None]])
