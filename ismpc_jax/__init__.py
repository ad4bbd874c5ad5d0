"""ismpc-jax: differentiable, batched Intrinsically Stable MPC for humanoid gait generation."""

from ismpc_jax import config, lip, qp

__version__ = "0.1.0"

__all__ = ["config", "lip", "qp", "__version__"]
