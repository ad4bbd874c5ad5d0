"""Solver settings: the ``[solver]`` section of a config, and the ``settings`` argument of every solve.

Every field is static (it selects the compiled solver). Each is checked when the settings are
built, before anything is traced; the error (``ConfigError``) names the field, the value and the
allowed range. The infeasibility tolerances default to ``"auto"``: resolved from the data's
dtype at solve time (``Settings.resolve``), because float32 cannot certify infeasibility as
tightly as float64 (see ``INFEASIBILITY_TOLERANCE``).
"""

from __future__ import annotations

import dataclasses
import difflib
import math
from typing import Any, Callable

import numpy as np

from ismpc_jax._pytree import pytree_dataclass, replace, static_field
from ismpc_jax.errors import ConfigError

__all__ = ["Settings", "INFEASIBILITY_TOLERANCE", "AUTO", "RHO_UPDATES", "RHO_UPDATE"]

AUTO = "auto"

# the ρ-update rules of the ADMM loop (qp/admm.py, ``rho_ratio``): OSQP's, or OSQP's with a residual at its rounding
# floor read as met (docs/architecture.md#rho-floor). The default, one line to flip:
RHO_UPDATES = ("osqp", "floor_aware")
RHO_UPDATE = "floor_aware"

# eps_primal_infeasible / eps_dual_infeasible when "auto", by dtype. float64: OSQP's 1e-5 (unchanged). float32:
# with eps 1e-5 the certificate ‖Aᵀδy‖ ≤ ε‖δy‖ sits at float32's rounding floor after Ruiz scaling, so nearly
# infeasible problems ran to the cap (338 of 1,452 infeasible fuzz QPs at MAX_ITER); 1e-4 certifies them.
INFEASIBILITY_TOLERANCE = {"float64": 1e-5, "float32": 1e-4}

Rule = Callable[[Any], "str | None"]


def _rule(check: Rule, violation: Any) -> Rule:
    check.violation = violation  # type: ignore[attr-defined]  (the config tests exercise every rule with it)
    return check


def _number(pred: Callable[[float], bool], text: str, violation: Any, *, auto: bool = False) -> Rule:
    """A finite scalar satisfying ``pred``; with ``auto``, also the string "auto"."""
    def check(value: Any) -> str | None:
        if auto and value == AUTO:
            return None
        kind = f"a number ({text})" + (' or "auto"' if auto else "")
        if isinstance(value, (bool, np.bool_)):
            return f"must be {kind}, not a boolean"
        if isinstance(value, str):
            return f"must be {kind}, not a string"
        if isinstance(value, (list, tuple, np.ndarray)):
            return f"must be {kind}, not a list"
        if not isinstance(value, (int, float, np.integer, np.floating)):
            return f"must be {kind}, not {type(value).__name__}"
        if not math.isfinite(float(value)):
            return f"must be finite and {text}"
        return None if pred(float(value)) else f"must be {text}"

    return _rule(check, violation)


def _integer(minimum: int) -> Rule:
    def check(value: Any) -> str | None:
        ok = isinstance(value, (int, np.integer)) and not isinstance(value, (bool, np.bool_)) and value >= minimum
        return None if ok else f"must be an integer >= {minimum}"

    return _rule(check, minimum - 1)


def _boolean(value: Any) -> str | None:
    return None if isinstance(value, (bool, np.bool_)) else "must be true or false"


def _choice(*options: str) -> Rule:
    def check(value: Any) -> str | None:
        if value in options:
            return None
        near = difflib.get_close_matches(str(value), options, n=1)
        hint = f" (did you mean {near[0]!r}?)" if near else ""
        return f"must be one of {', '.join(repr(o) for o in options)}{hint}"

    return _rule(check, options[0][:-1] + "x")


_positive = _number(lambda v: v > 0, "> 0", 0.0)
_positive_or_auto = _number(lambda v: v > 0, "> 0", 0.0, auto=True)
_nonnegative = _number(lambda v: v >= 0, ">= 0", -1.0)
_at_least_one = _number(lambda v: v >= 1, ">= 1", 0.5)
_alpha_range = _number(lambda v: 0 < v < 2, "in (0, 2)", 2.0)
_share = _number(lambda v: 0 < v <= 1, "in (0, 1]", 0.0)
_boolean_rule = _rule(_boolean, "yes")


def _setting(default: Any, rule: Rule, doc: str) -> Any:
    return static_field(default, metadata={"rule": rule, "doc": doc})


