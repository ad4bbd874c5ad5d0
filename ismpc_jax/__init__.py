"""ismpc-jax: differentiable, batched Intrinsically Stable MPC for humanoid gait generation."""

import os as _os

# XLA's CPU backend calls LAPACK (OpenBLAS, through SciPy) from its own thread pool; OpenBLAS's threads
# on top of it made a 256×256 Cholesky 250× slower on the 2-core machine. Single-threaded OpenBLAS
# unless the user chose otherwise (effective only if OpenBLAS is not loaded yet).
_os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

# XLA's CPU backend compiles each fused kernel through its MLIR fusion emitters by default; its LLVM-IR
# emitters compile the nao closed loop in about half the time, results equal to rounding
# (docs/architecture.md#compile-time). Used unless XLA_FLAGS names the option (effective only if JAX has
# not started its CPU backend yet: import ismpc_jax first).
# Only with the jaxlib series it was measured on: XLA aborts the process on a flag it does not know, and a later
# series may drop this one (the GPU machines' jaxlib 0.11 was not checked), so other versions keep XLA's default.
CPU_FUSION_EMITTERS_FLAG = "--xla_cpu_use_fusion_emitters=false"
VERIFIED_JAXLIB_SERIES = ("0.10.",)


def _jaxlib_verified() -> bool:
    """Whether the installed jaxlib (read from its metadata, without importing it) is of a verified series."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("jaxlib").startswith(VERIFIED_JAXLIB_SERIES)
    except PackageNotFoundError:
        return False


if _jaxlib_verified() and "xla_cpu_use_fusion_emitters" not in _os.environ.get("XLA_FLAGS", ""):
    _os.environ["XLA_FLAGS"] = (_os.environ.get("XLA_FLAGS", "") + " " + CPU_FUSION_EMITTERS_FLAG).strip()

from ismpc_jax import config, lip, qp  # noqa: E402

__version__ = "0.1.0"

__all__ = ["config", "lip", "qp", "__version__"]
