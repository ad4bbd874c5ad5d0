"""Disturbances on the CoM of the perturbed LIP (3.13)/(3.14), as vmappable pytrees of parameters.

A *signal* gives, at time t, the true disturbance w(t) (2,) [m/s²] acting on ẍ_c and ÿ_c, its
mid-range w_m^k (7.1) over the interval that contains t, and the jump that impulsive pushes
cause in the LIP state over a period. Classes:

* :class:`Constant` — w = value;
* :class:`Step` — a force switched on at ``onset``, rising linearly over ``ramp`` (0: a step);
* :class:`Sinusoid` — offset + amplitude · sin(ω t + φ);
* :class:`Slope` — the g·sin(angle) component of gravity along a downhill heading;
* :class:`Push` — an impulsive push: an instantaneous change of the CoM velocity at a time, in a direction;
* :class:`Bounded` — mid-range plus bounded variation (7.1)/(7.2), drawn from a PRNG key by :func:`bounded`;
* :class:`Envelope` — any signal switched on at a time and faded in over a ramp;
* :class:`Sum` — any of these added.

A :class:`Scenario` pairs a signal with what the controller is told, which is separate from the
true value: the true w, the mid-range w_m^k, an affine "partially known" gain·w + bias, or
nothing (the observer of ``ismpc_jax.observer`` then estimates it, or the scheme is nominal).
``ismpc.rollout(cfg, scenario)`` evaluates it once per re-solve period through :func:`sample_at`:
the plant sees w(t_k) held over the period (sample and hold), pushes act at their exact time
inside the period.

All parameters are traced leaves (only :attr:`Scenario.seen` is static), so a batch of
scenarios (pushes of different magnitudes, directions and times, random realizations from
different keys) goes through ``jax.vmap``.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
from jax import Array
from jax.typing import ArrayLike

from ismpc_jax._pytree import field, pytree_dataclass, static_field
from ismpc_jax.config import Config

__all__ = [
    "Constant",
    "Step",
    "Sinusoid",
    "Envelope",
    "Slope",
    "Push",
    "Bounded",
    "Sum",
    "Scenario",
    "Sample",
    "sample_at",
    "bounded",
    "push_from_impulse",
    "slope_range",
    "from_config",
    "SEEN",
]

SEEN = ("true", "midrange", "affine", "none")


def _zero_jump(t: Array) -> Array:
    return jnp.zeros((2, 3), jnp.result_type(t, float))


def _direction(angle: Array) -> Array:
    """Unit vector (2,) of a world-frame angle [rad]."""
    return jnp.stack([jnp.cos(angle), jnp.sin(angle)])


@pytree_dataclass
class Constant:
    """w(t) = value (2,) [m/s²]."""

    value: Array

    def __call__(self, t: ArrayLike) -> Array:
        return jnp.asarray(self.value) * jnp.ones_like(jnp.asarray(t, float))

    def midrange(self, t: ArrayLike) -> Array:
        return self(t)

    def jump(self, t0: ArrayLike, t1: ArrayLike, eta: ArrayLike) -> Array:
        return _zero_jump(jnp.asarray(t0))


@pytree_dataclass
class Step:
    """w(t) = value · clip((t − onset)/ramp, 0, 1) (2,) [m/s²]; ramp = 0 is a step at onset."""

    value: Array
    onset: Array
    ramp: Array

    def __call__(self, t: ArrayLike) -> Array:
        t = jnp.asarray(t, float)
        ramp = jnp.asarray(self.ramp)
        # a zero ramp is a step: use a unit divisor and compare instead of dividing by 0
        rising = jnp.clip((t - self.onset) / jnp.where(ramp > 0, ramp, 1.0), 0.0, 1.0)
        share = jnp.where(ramp > 0, rising, (t >= self.onset - 1e-9).astype(rising.dtype))
        return jnp.asarray(self.value) * share

    def midrange(self, t: ArrayLike) -> Array:
        return self(t)

    def jump(self, t0: ArrayLike, t1: ArrayLike, eta: ArrayLike) -> Array:
        return _zero_jump(jnp.asarray(t0))


@pytree_dataclass
class Envelope:
    """A signal switched on at ``onset`` and faded in linearly over ``ramp`` [s] (0: at once)."""

    signal: object
    onset: Array
    ramp: Array

    def share(self, t: ArrayLike) -> Array:
        """Envelope value in [0, 1] at t."""
        t = jnp.asarray(t, float)
        ramp = jnp.asarray(self.ramp)
        rising = jnp.clip((t - self.onset) / jnp.where(ramp > 0, ramp, 1.0), 0.0, 1.0)
        return jnp.where(ramp > 0, rising, (t >= self.onset - 1e-9).astype(rising.dtype))

    def __call__(self, t: ArrayLike) -> Array:
        return self.share(t) * self.signal(t)

    def midrange(self, t: ArrayLike) -> Array:
        return self.share(t) * self.signal.midrange(t)

    def jump(self, t0: ArrayLike, t1: ArrayLike, eta: ArrayLike) -> Array:
        return self.signal.jump(t0, t1, eta)


@pytree_dataclass
class Sinusoid:
    """w(t) = offset + amplitude · sin(frequency · t + phase) (2,) [m/s²]; frequency in rad/s."""

    offset: Array
    amplitude: Array
    frequency: Array
    phase: Array

    def __call__(self, t: ArrayLike) -> Array:
        return jnp.asarray(self.offset) + jnp.asarray(self.amplitude) * jnp.sin(self.frequency * t + self.phase)

    def midrange(self, t: ArrayLike) -> Array:
        return self(t)  # a smooth signal: its value at t_k is the causal choice

    def jump(self, t0: ArrayLike, t1: ArrayLike, eta: ArrayLike) -> Array:
        return _zero_jump(jnp.asarray(t0))


@pytree_dataclass
class Slope:
    """Walking on a slope: w = g sin(angle) along the downhill heading (2,) [m/s²] (Sect. 4.3, 7.6)."""

    angle: Array  # [rad]
    heading: Array  # [rad], world frame
    gravity: Array  # [m/s²]

    def __call__(self, t: ArrayLike) -> Array:
        w = self.gravity * jnp.sin(self.angle) * _direction(self.heading)
        return w * jnp.ones_like(jnp.asarray(t, float))

    def midrange(self, t: ArrayLike) -> Array:
        return self(t)

    def jump(self, t0: ArrayLike, t1: ArrayLike, eta: ArrayLike) -> Array:
        return _zero_jump(jnp.asarray(t0))


@pytree_dataclass
class Push:
    """Impulsive push: the CoM velocity jumps by ``velocity`` [m/s] along ``angle`` [rad] at ``time`` [s].

    It adds nothing to w; :meth:`jump` gives its exact effect on the LIP state at the end of the
    period that contains it (the push acts at its own time, not at the period's start).
    """

    time: Array
    angle: Array
    velocity: Array

    def __call__(self, t: ArrayLike) -> Array:
        return jnp.zeros(2, jnp.result_type(t, float))

    def midrange(self, t: ArrayLike) -> Array:
        return self(t)

    def jump(self, t0: ArrayLike, t1: ArrayLike, eta: ArrayLike) -> Array:
        """State increment (2, 3) at t1 of a push in [t0, t1): rows (x, y), columns (x_c, ẋ_c, x_z).

        A velocity change Δv at t_p evolves freely under the LIP (the ZMP is not affected):
        x_c gains Δv sinh(ητ)/η and ẋ_c gains Δv cosh(ητ), τ = t1 − t_p.
        """
        tol = 1e-9
        inside = (self.time >= t0 - tol) & (self.time < t1 - tol)
        # τ only where the push is in the period: outside it sinh(ητ) of a long run overflows (float32 beyond
        # ητ ≈ 89, e.g. 24.7 s at η 3.6) and inf·0 would make the jump NaN
        tau = jnp.where(inside, jnp.clip(t1 - self.time, 0.0, None), 0.0)
        dv = jnp.where(inside, self.velocity, 0.0) * _direction(self.angle)  # (2,)
        col = jnp.stack([jnp.sinh(eta * tau) / eta, jnp.cosh(eta * tau), jnp.zeros_like(tau)])
        return dv[:, None] * col[None, :]


def push_from_impulse(time: ArrayLike, angle: ArrayLike, impulse: ArrayLike, mass: ArrayLike) -> Push:
    """A push given as an impulse [N·s] on a robot of ``mass`` [kg]: Δv = impulse / mass."""
    return Push(jnp.asarray(time, float), jnp.asarray(angle, float), jnp.asarray(impulse, float) / jnp.asarray(mass, float))


def _index(t: Array, spacing: Array, n: int) -> Array:
    # the tolerance keeps t = kδ in interval k despite rounding in t/δ
    return jnp.clip(jnp.floor(t / spacing + 1e-6).astype(jnp.int32), 0, n - 1)


@pytree_dataclass
class Bounded:
    """Mid-range plus bounded variation (7.1): w(t) = w_m^k + Δw(t), tabulated.

    ``midranges`` (N, 2) holds w_m^k for the intervals [kδ, (k+1)δ), ``variation`` (M, 2) holds
    Δw on a finer grid of spacing ``resolution`` (piecewise constant). Built by :func:`bounded`,
    which guarantees |Δw| ≤ Δ_max and |w_m^{k+1} − w_m^k| ≤ Δ_max (7.2).
    """

    midranges: Array
    variation: Array
    interval: Array  # δ of (7.1) [s]
    resolution: Array  # spacing of the variation [s]

    def __call__(self, t: ArrayLike) -> Array:
        t = jnp.asarray(t, float)
        return self.midrange(t) + self.variation[_index(t, self.resolution, self.variation.shape[0])]

    def midrange(self, t: ArrayLike) -> Array:
        t = jnp.asarray(t, float)
        return self.midranges[_index(t, self.interval, self.midranges.shape[0])]

    def jump(self, t0: ArrayLike, t1: ArrayLike, eta: ArrayLike) -> Array:
        return _zero_jump(jnp.asarray(t0))


def bounded(key: Array, duration: float, interval: float, resolution: float, delta_max: ArrayLike,
            midrange: str = "constant", bias_share: ArrayLike = 0.5, limit: ArrayLike = 1.0,
            start: ArrayLike = (0.0, 0.0)) -> Bounded:
    """Draw a disturbance of the class (7.1)/(7.2) from a PRNG key (reproducible, vmappable over keys).

    The variation is Δw = Δ_max (β b + (1 − β) ξ_j): b ~ U[−1, 1]² once per draw (a persistent
    offset, the case that makes nominal IS-MPC drift), ξ_j ~ U[−1, 1]² per resolution step, and
    β = ``bias_share``. The mid-range is ``start`` ("constant", the case of Corollary 1), or a random
    walk ("walk") with increments Δ_max (β s + (1 − β) ζ_k), s a persistent trend and ζ_k ~ U[−1, 1]²,
    reflected at |w_m| = limit so that it stays bounded.

    Args:
        duration, interval, resolution: static [s]; tables cover [0, duration] with one spare entry.
        delta_max: Δ_max [m/s²].
    """
    if midrange not in ("constant", "walk"):
        raise ValueError(f"midrange = {midrange!r}: must be 'constant' or 'walk'")
    n = int(math.ceil(duration / interval - 1e-9)) + 1
    m = int(math.ceil(duration / resolution - 1e-9)) + 1
    k_bias, k_var, k_trend, k_walk = jax.random.split(key, 4)
    dtype = jnp.result_type(float)
    beta = jnp.asarray(bias_share, dtype)
    delta = jnp.asarray(delta_max, dtype)
    bias = jax.random.uniform(k_bias, (2,), dtype, -1.0, 1.0)
    xi = jax.random.uniform(k_var, (m, 2), dtype, -1.0, 1.0)
    variation = delta * (beta * bias + (1 - beta) * xi)
    start = jnp.broadcast_to(jnp.asarray(start, dtype), (2,))
    if midrange == "constant":
        mids = jnp.broadcast_to(start, (n, 2))
    else:
        trend = jax.random.uniform(k_trend, (2,), dtype, -1.0, 1.0)
        zeta = jax.random.uniform(k_walk, (n - 1, 2), dtype, -1.0, 1.0)
        steps = delta * (beta * trend + (1 - beta) * zeta)
        lim = jnp.asarray(limit, dtype)

        def walk(w, inc):
            nxt = w + inc
            nxt = jnp.where(jnp.abs(nxt) > lim, w - inc, nxt)  # reflect: the step keeps its size (7.2)
            return nxt, nxt

        _, rest = jax.lax.scan(walk, start, steps)
        mids = jnp.concatenate([start[None], rest], axis=0)
    return Bounded(mids, variation, jnp.asarray(interval, dtype), jnp.asarray(resolution, dtype))


@pytree_dataclass
class Sum:
    """The sum of signals (a tuple of any of the classes above)."""

    terms: tuple = field(default=())

    def __call__(self, t: ArrayLike) -> Array:
        return sum((term(t) for term in self.terms), jnp.zeros(2, jnp.result_type(t, float)))

    def midrange(self, t: ArrayLike) -> Array:
        return sum((term.midrange(t) for term in self.terms), jnp.zeros(2, jnp.result_type(t, float)))

    def jump(self, t0: ArrayLike, t1: ArrayLike, eta: ArrayLike) -> Array:
        return sum((term.jump(t0, t1, eta) for term in self.terms), _zero_jump(jnp.asarray(t0)))


@pytree_dataclass
class Sample:
    """A scenario evaluated over one period [t, t + period)."""

    true: Array  # (2,) w acting on the plant, held over the period [m/s²]
    known: Array  # (2,) what the controller is told [m/s²]
    jump: Array  # (2, 3) state increment at t + period from pushes in the period


@pytree_dataclass
class Scenario:
    """A signal and what the controller sees of it.

    ``seen``: "true" (known exactly), "midrange" (w_m^k of (7.1)), "affine" (partially known:
    gain ⊙ w + bias per axis; gain 0 gives a fixed assumed value), "none" (nothing).
    """

    signal: object
    gain: Array = field(default_factory=lambda: jnp.ones(2))
    bias: Array = field(default_factory=lambda: jnp.zeros(2))
    seen: str = static_field("true")

    def __post_init__(self) -> None:
        if self.seen not in SEEN:
            raise ValueError(f"seen = {self.seen!r}: must be one of {', '.join(map(repr, SEEN))}")

    def known(self, t: ArrayLike) -> Array:
        """The w (2,) the controller is told at t [m/s²]."""
        if self.seen == "true":
            return self.signal(t)
        if self.seen == "midrange":
            return self.signal.midrange(t)
        if self.seen == "affine":
            return self.gain * self.signal(t) + self.bias
        return jnp.zeros(2, jnp.result_type(t, float))

    def sample(self, t: ArrayLike, period: ArrayLike, eta: ArrayLike) -> Sample:
        """True w at t (held over the period), the known w, and the pushes' jump at t + period."""
        t = jnp.asarray(t)
        return Sample(self.signal(t), self.known(t), self.signal.jump(t, t + period, eta))


def slope_range(angle_min: ArrayLike, angle_max: ArrayLike, gravity: ArrayLike = 9.81) -> tuple[Array, Array]:
    """Mid-range w_m and Δ_max [m/s²] for a slope known to lie in [angle_min, angle_max] [rad] (Sect. 7.6)."""
    lo, hi = gravity * jnp.sin(angle_min), gravity * jnp.sin(angle_max)
    return (lo + hi) / 2, (hi - lo) / 2


def from_config(cfg: Config, key: Array | None = None) -> Scenario:
    """The scenario of ``cfg.disturbance`` (forces divided by robot.mass); ``key`` defaults to simulation.seed.

    Terms: a Step (force, onset, ramp), a Sinusoid under the same Envelope (onset, ramp), a Slope, a Push, and, when
    ``disturbance.random`` is not "none", a Bounded draw over the run with the MPC sampling time
    as the interval of (7.1) and the re-solve period as the resolution of the variation.
    """
    d, m = cfg.disturbance, cfg.robot.mass
    as_array = lambda v: jnp.asarray(v, jnp.result_type(float))  # noqa: E731
    terms = [
        Step(as_array(d.force) / m, as_array(d.onset), as_array(d.ramp)),
        Envelope(Sinusoid(jnp.zeros(2, jnp.result_type(float)), as_array(d.sinusoid_force) / m,
                          as_array(d.sinusoid_frequency), as_array(d.sinusoid_phase)), as_array(d.onset), as_array(d.ramp)),
        Slope(as_array(d.slope_angle), as_array(d.slope_heading), as_array(cfg.robot.gravity)),
        Push(as_array(d.push_time), as_array(d.push_angle), as_array(d.push_velocity)),
    ]
    if d.random != "none":
        key = jax.random.PRNGKey(cfg.simulation.seed) if key is None else key
        terms.append(bounded(key, cfg.simulation.duration, cfg.mpc.sampling_time, cfg.mpc.period, d.random_range,
                             d.random, d.random_bias, d.random_limit))
    return Scenario(Sum(tuple(terms)), as_array(d.seen_gain), as_array(d.seen_bias), d.seen)


def sample_at(scenario, time: ArrayLike, period: ArrayLike, eta: ArrayLike, dtype=None, state=None) -> Sample:
    """(true w (2,), known w (2,), jump (2, 3)) over [time, time + period), in ``dtype``; zeros for None.

    ``scenario``: None, a :class:`Scenario` (a pytree: it can be a jit/vmap argument), a function
    ``f(t, state) -> (true w, known w or None)`` (called with ``state``), or a tuple/list of these,
    summed. ``dtype`` defaults to that of ``time``.
    """
    dtype = jnp.result_type(time, float) if dtype is None else dtype
    true, known, jump = jnp.zeros(2, dtype), jnp.zeros(2, dtype), jnp.zeros((2, 3), dtype)
    parts = scenario if isinstance(scenario, (tuple, list)) else (scenario,)
    for part in parts:
        if part is None:
            continue
        if hasattr(part, "sample"):
            s = part.sample(time, period, eta)
            true, known, jump = true + s.true.astype(dtype), known + s.known.astype(dtype), jump + s.jump.astype(dtype)
        elif callable(part):
            w_true, w_known = part(time, state)
            true = true + jnp.asarray(w_true, dtype)
            known = known if w_known is None else known + jnp.asarray(w_known, dtype)
        else:
            raise TypeError(f"scenario = {part!r}: must be None, a disturbances.Scenario, a function f(t, state) -> "
                            "(true w, known w), or a tuple of these")
    return Sample(true, known, jump)
