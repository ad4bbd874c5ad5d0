"""A sweep's results folder read back: one row per instance, with rates and Clopper–Pearson intervals."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import numpy as np

from ismpc_jax import stats
from ismpc_jax.sweep.base import SweepError
from ismpc_jax.sweep.store import Store, chunk_name, read_chunk

__all__ = ["Results", "load"]


@dataclasses.dataclass
class Results:
    """Everything stored in a results folder, one row per instance (sorted by instance number)."""

    root: Path
    manifest: dict[str, Any]
    index: np.ndarray
    group: np.ndarray
    params: dict[str, np.ndarray]
    derived: dict[str, np.ndarray]
    outcome: dict[str, np.ndarray]
    missing: list[str]

    @property
    def complete(self) -> bool:
        return not self.missing

    @property
    def axes(self) -> list[dict[str, Any]]:
        return self.manifest["axes"]

    def axis(self, name: str) -> dict[str, Any]:
        for a in self.axes:
            if a["name"] == name:
                return a
        raise KeyError(f"no axis {name!r}; axes: {', '.join(a['name'] for a in self.axes)}")

    @property
    def success(self) -> str:
        return self.manifest["task"]["success"]

    def values(self, name: str) -> np.ndarray:
        """A column by name: an axis, a derived value or an outcome."""
        for table in (self.params, self.derived, self.outcome):
            if name in table:
                return table[name]
        raise KeyError(f"no column {name!r}")

    def rate(self, name: str | None = None, mask=None, confidence: float = 0.95, side: str = "two") -> stats.Rate:
        """Rate of a boolean outcome (default: the task's success flag) with a Clopper–Pearson interval."""
        col = np.asarray(self.values(name or self.success), dtype=bool)
        if mask is not None:
            col = col[np.asarray(mask, dtype=bool)]
        return stats.rate(col, confidence=confidence, side=side)

    def label(self, name: str, value: float) -> str:
        """Display form of an axis value (static choice axes store the position in their values)."""
        try:
            a = self.axis(name)
        except KeyError:
            return f"{value:.4g}"
        vals = a["values"]
        if a["static"] and vals and any(isinstance(v, (str, bool)) for v in vals):
            return str(vals[int(value)])
        return f"{value:.4g}"

    def as_dict(self) -> dict[str, np.ndarray]:
        out = {"index": self.index, "group": self.group}
        out.update(self.params)
        out.update(self.derived)
        out.update(self.outcome)
        return out


def load(out: str | Path) -> Results:
    """Read a results folder (complete or not)."""
    store = Store(out)
    manifest = store.read_manifest()
    parts: list[dict[str, np.ndarray]] = []
    groups: list[np.ndarray] = []
    missing = []
    for g in manifest["groups"]:
        for c in range(g["chunks"]):
            path = store.chunk_path(g["index"], c)
            if not path.exists():
                missing.append(chunk_name(g["index"], c))
                continue
            data = read_chunk(path)
            if data["meta"].get("hash") != manifest["hash"]:
                raise SweepError(f"{path}: belongs to another sweep (hash {data['meta'].get('hash')})")
            parts.append(data)
            groups.append(np.full(data["index"].shape, g["index"], np.int32))
    if not parts:
        empty = np.zeros(0)
        return Results(store.root, manifest, empty.astype(np.int64), empty.astype(np.int32), {}, {}, {}, missing)
    keys = [k for k in parts[0] if k != "meta"]
    cat = {k: np.concatenate([p[k] for p in parts]) for k in keys}
    order = np.argsort(cat["index"], kind="stable")
    cat = {k: v[order] for k, v in cat.items()}
    group = np.concatenate(groups)[order]
    if np.any(np.diff(cat["index"]) <= 0):
        raise SweepError(f"{out}: an instance appears twice in the chunk files")
    params = {k[6:]: v for k, v in cat.items() if k.startswith("param:")}
    derived = {k[8:]: v for k, v in cat.items() if k.startswith("derived:")}
    outcome = {k[4:]: v for k, v in cat.items() if k.startswith("out:")}
    return Results(store.root, manifest, cat["index"], group, params, derived, outcome, missing)
