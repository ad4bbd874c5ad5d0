"""Reproducible random numbers of a sweep: words and uniforms that depend only on (seed, stream, instance number).

A random axis, a family's per-instance draw or key, all come from here, so a value does not change
with the chunking, the device count or the other axes.
"""

from __future__ import annotations

import zlib
from typing import Callable

import numpy as np

from ismpc_jax.sweep.base import SweepError

__all__ = ["random_words", "uniforms"]


def _stream_id(name: str) -> int:
    return zlib.crc32(name.encode()) & 0x7FFFFFFF


_WORDS_CACHE: dict[tuple, Callable] = {}


def random_words(seed: int, stream: str, index: np.ndarray, count: int) -> np.ndarray:
    """(B, count) uint32 words that depend only on (seed, stream, instance number).

    threefry2x32: key(seed) → fold_in(stream id) → fold_in(instance number) → bits. Computed
    on the CPU, so any machine gives the same words.
    """
    import jax
    import jax.numpy as jnp

    index = np.asarray(index, dtype=np.int64)
    if index.size and (index.min() < 0 or index.max() >= 2**31):
        raise SweepError(f"instance numbers must lie in [0, 2^31), got [{index.min()}, {index.max()}]")
    fn = _WORDS_CACHE.get(count)
    if fn is None:
        def words(seed_, stream_, idx):
            base = jax.random.fold_in(jax.random.key(seed_, impl="threefry2x32"), stream_)
            return jax.vmap(lambda i: jax.random.bits(jax.random.fold_in(base, i), (count,), jnp.uint32))(idx)

        fn = _WORDS_CACHE[count] = jax.jit(words)
    cpu = jax.local_devices(backend="cpu")[0]  # this process's (under jax.distributed, devices("cpu")[0] is process 0's)
    with jax.default_device(cpu):
        out = fn(np.uint32(seed & 0xFFFFFFFF), np.uint32(_stream_id(stream)), jnp.asarray(index.astype(np.uint32)))
    return np.asarray(out, dtype=np.uint32).reshape(index.shape[0], count)


def uniforms(seed: int, stream: str, index: np.ndarray, count: int = 1) -> np.ndarray:
    """(B, count) float64 uniforms in (0, 1) with 53 random bits, from ``random_words``."""
    w = random_words(seed, stream, index, 2 * count).astype(np.uint64)
    a, b = w[:, 0::2] >> np.uint64(5), w[:, 1::2] >> np.uint64(6)
    u = (a.astype(np.float64) * 67108864.0 + b.astype(np.float64) + 0.5) / 9007199254740992.0
    return u

