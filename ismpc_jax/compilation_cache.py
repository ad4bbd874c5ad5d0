"""Persistent compilation cache: compiled XLA programs kept on disk and reused by later processes.

``ismpc --compilation-cache DIR …`` (or the environment variable ``ISMPC_COMPILATION_CACHE=DIR``) turns it
on for a command; ``enable(DIR)`` for a library user. A second run of the same command with the same
config structure then loads its programs instead of compiling them (the closed loop's XLA compile is most
of a short run's wall time). Entries are keyed by JAX on the program, the JAX version and the device, so a
stale or foreign cache is never used wrongly, only missed.
"""

from __future__ import annotations

import os
from pathlib import Path

__all__ = ["ENVIRONMENT", "enable", "from_environment"]

ENVIRONMENT = "ISMPC_COMPILATION_CACHE"


def enable(directory: str | Path, option: str = "--compilation-cache") -> Path:
    """Use ``directory`` (created if missing) as JAX's persistent compilation cache; OutputError if it cannot be."""
    import jax
    from jax.experimental.compilation_cache.compilation_cache import reset_cache

    from ismpc_jax.exit_codes import check_writable_folder, prepare_output

    path = prepare_output(directory, option)
    check_writable_folder(path, option)
    jax.config.update("jax_compilation_cache_dir", str(path))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)  # the small programs of a run as well
    reset_cache()  # JAX decides at its first compile whether a cache is used: decide again
    return path


def from_environment() -> Path | None:
    """``enable`` the folder named by ``ISMPC_COMPILATION_CACHE``, if set and not empty."""
    value = os.environ.get(ENVIRONMENT, "")
    return enable(value, ENVIRONMENT) if value else None
