"""MPC schemes behind one seam: each builds its QP at t_k and reads its first input and footsteps back.

A scheme (``base.Scheme``) is registered by name (``registry``); ``ismpc.mpc_step`` runs whichever
one the config (or ``StepOptions.scheme``) names, with the orthogonal options around it: the robust
compensation w and restriction (the ZMP box of ``zmp_geometry``) and the solve path
(``StepOptions``). Registered here:

* ``ismpc``: IS-MPC (Sect. 5.5), ZMP rows (5.10)/(5.12) and one stability row (5.19) per axis;
* ``standard``: the standard MPC of Sect. 5.6.4 (no stability row, ‖CoM jerk‖² cost);
* ``placement``: IS-MPC with automatic footstep placement (Ch. 6);
* ``ismpc3d``: the 3-D IS-MPC on uneven ground (Sect. 8.2), chosen by ``terrain.enabled``.
* ``two_mass``: IS-MPC on the two-mass model with the plan's footsteps (Sect. 9.2);
* ``two_mass_placement``: the same with automatic footstep placement (Sect. 9.2), chosen by
  ``two_mass.enabled`` with ``footstep_placement.automatic``.
"""

from ismpc_jax.schemes import ismpc as _ismpc_scheme  # noqa: F401  (registers "ismpc")
from ismpc_jax.schemes import placement as _placement_scheme  # noqa: F401  (registers "placement")
from ismpc_jax.schemes import standard as _standard_scheme  # noqa: F401  (registers "standard")
from ismpc_jax.schemes import vertical as _vertical_scheme  # noqa: F401  (registers "ismpc3d")
from ismpc_jax.schemes import two_mass as _two_mass_scheme  # noqa: F401  (registers "two_mass")
from ismpc_jax.schemes import two_mass_placement as _two_mass_placement_scheme  # noqa: F401  (registers it)
from ismpc_jax.schemes.base import QpParts, Scheme
from ismpc_jax.schemes.options import SOLVES, StepOptions
from ismpc_jax.schemes.registry import get, names, register, scheme_name

__all__ = ["Scheme", "QpParts", "StepOptions", "SOLVES", "register", "get", "names", "scheme_name"]
