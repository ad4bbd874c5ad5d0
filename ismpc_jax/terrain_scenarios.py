"""The two worlds of stairs of Sect. 8.3 (Figs 8.4–8.5) as elevation maps with a start and a goal.

The thesis gives no dimensions; these are designed from its description so that the stated properties hold by
construction (and tests/test_planner.py checks them), for HRP-4 (sole 0.22 × 0.12 m), Δz_max 0.08 m and the
default catalogue U (longest step 0.35 m). x points from the start to the goal; the map is 3 m wide (y ∈ [−1.5, 1.5]).

**Scenario 1, "stairs"** (Fig. 8.4 top), map x ∈ [−0.5, 6.5]; feet at x = 0, y = ±0.09; goal (5.7, 0):
- a bar x ∈ [0.8, 0.82], across the whole width, 0.03 m high: 0.02 m is narrower than the sole in any
  orientation, so it cannot be stepped on, and it spans the map, so it must be stepped over (a step of at least
  0.24 m, with an apex above 0.03 m);
- a staircase across the whole width: treads 0.4 m deep at 0.06, 0.12 m, a 0.6 m landing at 0.18 m, then 0.12 and
  0.06 m, from x = 1.6 to 3.8 (rises of 0.06 m ≤ Δz_max, treads deeper than the sole);
- a box x ∈ [4.4, 4.8], y ∈ [−0.6, 0.6], 0.4 m high (> Δz_max from the ground: not steppable; 0.4 m deep:
  not steppable over), to walk around through either 0.9 m corridor.

**Scenario 2, "ditch"** (Fig. 8.4 bottom), map x ∈ [−0.5, 5.6]; feet at x = 0; goal (4.6, 0):
- a ditch x ∈ [1.5, 3.7] across the whole width, floor at −0.30 m (unreachable from any level);
- in its middle a platform y ∈ [−0.7, 0.7] at −0.12 m: 0.12 m below the ground on both banks, > Δz_max, so
  not reachable directly;
- on the left (y ∈ [0.7, 1.5]) an entry step at −0.06 m, x ∈ [1.5, 2.5], touching the near bank and the
  platform; on the right (y ∈ [−1.5, −0.7]) an exit step at −0.06 m, x ∈ [2.7, 3.7], touching the platform and
  the far bank. So the ditch can be entered only from the left and left only from the right.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ismpc_jax.terrain import ElevationMap

__all__ = ["Scenario", "stairs_scenario", "ditch_scenario", "SCENARIOS"]


@dataclasses.dataclass(frozen=True)
class Scenario:
    """A world of stairs: its boxes (k, 5) [x_min, y_min, x_max, y_max, top] [m], map, start (2, 4) left/right, goal (2,)."""

    name: str
    boxes: np.ndarray
    origin: np.ndarray
    size: np.ndarray
    start: np.ndarray
    goal: np.ndarray

    def elevation_map(self, resolution: float = 0.02, dtype=None) -> ElevationMap:
        """The map M_z at ``resolution`` [m] (the box edges are multiples of 0.02 m from the origin)."""
        return ElevationMap.from_boxes(self.boxes, self.origin, self.size, resolution, dtype)


def _feet(x: float, half_distance: float = 0.09) -> np.ndarray:
    return np.array([[x, half_distance, 0.0, 0.0], [x, -half_distance, 0.0, 0.0]])


def stairs_scenario() -> Scenario:
    """Scenario 1: a bar to step over, a staircase up and down, a box to walk around (Fig. 8.4 top)."""
    w = 1.5
    boxes = np.array([
        [0.80, -w, 0.82, w, 0.03],  # the bar
        [1.60, -w, 2.00, w, 0.06],  # staircase up
        [2.00, -w, 2.40, w, 0.12],
        [2.40, -w, 3.00, w, 0.18],  # landing
        [3.00, -w, 3.40, w, 0.12],  # staircase down
        [3.40, -w, 3.80, w, 0.06],
        [4.40, -0.6, 4.80, 0.6, 0.40],  # the box
    ])
    return Scenario("stairs", boxes, np.array([-0.5, -w]), np.array([7.0, 2 * w]), _feet(0.0), np.array([5.7, 0.0]))


def ditch_scenario() -> Scenario:
    """Scenario 2: a ditch entered from the left and left from the right through a low platform (Fig. 8.4 bottom)."""
    w = 1.5
    boxes = np.array([
        [1.50, -w, 3.70, w, -0.30],  # the ditch floor
        [1.50, -0.7, 3.70, 0.7, -0.12],  # the platform in its middle
        [1.50, 0.7, 2.50, w, -0.06],  # entry step, left
        [2.70, -w, 3.70, -0.7, -0.06],  # exit step, right
    ])
    return Scenario("ditch", boxes, np.array([-0.5, -w]), np.array([6.1, 2 * w]), _feet(0.0), np.array([4.6, 0.0]))


SCENARIOS = {"stairs": stairs_scenario, "ditch": ditch_scenario}
