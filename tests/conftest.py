"""Test-wide settings: float64 on (accuracy tests compare against references in float64).

Tests that exercise float32 pass float32 arrays explicitly; the solver and models follow
the dtype of their inputs. Warnings are errors (pyproject.toml).
"""

import os

os.environ.setdefault("XLA_FLAGS", "")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # see ismpc_jax/__init__.py
import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)
