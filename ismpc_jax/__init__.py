"""ismpc-jax: differentiable, batched Intrinsically Stable MPC for humanoid gait generation."""

import os as _os

# XLA's CPU backend calls LAPACK (OpenBLAS, through SciPy) from its own thread pool; OpenBLAS's threads
# on top of it made a 256×256 Cholesky 250× slower on the 2-core machine. Single-threaded OpenBLAS
# unless the user chose otherwise (effective only if OpenBLAS is not loaded yet).
_os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from ismpc_jax import config, lip, qp  # noqa: E402

__version__ = "0.1.0"

__all__ = ["config", "lip", "qp", "__version__"]
