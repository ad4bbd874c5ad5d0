"""Exceptions shared by modules that must not import each other (``config`` imports ``qp``'s settings)."""

from __future__ import annotations

__all__ = ["ConfigError"]


class ConfigError(ValueError):
    """Invalid configuration value: the message names the field, the value and the rule."""
