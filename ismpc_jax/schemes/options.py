"""Static options of an MPC step: the solve path and its penalties, and an optional scheme override."""

from __future__ import annotations

import dataclasses

from ismpc_jax._pytree import pytree_dataclass, static_field

__all__ = ["SOLVES", "StepOptions"]

# "operator": ADMM on the scheme's structured operator (skips frozen instances);
# "factored": qp.solve_factored, implicitly differentiable in the bounds;
# "relaxed": the stability rows softened by an exact ℓ1 penalty (qp.soft), dense qp.solve, differentiable.
SOLVES = ("operator", "factored", "relaxed")


@pytree_dataclass
@dataclasses.dataclass(frozen=True)
class StepOptions:
    """How ``ismpc.mpc_step`` solves (static pytree data: no leaves, part of the jit cache key; compared by value).

    ``slack_penalty`` and ``slack_quadratic`` are the ℓ1 and quadratic weights of the slack of the
    softened stability rows; used by ``solve = "relaxed"`` only. ``scheme``: a registered scheme
    name that replaces the config's (``schemes.scheme_name``); None: the config's.
    """

    solve: str = static_field("operator")
    slack_penalty: float = static_field(0.0)
    slack_quadratic: float = static_field(0.0)
    scheme: str | None = static_field(None)

    def __post_init__(self) -> None:
        if self.solve not in SOLVES:
            raise ValueError(f"solve = {self.solve!r}: must be one of {', '.join(map(repr, SOLVES))}")
        if self.solve == "relaxed" and not self.slack_penalty > 0:
            raise ValueError(f"slack_penalty = {self.slack_penalty!r}: solve = 'relaxed' needs slack_penalty > 0")
        if self.solve != "relaxed" and (self.slack_penalty != 0 or self.slack_quadratic != 0):
            raise ValueError(f"slack_penalty = {self.slack_penalty!r}, slack_quadratic = {self.slack_quadratic!r}: "
                             f"must be 0 unless solve = 'relaxed' (got solve = {self.solve!r})")
        if self.slack_quadratic < 0:
            raise ValueError(f"slack_quadratic = {self.slack_quadratic!r}: must be >= 0")

    @classmethod
    def from_flags(cls, differentiable: bool = False, slack_penalty: float = 0.0, slack_quadratic: float = 0.0,
                   scheme: str | None = None) -> "StepOptions":
        """The options of the loose flags of ``mpc_step``/``simulate``: slack_penalty > 0 is "relaxed", then differentiable."""
        if slack_penalty > 0:
            return cls("relaxed", float(slack_penalty), float(slack_quadratic), scheme)
        return cls("factored" if differentiable else "operator", 0.0, 0.0, scheme)
