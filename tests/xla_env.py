"""XLA_FLAGS for the subprocesses a test starts: the test session's optimization level (tests/conftest.py) plus extras."""

from __future__ import annotations

import os

LEVEL_FLAG = "--xla_backend_optimization_level"


def xla_flags(*extra: str) -> str:
    """The session's ``--xla_backend_optimization_level`` flag (if it set one) followed by ``extra``."""
    level = [f for f in os.environ.get("XLA_FLAGS", "").split() if f.startswith(LEVEL_FLAG)]
    return " ".join([*level, *extra])
