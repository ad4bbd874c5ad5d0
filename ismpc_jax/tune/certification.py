"""Certification of a tuned θ: the one-sided Clopper–Pearson bound on its failure rate, on fresh draws, round by round.

Round j = 1 … R_max runs θ_j on n draws never used before (indices after the training draws and
the earlier rounds: ``loss.indexed_keys``, disjoint by construction), counts the failures k_j
and bounds the failure probability by the one-sided Clopper–Pearson upper bound U_j at confidence
1 − β/R_max. θ_j is certified, and the rounds stop, when U_j ≤ ε. Otherwise the margin is raised,
θ_{j+1} = ``raise_margin(θ_j)`` (the tuner's rule: r ← max(margin_factor · r, r_max/10), r_max = d/(2T_c) of (7.7)), and the next round draws anew.
The rule is fixed before any certification draw is seen, so θ_j depends only on the training draws;
each round errs (certifies a θ whose failure probability exceeds ε) with probability ≤ β/R_max, and
by the union bound (Bonferroni) the procedure does with probability ≤ β over all its rounds.

Failure is whatever the ``failure(θ, keys) -> bool (n,)`` function says: the default is the hard
(not relaxed) LIP closed loop (``restriction_search.restriction_failure``: a QP that is not solved
stops the walk, docs/statuses.md); an MJX rollout's status fits the same slot.
"""

from __future__ import annotations

import dataclasses
import time
from typing import Any, Callable

import jax
import jax.numpy as jnp
import numpy as np

from ismpc_jax import stats
from ismpc_jax.config import Config
from ismpc_jax.tune.loss import indexed_keys, slope_index
from ismpc_jax.tune.spec import TuneSpec, per_round_confidence, with_params

__all__ = ["Round", "Certificate", "closed_loop_failures", "lip_failure", "count_failures", "margin_rule", "certify",
           "certify_spec"]

Failure = Callable[[Any, Any], Any]  # (θ (P,), keys (n, 2)) -> failed (n,) bool


@dataclasses.dataclass(frozen=True)
class Round:
    """One certification round: θ on ``draws`` fresh draws with indices [first_draw, first_draw + draws)."""

    index: int
    theta: tuple[float, ...]
    r: float  # [m/s]
    first_draw: int
    draws: int
    failures: int
    upper: float  # one-sided Clopper–Pearson upper bound at ``confidence``
    confidence: float  # 1 − β/R_max
    certified: bool
    seconds: float

    @property
    def rate(self) -> float:
        return self.failures / self.draws

    def as_dict(self) -> dict[str, Any]:
        return {**dataclasses.asdict(self), "theta": list(self.theta), "rate": self.rate,
                "key_indices": [self.first_draw, self.first_draw + self.draws]}


@dataclasses.dataclass(frozen=True)
class Certificate:
    """All rounds of a certification and the verdict: ``certified`` (the last round's U ≤ ε) or ``not certified``."""

    target_failure: float  # ε
    confidence: float  # 1 − β, over all rounds together
    rounds_max: int
    rounds: tuple[Round, ...]
    seed: int

    @property
    def certified(self) -> bool:
        return bool(self.rounds) and self.rounds[-1].certified

    @property
    def verdict(self) -> str:
        return "certified" if self.certified else "not certified"

    @property
    def theta(self) -> tuple[float, ...]:
        """The certified θ (or, not certified, the last one tried)."""
        return self.rounds[-1].theta

    def as_dict(self) -> dict[str, Any]:
        last = self.rounds[-1]
        return {"verdict": self.verdict, "target_failure": self.target_failure, "confidence": self.confidence,
                "beta": 1.0 - self.confidence, "rounds_max": self.rounds_max,
                "per_round_confidence": per_round_confidence(self.confidence, self.rounds_max),
                "multiplicity": f"Bonferroni: each of at most {self.rounds_max} rounds tested at beta/{self.rounds_max}",
                "seed": self.seed, "theta": list(last.theta), "r": last.r, "failures": last.failures,
                "draws": last.draws, "upper_bound": last.upper,
                "certification_draws": int(sum(r.draws for r in self.rounds)),
                "rounds": [r.as_dict() for r in self.rounds]}