@pytree_dataclass
class Settings:
    """ADMM settings (static: they select the compiled solver)."""

    section = "solver"
    rho: float = _setting(0.1, _positive, "ADMM step ρ on inequality rows")
    rho_eq_scale: float = _setting(1e3, _at_least_one, "ρ_eq = rho_eq_scale · ρ on equality rows")
    sigma: float = _setting(1e-6, _positive, "proximal weight σ on x")
    alpha: float = _setting(1.6, _alpha_range, "over-relaxation α")
    max_iter: int = _setting(4000, _integer(1), "iteration cap")
    inaccurate_after: int = _setting(0, _integer(0),
                                     "from this many iterations on, stop as SOLVED_INACCURATE once both residuals are within "
                                     "10× the tolerances (as at the cap); 0: off. Batches: a vmapped solve runs until its "
                                     "slowest instance stops, so this trims the stragglers (experiments/benchmarks/stragglers.py)")
    compaction_levels: int = _setting(2, _integer(0),
                                      "straggler compaction of a vmapped solve (qp/compaction.py): a batch of B iterates "
                                      "while more than ⌈B·compaction_fraction⌉ instances are undecided, then those are "
                                      "gathered into a sub-batch of that size, and so on for this many levels, the last one "
                                      "finishing; results scattered back. Same statuses, iterations and solutions as the "
                                      "plain loop; 0: off. Defaults measured on a GPU (experiments/benchmarks/results/issue16_gpu_20261222/)")
    compaction_fraction: float = _setting(0.25, _share, "sub-batch size of each compaction level as a share of the level "
                                          "above, in (0, 1] (rounded up)")
    compaction_min_batch: int = _setting(64, _integer(1), "compaction only for vmapped batches of at least this many "
                                         "instances (each level compiles another copy of the loop: small batches, "
                                         "tests among them, keep one)")
    check_every: int = _setting(5, _integer(1), "termination checked every k iterations")
    iteration_basis: str = _setting("eigen", _choice("eigen", "natural"),
                                    "coordinates of x between checks: \"eigen\" iterates x̂ = Bᵀx where the operator "
                                    "has an orthogonal basis B that diagonalizes its ADMM matrix (the structured IS-MPC "
                                    "operator: two products with a C×C matrix per iteration instead of four; "
                                    "docs/architecture.md#eigenbasis-iteration), \"natural\" iterates x itself; "
                                    "operators without such a basis always iterate x")
    eps_abs: float = _setting(1e-4, _positive, "absolute tolerance (∞-norm)")
    eps_rel: float = _setting(1e-4, _nonnegative, "relative tolerance (∞-norm)")
    eps_primal_infeasible: float | str = _setting(AUTO, _positive_or_auto,
                                                  "primal infeasibility tolerance; \"auto\": 1e-5 in float64, 1e-4 in float32")
    eps_dual_infeasible: float | str = _setting(AUTO, _positive_or_auto,
                                                "dual infeasibility tolerance; \"auto\": 1e-5 in float64, 1e-4 in float32")
    scaling_iterations: int = _setting(10, _integer(0), "Ruiz equilibration passes; 0 disables")
    adaptive_rho: bool = _setting(True, _boolean_rule, "OSQP-style ρ adaptation (dense: refactors, and off in solve_factored)")
    adaptive_rho_tolerance: float = _setting(5.0, _at_least_one, "adapt only when ρ changes by more than this factor")
    adaptive_rho_interval: int = _setting(50, _integer(1), "iterations between ρ updates (rounded up to a multiple of check_every)")
    rho_update: str = _setting(RHO_UPDATE, _choice(*RHO_UPDATES),
                               "ρ-update rule: \"osqp\" (OSQP's residual ratio) or \"floor_aware\" (OSQP's, except that where "
                               "OSQP would keep ρ while one residual is met and at its rounding floor and the other is not, "
                               "ρ moves by adaptive_rho_tolerance towards the unmet one; docs/architecture.md#rho-floor)")
    rho_update_floor: float = _setting(1e3, _positive,
                                       "floor_aware: a normalized residual at or below rho_update_floor · eps(dtype) is at its "
                                       "rounding floor (1.2e-4 in float32, 2.2e-13 in float64)")
    warm_start: bool = _setting(True, _boolean_rule, "warm-start each MPC step from the shifted previous solution")
    linear_solver: str = _setting("cholesky", _choice("cholesky", "inverse"), "K⁻¹r by Cholesky solves, or by an explicit inverse (mat-vec)")
    refinement_steps: int = _setting(-1, _integer(-1), "iterative-refinement passes of each dense K⁻¹r; -1: one for a float32 explicit inverse, else none")
    diff_regularization: float = _setting(1e-10, _positive, "relative regularization of the active-set KKT system in implicit differentiation")
    diff_refinement_steps: int = _setting(4, _integer(0), "iterative-refinement passes of that regularized KKT solve against "
                                          "the unregularized system, which remove the regularization's bias on "
                                          "ill-conditioned active sets, as OSQP's polishing refines its own solve ("
                                          "docs/deviations.md#kkt-refinement); 0: none")

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            msg = f.metadata["rule"](value)
            if msg is not None:
                shown = np.array2string(value, separator=", ", threshold=8) if isinstance(value, np.ndarray) else repr(value)
                raise ConfigError(f"{self.section}.{f.name} = {shown}: {msg}")

    def resolve(self, dtype) -> "Settings":
        """These settings with every "auto" replaced by its value for ``dtype`` (float32 or float64)."""
        name = "float64" if np.dtype(dtype) == np.float64 else "float32"
        auto = {f.name: INFEASIBILITY_TOLERANCE[name] for f in dataclasses.fields(self) if getattr(self, f.name) == AUTO}
        return replace(self, **auto) if auto else self
