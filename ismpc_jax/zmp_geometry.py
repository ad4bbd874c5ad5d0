"""The ZMP box the MPC constrains at samples 1…C: half sizes after the restriction (7.8), and the box's offset.

One place computes what the ZMP rows (5.10)/(5.12) of every scheme bound: the timeline's box
(Sect. 5.3), shrunk by the robust restriction R(t − t_k) of (7.6)/(7.8) when
``robust.restriction`` is not "none", and moved by an offset from the box's midpoint. The offset is
zero for the single-mass schemes; the two-mass scheme of Ch. 9 puts the secondary mass's ZMP
contribution there.
"""

from __future__ import annotations

import jax.numpy as jnp
from jax import Array

from ismpc_jax import constraints, robust
from ismpc_jax._pytree import pytree_dataclass
from ismpc_jax.config import Config
from ismpc_jax.timeline import Timeline

__all__ = ["ZmpBox", "box", "restriction"]


@pytree_dataclass
class ZmpBox:
    """The constrained ZMP box at samples 1…C of the horizon."""

    half_size: Array  # (C, 2) half sizes in the box frame after the restriction [m], ≥ 0
    offset: Array  # (C, 2) world-frame offset of the box centre from the timeline's midpoint [m]
    restriction: Array  # (C, 2) R(t_{k+i} − t_k) subtracted from the half sizes [m] (0 without a restriction)


def restriction(cfg: Config, tl: Timeline, eta: Array, samples: int) -> Array | None:
    """R(t_{k+i} − t_k) (samples, 2) [m] of (7.8) over samples 1…samples, or None when ``robust.restriction`` is "none"."""
    if cfg.robust.restriction == "none":
        return None
    rel_t = tl.time[1:samples + 1] - tl.time[0]
    return constraints.restriction(rel_t, robust.restriction_slope(cfg, eta), tl.half_size[1:samples + 1],
                                   cfg.robust.restriction, cfg.robust.restriction_margin)


def box(cfg: Config, tl: Timeline, eta: Array, samples: int | None = None) -> ZmpBox:
    """The ZMP box of samples 1…C (C = mpc.control_samples unless ``samples`` is given): half sizes, offset, restriction."""
    C = cfg.mpc.control_samples if samples is None else samples
    half = tl.half_size[1:C + 1]
    shrink = restriction(cfg, tl, eta, C)
    if shrink is None:
        shrink = jnp.zeros_like(half)
    else:
        half = jnp.maximum(half - shrink, 0.0)
    return ZmpBox(half, jnp.zeros_like(half), shrink)
