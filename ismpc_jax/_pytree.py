"""Frozen dataclasses registered as JAX pytrees, with static (metadata) and traced (data) fields."""

from __future__ import annotations

import dataclasses
from typing import Any, TypeVar

import jax

T = TypeVar("T")

_STATIC = "static"


def static_field(default: Any = dataclasses.MISSING, **kwargs: Any) -> Any:
    """A field kept in the pytree's metadata: hashable, never traced, part of the jit cache key."""
    metadata = dict(kwargs.pop("metadata", {}))
    metadata[_STATIC] = True
    return dataclasses.field(default=default, metadata=metadata, **kwargs)


def field(default: Any = dataclasses.MISSING, **kwargs: Any) -> Any:
    """A traced field: a pytree leaf (or subtree) that can be vmapped and differentiated."""
    return dataclasses.field(default=default, **kwargs)


def is_static(f: dataclasses.Field) -> bool:
    return bool(f.metadata.get(_STATIC, False))


def pytree_dataclass(cls: type[T]) -> type[T]:
    """Make ``cls`` a frozen dataclass and register it as a pytree.

    Unflattening bypasses ``__init__`` (and so ``__post_init__`` validation): JAX rebuilds
    trees with tracers, ``None`` or axis specifications in the leaves, which must not be
    validated. Validation runs only when a user constructs the object, i.e. before tracing.
    """
    if not dataclasses.is_dataclass(cls) or not cls.__dataclass_params__.frozen:  # type: ignore[attr-defined]
        cls = dataclasses.dataclass(frozen=True, eq=False)(cls)
    fields = dataclasses.fields(cls)
    data_names = tuple(f.name for f in fields if not is_static(f))
    meta_names = tuple(f.name for f in fields if is_static(f))

    def flatten_with_keys(obj):
        children = tuple((jax.tree_util.GetAttrKey(n), getattr(obj, n)) for n in data_names)
        meta = tuple(getattr(obj, n) for n in meta_names)
        return children, meta

    def flatten(obj):
        return tuple(getattr(obj, n) for n in data_names), tuple(getattr(obj, n) for n in meta_names)

    def unflatten(meta, children):
        obj = object.__new__(cls)
        for n, v in zip(data_names, children):
            object.__setattr__(obj, n, v)
        for n, v in zip(meta_names, meta):
            object.__setattr__(obj, n, v)
        return obj

    jax.tree_util.register_pytree_with_keys(cls, flatten_with_keys, unflatten, flatten)
    cls._data_fields = data_names  # type: ignore[attr-defined]
    cls._static_fields = meta_names  # type: ignore[attr-defined]
    return cls


def replace(obj: T, **changes: Any) -> T:
    """``dataclasses.replace`` that skips validation (safe inside traced code)."""
    new = object.__new__(type(obj))
    for f in dataclasses.fields(obj):  # type: ignore[arg-type]
        object.__setattr__(new, f.name, changes.pop(f.name, getattr(obj, f.name)))
    if changes:
        raise TypeError(f"{type(obj).__name__} has no field(s) {sorted(changes)}")
    return new
