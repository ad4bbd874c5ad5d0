"""The tuner's objective J(θ): the slack surrogate of the failure indicator, aggregated by a mean or a CVaR, plus 𝒜(r).

Per draw b, x_b = log(1 + V_b/s_ref) with V_b = Σ_k ‖s_k^b‖₁ the slack of the relaxed closed loop
(zero exactly on the draws the hard loop survives, see ``ismpc_jax.tune``). The aggregate is
CVaR_α(x) = Σ_b w_b x_b with the empirical CVaR weights of :func:`cvar_weights` (the mean for α = 1),
and J = μ · CVaR_α(x) + λ · 𝒜(r). The gradient is the weighted sum of the per-draw gradients
(:func:`draw_terms`: vmapped ``value_and_grad`` of one draw, implicit through every QP), so that a batch of
10⁴ draws is evaluated in chunks of bounded memory (``chunk``).
"""

from __future__ import annotations

import functools

import jax
import numpy as np

from ismpc_jax.config import Config
from ismpc_jax.tune.spec import SLOPE, TuneSpec, with_params

__all__ = ["conservativeness", "cvar_weights", "cvar", "objective", "draw_terms", "value_and_grad_fn", "draw_keys",
           "indexed_keys", "slope_index"]


def conservativeness(cfg: Config, slope):
    """𝒜(r) (): share of the single-support ZMP box area removed by R(t), averaged over samples 1…C."""
    import jax.numpy as jnp

    from ismpc_jax import constraints

    C, delta = cfg.mpc.control_samples, cfg.mpc.sampling_time
    half = jnp.stack([jnp.asarray(cfg.robot.zmp_box_x), jnp.asarray(cfg.robot.zmp_box_y)]) / 2
    times = delta * jnp.arange(1, C + 1, dtype=half.dtype)
    R = constraints.restriction(times, slope, jnp.broadcast_to(half, (C, 2)), cfg.robust.restriction,
                                cfg.robust.restriction_margin)
    return jnp.mean(1 - jnp.prod(1 - R / half, axis=-1))


def cvar_weights(x, level):
    """Empirical CVaR weights w (B,) of the losses x (B,) at level α ∈ (0, 1]: Σ w x = CVaR_α(x), Σ w = 1.

    The ⌈αB⌉ largest x carry weight 1/(αB) each, the last of them the remainder (Rockafellar–Uryasev's
    minimizer t = the (1 − α)-quantile). Piecewise constant in x, so no gradient flows through them.
    """
    import jax
    import jax.numpy as jnp

    x = jax.lax.stop_gradient(jnp.asarray(x))
    B = x.shape[0]
    mass = level * B
    order = jnp.argsort(-x)  # descending
    rank = jnp.empty_like(order).at[order].set(jnp.arange(B))
    return jnp.clip(mass - rank, 0.0, 1.0).astype(x.dtype) / mass


def cvar(x, level):
    """CVaR_α(x) (): the mean of the largest α-share of x (B,), α ∈ (0, 1]; the maximum for α ≤ 1/B."""
    import jax.numpy as jnp

    return jnp.sum(cvar_weights(x, level) * x)


def _aggregate(spec: TuneSpec, x):
    import jax.numpy as jnp

    if not spec.chance:
        return jnp.mean(x)  # the mean surrogate, as before the chance constraint
    return cvar(x, spec.training_level)


def objective(spec: TuneSpec, cfg: Config, theta, keys):
    """J(θ) () and its parts for the draws ``keys`` (B, 2); traceable and differentiable in θ (P,).

    Returns (J, aux) with aux = {violation (B,) Σ_k ‖s_k‖₁ [m], area 𝒜, status_ok (B,) all QPs solved}.
    """
    import jax
    import jax.numpy as jnp

    from ismpc_jax import disturbances, ismpc
    from ismpc_jax.qp.problem import Status

    c = with_params(cfg, spec.params, theta)

    def one(key):
        traj = ismpc.simulate(c, disturbances.from_config(c, key), slack_penalty=spec.slack_penalty,
                              slack_quadratic=spec.slack_quadratic)
        v = jnp.sum(jnp.abs(traj.steps.violation))
        return v, jnp.all(traj.steps.status == Status.SOLVED)

    violation, ok = jax.vmap(one)(keys)
    area = conservativeness(c, c.robust.restriction_slope)
    x = jnp.log1p(violation / spec.violation_scale)
    J = spec.violation_weight * _aggregate(spec, x) + spec.area_weight * area
    return J, {"violation": violation, "area": area, "status_ok": ok}