@jax.jit
def closed_loop_failures(cfg: Config, keys):
    """Whether the hard closed loop of cfg fails on each draw ``disturbances.from_config(cfg, key)`` (n,) bool."""
    from ismpc_jax import disturbances, restriction_search

    def one(key):
        step, _ = restriction_search.restriction_failure(cfg, disturbances.from_config(cfg, key),
                                                         cfg.robust.restriction_slope)
        return step >= 0

    return jax.vmap(one)(keys)


def lip_failure(spec: TuneSpec, cfg: Config | None = None) -> Failure:
    """The LIP closed loop's failure at θ: ``closed_loop_failures`` of ``with_params(cfg, params, θ)``."""
    from ismpc_jax import config

    cfg = config.cast(spec.base) if cfg is None else cfg

    def failure(theta, keys):
        return closed_loop_failures(with_params(cfg, spec.params, jnp.asarray(theta, cfg.robust.restriction_slope.dtype)),
                                    keys)

    return failure


def count_failures(failure: Failure, theta, keys, chunk: int) -> np.ndarray:
    """failure(θ, ·) over ``keys`` (n, 2), ``chunk`` draws at a time (the last chunk padded): failed (n,) bool."""
    keys = jnp.asarray(keys)
    n = keys.shape[0]
    chunk = max(1, min(int(chunk), n))
    out = []
    for i in range(0, n, chunk):
        part = keys[i:i + chunk]
        m = part.shape[0]
        if m < chunk:  # one compiled shape
            part = jnp.concatenate([part, jnp.broadcast_to(part[:1], (chunk - m, 2))])
        out.append(np.asarray(failure(theta, part))[:m])
    return np.concatenate(out).astype(bool)


def margin_rule(spec: TuneSpec, floor: float) -> Callable[[np.ndarray], np.ndarray]:
    """θ ↦ θ with r ← max(margin_factor · r, floor): r scaled up (from r = 0: to ``floor`` [m/s])."""
    i = slope_index(spec)
    factor = spec.margin_factor

    def rule(theta):
        theta = np.array(theta, float)
        theta[i] = max(factor * theta[i], floor)
        return theta

    return rule


def certify(failure: Failure, theta, *, target_failure: float, confidence: float, draws: int, rounds: int, seed: int,
            start: int, chunk: int, raise_margin: Callable[[np.ndarray], np.ndarray], slope_at: int = 0,
            progress: Callable[[Round], None] | None = None) -> Certificate:
    """Rounds of Clopper–Pearson certification of θ (module docstring); draws of round j have indices start + (j−1)·n …

    Args: failure(θ, keys) -> (n,) bool; target_failure ε; confidence 1 − β over all rounds; draws n per round;
    rounds R_max; seed: the root of ``indexed_keys``; chunk: draws per failure call; raise_margin: θ_j ↦ θ_{j+1};
    slope_at: r's index in θ (reported).
    """
    level = per_round_confidence(confidence, rounds)
    theta = np.asarray(theta, float)
    done = []
    for j in range(rounds):
        t0 = time.perf_counter()
        first = start + j * draws
        failed = count_failures(failure, theta, indexed_keys(seed, first, draws), chunk)
        k = int(failed.sum())
        upper = stats.upper_bound(k, draws, level)
        rnd = Round(j + 1, tuple(float(v) for v in theta), float(theta[slope_at]), first, draws, k, upper, level,
                    upper <= target_failure, time.perf_counter() - t0)
        done.append(rnd)
        if progress is not None:
            progress(rnd)
        if rnd.certified:
            break
        theta = raise_margin(theta)
    return Certificate(target_failure, confidence, rounds, tuple(done), seed)


def certify_spec(spec: TuneSpec, theta, failure: Failure | None = None, progress=None) -> Certificate:
    """``certify`` with the spec's ε, confidence, n, R_max, chunk and margin rule; draws after the training batch."""
    from ismpc_jax import robust

    cfg = spec.base
    floor = 0.1 * float(robust.max_restriction_slope(min(float(cfg.robot.zmp_box_x), float(cfg.robot.zmp_box_y)),
                                                     cfg.mpc.control_horizon))
    return certify(lip_failure(spec) if failure is None else failure, theta, target_failure=spec.target_failure,
                   confidence=spec.confidence, draws=spec.certify_draws, rounds=spec.certify_rounds, seed=spec.seed,
                   start=spec.batch, chunk=spec.certify_chunk, raise_margin=margin_rule(spec, floor),
                   slope_at=slope_index(spec), progress=progress)
