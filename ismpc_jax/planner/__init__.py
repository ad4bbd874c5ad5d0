"""The tree footstep planner of Sect. 8.1 (Algorithm 1) on an elevation map.

``plan`` grows a random exploration tree of double supports with primitives of the catalogue U; each new
footstep meets R1 (height step), R2 (one patch under the sole) and R3 (a collision-free swing, whose apex
``swing_trajectory`` lets anyone re-check).
"""

from ismpc_jax.planner.search import PlannerStatus, PlanResult, plan, validate_inputs
from ismpc_jax.planner.primitives import candidate_pose
from ismpc_jax.planner.settings import PlannerSettings, default_catalogue
from ismpc_jax.planner.swing import swing_trajectory
from ismpc_jax.planner.tree import Tree

__all__ = ["PlannerSettings", "PlannerStatus", "PlanResult", "Tree", "candidate_pose", "default_catalogue", "plan",
           "swing_trajectory", "validate_inputs"]
