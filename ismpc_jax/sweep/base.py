"""What every sweep module shares: the sweep's error type and the storage format number."""

from __future__ import annotations

from ismpc_jax.config import ConfigError

__all__ = ["SweepError", "FORMAT"]

FORMAT = 1  # storage/hash format; bump when the meaning of stored results changes


class SweepError(ConfigError):
    """Invalid sweep declaration or results folder; the message says what and how to fix it."""
