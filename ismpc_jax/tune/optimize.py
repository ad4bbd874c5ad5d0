"""Adam (optax) on the tuner's objective J(θ), with θ projected onto its admissible set after each step."""

from __future__ import annotations

import time

import numpy as np

from ismpc_jax import config
from ismpc_jax.tune.loss import draw_keys, indexed_keys, value_and_grad_fn
from ismpc_jax.tune.spec import TuneSpec, initial_theta, project, step_scales

__all__ = ["training_keys", "tune"]


def training_keys(spec: TuneSpec):
    """The training draws' keys (B, 2): ``draw_keys(seed, B)`` for the mean surrogate; with a target failure,
    ``indexed_keys(seed, 0, B)``, indices 0 … B − 1, below every certification draw's."""
    return indexed_keys(spec.seed, 0, spec.batch) if spec.chance else draw_keys(spec.seed, spec.batch)


def tune(spec: TuneSpec, progress=None, value_and_grad=None) -> dict[str, np.ndarray]:
    """Adam on J(θ) over the spec's draws. Returns the history: theta (S+1, P), loss, violation, area, grad (S+1, P), ...

    Row s of theta is θ before step s (the last row: the last iterate); loss[s] etc. are at theta[s].
    ``value_and_grad``: a ``value_and_grad_fn`` of the same spec's config and draws (skips a compile).
    violating_draws counts draws with V_b > s_ref.
    """
    import jax.numpy as jnp
    import optax

    cfg = config.cast(spec.base)
    theta = jnp.asarray(initial_theta(spec), jnp.zeros(()).dtype)
    if value_and_grad is None:
        value_and_grad = value_and_grad_fn(spec, cfg, training_keys(spec))
    opt = optax.adam(optax.cosine_decay_schedule(spec.learning_rate, spec.steps, alpha=0.05), b1=spec.beta1,
                     b2=spec.beta2)
    state = opt.init(theta)
    scales = jnp.asarray(step_scales(spec), theta.dtype)
    hist: dict[str, list] = {k: [] for k in ("theta", "loss", "violation_mean", "violating_draws", "area", "grad",
                                             "solved_draws", "seconds")}
    for step in range(spec.steps + 1):
        t0 = time.perf_counter()
        (J, aux), g = value_and_grad(theta)
        J = float(J)
        hist["theta"].append(np.asarray(theta))
        hist["loss"].append(J)
        hist["violation_mean"].append(float(jnp.mean(aux["violation"])))
        hist["violating_draws"].append(int(jnp.sum(aux["violation"] > spec.violation_scale)))
        hist["area"].append(float(aux["area"]))
        hist["grad"].append(np.asarray(g))
        hist["solved_draws"].append(int(jnp.sum(aux["status_ok"])))
        hist["seconds"].append(time.perf_counter() - t0)
        if progress is not None:
            progress(step, hist)
        if step == spec.steps:
            break
        updates, state = opt.update(g, state, theta)
        if spec.step_scale:
            updates = updates * scales
        theta = project(spec, optax.apply_updates(theta, updates))  # r ≥ 0 (and the other fields' ranges)
    return {k: np.asarray(v) for k, v in hist.items()}
