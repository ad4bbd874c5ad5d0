"""Memory estimate of a closed-loop run before anything is traced, and the limit it is checked against.

A duration of 1e9 s or δ = 1e-5 s is a valid config whose run cannot fit in memory; tracing it would
allocate first and fail late (δ = 1e-5 s with the nao horizons builds 75 GiB of C×C matrices at trace
time). :func:`estimate` adds the dominant terms, :func:`check` refuses a run above the limit with the
numbers. It is an estimate of the largest terms, not a bound: XLA's temporaries come on top.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import os

import numpy as np

from ismpc_jax.config import Config, ConfigError

__all__ = ["ResourceError", "Estimate", "estimate", "step_output_bytes", "limit_bytes", "check", "GiB", "ENV_LIMIT"]

GiB = 1024**3
ENV_LIMIT = "ISMPC_MEMORY_LIMIT"  # in GiB
# vectors of QP size one MPC step keeps per instance (ADMM iterates, residuals, scalings, warm start, rows)
_WORKING_VECTORS = 32


class ResourceError(RuntimeError):
    """A run would need more memory than the limit allows (the CLI's exit 4)."""


@dataclasses.dataclass(frozen=True)
class Estimate:
    """Bytes of a run by term (``terms``: name -> bytes) and their total."""

    terms: dict[str, int]

    @property
    def total(self) -> int:
        return int(sum(self.terms.values()))

    def describe(self) -> str:
        parts = ", ".join(f"{name} {_gib(b)}" for name, b in self.terms.items() if b > 0)
        return f"{_gib(self.total)} ({parts})"


def _gib(n: float) -> str:
    return f"{n / GiB:.3g} GiB"


@functools.lru_cache(maxsize=4)
def step_output_bytes(itemsize: int) -> int:
    """Bytes of one MPC step's outputs (``ismpc.StepOutput``) with floats of ``itemsize`` bytes.

    The per-step shapes do not depend on the config (horizons enter only the QP), so they are read
    once from the abstract outputs of a one-step run of a small config.
    """
    import jax

    from ismpc_jax import config, ismpc

    tiny = config.override(config.preset("nao"), {"mpc.control_horizon": 0.05, "mpc.preview_horizon": 0.1,
                                                  "simulation.duration": 0.01})
    shapes = jax.eval_shape(lambda c: ismpc.simulate(c, steps=1).steps, tiny)
    total = 0
    for leaf in jax.tree.leaves(shapes):
        dtype = np.dtype(leaf.dtype)
        size = itemsize if np.issubdtype(dtype, np.floating) else dtype.itemsize
        total += int(np.prod(leaf.shape[1:], dtype=np.int64)) * size
    return total


def estimate(cfg: Config, batch: int = 1, itemsize: int = 4, per_step_outputs: bool = True) -> Estimate:
    """Dominant memory terms [bytes] of ``batch`` closed-loop runs of ``cfg`` with floats of ``itemsize`` bytes.

    ``per_step_outputs``: the run keeps every step's outputs (``ismpc.simulate``); False for a loop that
    reduces them as it goes (the sweeps' tasks).
    """
    from ismpc_jax import ismpc

    m = cfg.mpc
    C, P = m.control_samples, m.preview_samples
    K = ismpc.steps_in(cfg)
    n, rows = ismpc.qp_size(cfg)
    # the cumulative-sum eigenbasis (qp.structured): L, LᵀL and V, C×C in float64 while it is built, then V, Vᵀ,
    # L, L V and (L V)ᵀ as constants of the program (the last two: the eigenbasis iteration,
    # docs/architecture.md#eigenbasis-iteration)
    shared = 3 * C * C * 8 + 5 * C * C * itemsize
    if m.scheme == "standard":  # jerk map J, H = JᵀJ and the dense (2C)² ADMM matrix and its factor
        shared += (2 * C * C + 2 * (2 * C) ** 2) * itemsize
    if cfg.footstep_placement.automatic:  # the bordered operator's footstep columns, dense over the ZMP rows
        shared += 4 * n * (n - 2 * C) * itemsize
    per_instance = _WORKING_VECTORS * (n + rows + 2 * P)
    if cfg.footstep_placement.automatic:  # the bordered operator's Z, Zᵀ, VᵀZ and its transpose, (C, M) each
        per_instance += 4 * C * (n - 2 * C)
    if m.scheme == "standard":  # its ADMM matrix is rotated by each instance's footstep angles
        per_instance += 2 * (2 * C) ** 2
    working = batch * per_instance * itemsize
    outputs = batch * K * step_output_bytes(itemsize) if per_step_outputs else 0
    return Estimate({"per-step outputs": outputs, "QP matrices": shared, "per-instance working set": working})


def _available_bytes() -> int | None:
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        return None


def limit_bytes(limit_gib: float | None = None) -> tuple[int, str]:
    """(limit in bytes, where it comes from): ``limit_gib``, else $ISMPC_MEMORY_LIMIT [GiB], else 90 % of the
    available memory of the default device (host RAM on CPU), else 16 GiB."""
    source = "--memory-limit"
    if limit_gib is None and os.environ.get(ENV_LIMIT):
        raw = os.environ[ENV_LIMIT]
        try:
            limit_gib = float(raw)
        except ValueError:
            raise ConfigError(f"{ENV_LIMIT} = {raw!r}: must be a number of GiB") from None
        source = ENV_LIMIT
    if limit_gib is not None:
        if not (math.isfinite(limit_gib) and limit_gib > 0):
            raise ConfigError(f"{source} = {limit_gib!r}: must be a finite number of GiB > 0")
        return int(limit_gib * GiB), source
    import jax

    device = jax.local_devices()[0]  # this process's (jax.devices()[0] is process 0's under jax.distributed)
    if device.platform != "cpu":
        stats = device.memory_stats() or {}
        if "bytes_limit" in stats:
            return int(0.9 * stats["bytes_limit"]), f"90 % of {device.device_kind} memory"
    available = _available_bytes()
    if available:
        return int(0.9 * available), "90 % of the available memory"
    return 16 * GiB, "the fixed default"


def check(cfg: Config, batch: int = 1, itemsize: int = 4, limit_gib: float | None = None,
          per_step_outputs: bool = True) -> Estimate:
    """Raise ResourceError when the estimate exceeds the limit; return the estimate."""
    from ismpc_jax import ismpc

    est = estimate(cfg, batch, itemsize, per_step_outputs)
    limit, source = limit_bytes(limit_gib)
    if est.total > limit:
        K = ismpc.steps_in(cfg)
        raise ResourceError(
            f"the run needs about {est.describe()} for {K} MPC steps × {batch} instance(s), "
            f"C = {cfg.mpc.control_samples} control samples; the limit is {_gib(limit)} ({source}). "
            f"Shorten simulation.duration, raise mpc.sampling_time, or raise the limit with --memory-limit GiB "
            f"or {ENV_LIMIT}")
    return est