@functools.partial(jax.jit, static_argnames=("params", "slack_penalty", "slack_quadratic"))
def draw_terms(cfg: Config, theta, keys, scale, params: tuple[str, ...], slack_penalty: float, slack_quadratic: float):
    """Per draw: x_b = log(1 + V_b/scale), V_b [m], all QPs solved, and ∇_θ x_b (B, P); jit-compiled once per config shape.

    ``scale`` = s_ref [m]; cfg is a jit argument (its traced leaves do not recompile).
    """
    import jax
    import jax.numpy as jnp

    from ismpc_jax import disturbances, ismpc
    from ismpc_jax.qp.problem import Status

    def one(key):
        def loss(th):
            c = with_params(cfg, params, th)
            traj = ismpc.simulate(c, disturbances.from_config(c, key), slack_penalty=slack_penalty,
                                  slack_quadratic=slack_quadratic)
            v = jnp.sum(jnp.abs(traj.steps.violation))
            return jnp.log1p(v / scale), (v, jnp.all(traj.steps.status == Status.SOLVED))

        (x, (v, ok)), g = jax.value_and_grad(loss, has_aux=True)(theta)
        return x, v, ok, g

    return jax.vmap(one)(keys)


def _chunked_value_and_grad(spec: TuneSpec, cfg: Config, keys, chunk: int):
    import jax
    import jax.numpy as jnp

    B = keys.shape[0]
    padded = -(-B // chunk) * chunk
    keys_p = jnp.concatenate([keys, jnp.broadcast_to(keys[:1], (padded - B, 2))]) if padded > B else keys
    area_vg = jax.jit(jax.value_and_grad(lambda th: conservativeness(with_params(cfg, spec.params, th),
                                                                     with_params(cfg, spec.params, th).robust.restriction_slope)))

    def value_and_grad(theta):
        parts = [draw_terms(cfg, theta, keys_p[i:i + chunk], spec.violation_scale, tuple(spec.params), spec.slack_penalty,
                            spec.slack_quadratic) for i in range(0, padded, chunk)]
        x, v, ok, g = (jnp.concatenate([p[j] for p in parts])[:B] for j in range(4))
        w = cvar_weights(x, spec.training_level) if spec.chance else jnp.full((B,), 1.0 / B, x.dtype)
        area, g_area = area_vg(theta)
        J = spec.violation_weight * jnp.sum(w * x) + spec.area_weight * area
        grad = spec.violation_weight * (w @ g) + spec.area_weight * g_area
        return (J, {"violation": v, "area": area, "status_ok": ok}), grad

    return value_and_grad


def value_and_grad_fn(spec: TuneSpec, cfg: Config, keys, chunk: int | None = None):
    """θ ↦ ((J, aux), ∇J) for fixed draws; reusable across ``tune`` calls that share (cfg, keys) and the weights.

    ``chunk`` (default ``spec.chunk``; 0: off): evaluate the draws ``chunk`` at a time (per-draw gradients,
    memory bounded by the chunk); off, the whole batch is one jit of ``value_and_grad(objective)``.
    """
    import jax

    chunk = spec.chunk if chunk is None else chunk
    if chunk:
        return _chunked_value_and_grad(spec, cfg, keys, int(chunk))
    return jax.jit(jax.value_and_grad(lambda th: objective(spec, cfg, th, keys), has_aux=True))


def draw_keys(seed: int, batch: int):
    """The mean surrogate's batch of PRNG keys (B, 2): ``split(PRNGKey(seed), B)``, one draw of (7.1)/(7.2) each."""
    import jax

    return jax.random.split(jax.random.PRNGKey(seed), batch)


def indexed_keys(seed: int, start: int, count: int):
    """Keys (count, 2) of the draws with indices start … start + count − 1: ``fold_in(PRNGKey(seed), index)``.

    For a fixed root key ``fold_in`` is the Threefry block cipher applied to the index, a bijection
    of 32-bit indices: draws with different indices have different keys, so index ranges that do not
    overlap (training, each certification round, the common test set) give disjoint keys by construction.
    """
    if start < 0 or start + count > 2**32:
        raise ValueError(f"indexed_keys: indices [{start}, {start + count}) leave the 32-bit range")
    return _indexed_keys(jax.random.PRNGKey(seed), np.uint32(start), count)


@functools.partial(jax.jit, static_argnums=2)
def _indexed_keys(root, start, count: int):
    import jax.numpy as jnp

    index = start + jnp.arange(count, dtype=jnp.uint32)
    return jax.vmap(lambda i: jax.random.fold_in(root, i))(index)


def slope_index(spec: TuneSpec) -> int:
    """Position of r in θ."""
    from ismpc_jax.tune.spec import parameter_sizes

    sizes = parameter_sizes(spec.base, spec.params)
    return int(np.sum(sizes[: spec.params.index(SLOPE)]))
