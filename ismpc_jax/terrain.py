"""The elevation map M_z of a world of stairs (Sect. 8.1): a 2.5-D grid of equal cells, horizontal patches.

Cell (i, j) covers [o_x + i r, o_x + (i+1) r) × [o_y + j r, o_y + (j+1) r), with o the origin and r the
resolution, and holds one height. The map is a pytree: the heights (n_x, n_y) and the origin (2,) are traced
leaves, the resolution is static, so a batch of equally shaped maps can be vmapped.
"""

from __future__ import annotations

import math

import jax.numpy as jnp
import numpy as np
from jax import Array

from ismpc_jax._pytree import field, pytree_dataclass, static_field

__all__ = [
    "OFF_MAP_HEIGHT",
    "ElevationMap",
    "footprint_window",
    "footprint_cells",
    "sole_flatness",
    "highest_under_sole",
    "rectangles_overlap",
]

OFF_MAP_HEIGHT = 0.0
"""Height [m] that :meth:`ElevationMap.height` returns off the map: the ground level of :meth:`from_boxes`."""

# A cell counts as under a sole only when they overlap by more than this fraction of a cell: cells that the
# sole's edge merely touches are not under it (exact arithmetic gives a zero-depth overlap there).
_TOUCH_FRACTION = 1e-3


@pytree_dataclass
class ElevationMap:
    """Heights (n_x, n_y) [m] of the cells, the map's lower-left corner ``origin`` (2,) [m], cell size [m]."""

    heights: Array = field()
    origin: Array = field()
    resolution: float = static_field()

    def __post_init__(self) -> None:
        heights = np.asarray(self.heights)
        if heights.ndim != 2 or min(heights.shape) < 1:
            raise ValueError(f"ElevationMap.heights: must be a non-empty (n_x, n_y) array, got shape {heights.shape}")
        if not np.all(np.isfinite(heights)):
            raise ValueError("ElevationMap.heights: must be finite")
        if np.shape(self.origin) != (2,) or not np.all(np.isfinite(self.origin)):
            raise ValueError(f"ElevationMap.origin: must be a finite (2,) array, got {self.origin!r}")
        if not (isinstance(self.resolution, (int, float)) and math.isfinite(self.resolution) and self.resolution > 0):
            raise ValueError(f"ElevationMap.resolution = {self.resolution!r}: must be a positive finite float [m]")

    @classmethod
    def from_boxes(cls, boxes, origin, size, resolution: float = 0.02, dtype=None) -> "ElevationMap":
        """Rasterize boxes (k, 5) rows [x_min, y_min, x_max, y_max, top_height] [m] on the map origin + [0, size].

        A cell takes the top height of the highest box that contains its centre (a box below 0, a ditch,
        replaces the ground too); a cell in no box is ground, height 0. Box edges on multiples of the
        resolution (from the origin) are rasterized exactly.
        """
        boxes = np.asarray(boxes, dtype=float)
        if boxes.size == 0:
            boxes = boxes.reshape(0, 5)
        if boxes.ndim != 2 or boxes.shape[1] != 5:
            raise ValueError(f"boxes: must be a (k, 5) array of [x_min, y_min, x_max, y_max, top_height], got shape {boxes.shape}")
        if not np.all(np.isfinite(boxes)):
            row = int(np.argwhere(~np.isfinite(boxes))[0, 0])
            raise ValueError(f"boxes[{row}] = {boxes[row].tolist()}: must be finite")
        for axis, (lo, hi) in enumerate(((0, 2), (1, 3))):
            bad = np.flatnonzero(boxes[:, hi] < boxes[:, lo])
            if bad.size:
                r, name = int(bad[0]), "xy"[axis]
                raise ValueError(
                    f"boxes[{r}]: negative size, {name}_max = {boxes[r, hi]:.6g} < {name}_min = {boxes[r, lo]:.6g} "
                    f"(allowed: {name}_max >= {name}_min)"
                )
        origin = np.asarray(origin, dtype=float)
        size = np.asarray(size, dtype=float)
        if origin.shape != (2,) or not np.all(np.isfinite(origin)):
            raise ValueError(f"origin = {origin.tolist()}: must be a finite (2,) array [m]")
        if size.shape != (2,) or not np.all(np.isfinite(size)) or np.any(size <= 0):
            raise ValueError(f"size = {size.tolist()}: must be a (2,) array of positive lengths [m]")
        if not (math.isfinite(resolution) and resolution > 0):
            raise ValueError(f"resolution = {resolution!r}: must be a positive length [m]")
        shape = np.maximum(np.ceil(size / resolution - 1e-9).astype(int), 1)
        cx = origin[0] + (np.arange(shape[0]) + 0.5) * resolution
        cy = origin[1] + (np.arange(shape[1]) + 0.5) * resolution
        heights = np.zeros(shape)
        covered = np.zeros(shape, bool)
        best = np.full(shape, -np.inf)
        for x0, y0, x1, y1, top in boxes:
            inside = ((cx >= x0) & (cx < x1))[:, None] & ((cy >= y0) & (cy < y1))[None, :]
            best = np.where(inside, np.maximum(best, top), best)
            covered |= inside
        heights = np.where(covered, best, heights)
        dtype = dtype or jnp.zeros(()).dtype
        return cls(jnp.asarray(heights, dtype), jnp.asarray(origin, dtype), float(resolution))

    @property
    def shape(self) -> tuple[int, int]:
        """Grid shape (n_x, n_y)."""
        return tuple(self.heights.shape[-2:])

    @property
    def size(self) -> Array:
        """Extent (2,) [m] of the map."""
        return jnp.asarray(self.shape, self.heights.dtype) * self.resolution

    def cell_index(self, xy: Array) -> Array:
        """Integer cell indices (..., 2) of points xy (..., 2) [m]; may be off the grid."""
        return jnp.floor((jnp.asarray(xy) - self.origin) / self.resolution).astype(jnp.int32)

    def _index_on_map(self, idx: Array) -> Array:
        n = jnp.asarray(self.shape, jnp.int32)
        return jnp.all((idx >= 0) & (idx < n), axis=-1)

    def _heights_at(self, idx: Array) -> Array:
        n = jnp.asarray(self.shape, jnp.int32)
        clipped = jnp.clip(idx, 0, n - 1)
        h = self.heights[clipped[..., 0], clipped[..., 1]]
        return jnp.where(self._index_on_map(idx), h, jnp.asarray(OFF_MAP_HEIGHT, self.heights.dtype))

    def on_map(self, xy: Array) -> Array:
        """Whether points xy (..., 2) [m] lie on the map; bool (...,)."""
        return self._index_on_map(self.cell_index(xy))

    def height(self, xy: Array) -> Array:
        """M_z(x, y) [m] at points xy (..., 2); OFF_MAP_HEIGHT where :meth:`on_map` is False."""
        return self._heights_at(self.cell_index(xy))


