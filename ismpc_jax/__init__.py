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
CPU_FUSION_EMITTERS_FLAG = "--xla_cpu_use_fusion_emitters=false"
if "xla_cpu_use_fusion_emitters" not in _os.environ.get("XLA_FLAGS", ""):
    _os.environ["XLA_FLAGS"] = (_os.environ.get("XLA_FLAGS", "") + " " + CPU_FUSION_EMITTERS_FLAG).strip()

from ismpc_jax import config, lip, qp  # noqa: E402

__version__ = "0.1.0"

__all__ = ["config", "lip", "qp", "__version__"]
