"""XLA_FLAGS for the subprocesses a test starts: the test session's optimization level (tests/conftest.py) plus extras."""

from __future__ import annotations

import os

LEVEL_FLAG = "--xla_backend_optimization_level"


def xla_flags(*extra: str) -> str:
    """The session's ``--xla_backend_optimization_level`` flag (if it set one) followed by ``extra``."""
    level = [f for f in os.environ.get("XLA_FLAGS", "").split() if f.startswith(LEVEL_FLAG)]
    return " ".join([*level, *extra])


# jax.jit's compiler_options for a program whose run, not its compile, dominates at the session's LLVM level 0 (a long
# closed loop of many ADMM iterations: the kernels run 2–6x slower at level 0, docs/testing.md#compile-bound): LLVM's
# default level 2 for that program alone. Its arithmetic is the same (no fast math at either level); its rounding may
# differ from a level-0 program's, so a test compares bitwise only programs of one level. Measured: Sim 1's 5 s
# standard-MPC loop (test_ismpc.py) compiles in 5.8 s instead of 3.6 and runs in 2.9 s instead of 13.6 (CPU s).
RUN_BOUND = {"xla_backend_optimization_level": 2}