def footprint_window(length: float, width: float, resolution: float, margin: float = 0.0) -> int:
    """Half-size (cells) of the square window around a sole's centre cell that holds every cell under it."""
    return int(math.ceil((0.5 * math.hypot(length, width) + margin) / resolution)) + 1


def footprint_cells(emap: ElevationMap, pose: Array, length, width, window: int) -> tuple[Array, Array, Array]:
    """Cells of the (2w+1)² window around a sole (length × width [m], pose (x, y, θ)) and which lie under it.

    Returns heights (2w+1, 2w+1) [m], under (bool, same shape: the cell and the rotated rectangle overlap,
    by separating axes), and on_map (bool, same shape). ``window`` w from :func:`footprint_window`.
    """
    pose = jnp.asarray(pose)
    dtype = emap.heights.dtype
    r = emap.resolution
    centre = emap.cell_index(pose[:2])
    offsets = jnp.arange(-window, window + 1, dtype=jnp.int32)
    idx = centre + jnp.stack(jnp.meshgrid(offsets, offsets, indexing="ij"), axis=-1)
    cell_centre = emap.origin + (idx.astype(dtype) + 0.5) * r
    c, s = jnp.cos(pose[2]), jnp.sin(pose[2])
    a, b = 0.5 * jnp.asarray(length, dtype), 0.5 * jnp.asarray(width, dtype)
    d = cell_centre - pose[:2]
    half = 0.5 * r
    touch = _TOUCH_FRACTION * r
    # Separating axes of a square and a rectangle: the world axes and the sole's axes.
    on_x = jnp.abs(d[..., 0]) < half + a * jnp.abs(c) + b * jnp.abs(s) - touch
    on_y = jnp.abs(d[..., 1]) < half + a * jnp.abs(s) + b * jnp.abs(c) - touch
    cell_proj = half * (jnp.abs(c) + jnp.abs(s))
    on_u = jnp.abs(d[..., 0] * c + d[..., 1] * s) < a + cell_proj - touch
    on_v = jnp.abs(-d[..., 0] * s + d[..., 1] * c) < b + cell_proj - touch
    under = on_x & on_y & on_u & on_v
    return emap._heights_at(idx), under, emap._index_on_map(idx)


def sole_flatness(emap: ElevationMap, pose: Array, length, width, window: int, tol: float = 1e-5) -> tuple[Array, Array]:
    """R2: whether every cell under the sole at pose (x, y, θ) is on the map and has one height; and that height [m]."""
    h, under, on = footprint_cells(emap, pose, length, width, window)
    big = jnp.asarray(jnp.finfo(h.dtype).max, h.dtype)
    top = jnp.max(jnp.where(under, h, -big))
    bottom = jnp.min(jnp.where(under, h, big))
    flat = jnp.all(on | ~under) & (top - bottom <= tol) & jnp.any(under)
    return flat, jnp.where(flat, top, emap.height(pose[:2]))


def highest_under_sole(emap: ElevationMap, pose: Array, length, width, window: int) -> Array:
    """Highest terrain [m] under a sole (length × width) at pose (x, y, θ); OFF_MAP_HEIGHT for cells off the map."""
    h, under, _ = footprint_cells(emap, pose, length, width, window)
    return jnp.max(jnp.where(under, h, -jnp.inf))


def rectangles_overlap(pose_a: Array, pose_b: Array, length, width) -> Array:
    """Whether two soles (length × width [m]) at poses (x, y, θ) overlap in the plane (separating axes)."""
    pose_a, pose_b = jnp.asarray(pose_a), jnp.asarray(pose_b)
    d = pose_b[:2] - pose_a[:2]
    half = 0.5 * jnp.stack([jnp.asarray(length), jnp.asarray(width)]).astype(d.dtype)
    separated = jnp.asarray(False)
    for axis_pose in (pose_a, pose_b):
        c, s = jnp.cos(axis_pose[2]), jnp.sin(axis_pose[2])
        for ax in (jnp.stack([c, s]), jnp.stack([-s, c])):
            radius = 0.0
            for p in (pose_a, pose_b):
                cp, sp = jnp.cos(p[2]), jnp.sin(p[2])
                u, v = jnp.stack([cp, sp]), jnp.stack([-sp, cp])
                radius = radius + half[0] * jnp.abs(ax @ u) + half[1] * jnp.abs(ax @ v)
            separated = separated | (jnp.abs(d @ ax) >= radius)
    return ~separated
