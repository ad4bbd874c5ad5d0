"""The elevation map: rasterized boxes, height and on_map, footprint/R2 queries, pytree batching, errors."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from ismpc_jax.planner.checker import sole_points, terrain_height
from ismpc_jax.terrain import (
    OFF_MAP_HEIGHT,
    ElevationMap,
    footprint_cells,
    footprint_window,
    highest_under_sole,
    rectangles_overlap,
    sole_flatness,
)

BOXES = np.array([
    [0.20, 0.10, 0.60, 0.50, 0.10],
    [0.40, 0.30, 0.80, 0.70, 0.25],  # overlaps the first: the higher wins
    [1.00, 0.00, 1.40, 0.40, -0.12],  # a ditch below the ground
    [1.00, 0.00, 1.20, 0.20, -0.30],  # inside the ditch, lower: the ditch wins
])
ORIGIN, SIZE = np.array([-0.2, -0.3]), np.array([2.0, 1.4])


def make_map(dtype=jnp.float64):
    return ElevationMap.from_boxes(BOXES, ORIGIN, SIZE, 0.02, dtype)


@pytest.mark.parametrize("dtype", [jnp.float32, jnp.float64])
def test_height_matches_the_boxes(dtype):
    emap = make_map(dtype)
    assert emap.shape == (100, 70) and emap.heights.dtype == dtype
    rng = np.random.default_rng(0)
    xy = rng.uniform(ORIGIN, ORIGIN + SIZE, (5000, 2))
    got = np.asarray(emap.height(jnp.asarray(xy, dtype)))
    want = terrain_height(BOXES, xy)
    # A point within float rounding of a box edge may fall in either cell: compare away from the edges.
    edges = np.concatenate([BOXES[:, [0, 2]].ravel()[None] - xy[:, :1], BOXES[:, [1, 3]].ravel()[None] - xy[:, 1:]], 1)
    away = np.min(np.abs(edges), axis=1) > 1e-4
    np.testing.assert_allclose(got[away], want[away], atol=1e-6)
    assert np.isclose(float(emap.height(jnp.array([0.5, 0.4], dtype))), 0.25)  # overlap: highest
    assert np.isclose(float(emap.height(jnp.array([1.1, 0.1], dtype))), -0.12)  # ditch replaces the ground


def test_height_broadcasts_and_off_map():
    emap = make_map()
    xy = jnp.array([[[0.5, 0.4], [5.0, 0.0]], [[-1.0, 0.0], [0.0, 0.0]]])
    h, on = emap.height(xy), emap.on_map(xy)
    assert h.shape == (2, 2) and on.shape == (2, 2)
    np.testing.assert_array_equal(np.asarray(on), [[True, False], [False, True]])
    assert float(h[0, 1]) == OFF_MAP_HEIGHT and float(h[1, 0]) == OFF_MAP_HEIGHT


@pytest.mark.parametrize("row, column, name", [(1, (0, 2), "x"), (2, (1, 3), "y")])
def test_negative_size_box_is_rejected(row, column, name):
    boxes = BOXES.copy()
    boxes[row, column[1]] = boxes[row, column[0]] - 0.1
    with pytest.raises(ValueError, match=rf"boxes\[{row}\]: negative size, {name}_max = .* < {name}_min"):
        ElevationMap.from_boxes(boxes, ORIGIN, SIZE, 0.02)


def test_bad_map_arguments():
    with pytest.raises(ValueError, match=r"boxes: must be a \(k, 5\)"):
        ElevationMap.from_boxes(np.zeros((2, 4)), ORIGIN, SIZE, 0.02)
    with pytest.raises(ValueError, match=r"size = \[2.0, -1.0\]"):
        ElevationMap.from_boxes(BOXES, ORIGIN, [2.0, -1.0], 0.02)
    with pytest.raises(ValueError, match=r"resolution = 0"):
        ElevationMap.from_boxes(BOXES, ORIGIN, SIZE, 0)
    with pytest.raises(ValueError, match=r"boxes\[0\] .* must be finite"):
        ElevationMap.from_boxes([[0, 0, np.nan, 1, 0]], ORIGIN, SIZE, 0.02)


def _brute_flat(pose, length, width, shrink=0.0):
    pts = sole_points(np.asarray(pose), length - 2 * shrink, width - 2 * shrink, 0.003)
    on = np.all((pts >= ORIGIN) & (pts < ORIGIN + SIZE))
    h = terrain_height(BOXES, pts)
    return on and np.ptp(h) < 1e-9, h


@pytest.mark.parametrize("dtype", [jnp.float32, jnp.float64])
def test_sole_flatness_against_sampled_soles(dtype):
    """R2 from the grid agrees with soles sampled against the boxes: sound, and exact up to a 3 mm band."""
    emap = make_map(dtype)
    length, width = 0.22, 0.12
    window = footprint_window(length, width, emap.resolution)
    flat_fn = jax.jit(jax.vmap(lambda p: sole_flatness(emap, p, length, width, window)))
    rng = np.random.default_rng(1)
    poses = np.column_stack([rng.uniform(-0.1, 1.7, 600), rng.uniform(-0.2, 1.0, 600), rng.uniform(-np.pi, np.pi, 600)])
    flat, z = map(np.asarray, flat_fn(jnp.asarray(poses, dtype)))
    n_flat = n_not = 0
    for p, f, zz in zip(poses, flat, z):
        sampled_flat, h = _brute_flat(p, length, width)
        if f:  # sound: everything under the sole has the returned height
            n_flat += 1
            assert sampled_flat and np.allclose(h, zz, atol=1e-6), p
        elif not sampled_flat:
            n_not += 1
        if _brute_flat(p, length, width, shrink=-0.003)[0]:  # flat with a 3 mm margin: the grid must agree
            assert f, p
    assert n_flat > 50 and n_not > 50


def test_footprint_cells_are_the_cells_the_sole_overlaps():
    emap = make_map()
    pose = jnp.array([0.5, 0.3, 0.4])
    window = footprint_window(0.22, 0.12, emap.resolution)
    h, under, on = footprint_cells(emap, pose, 0.22, 0.12, window)
    # Brute force: a cell is under the sole iff a dense sample of the sole falls in it.
    pts = sole_points(np.asarray(pose), 0.22, 0.12, 0.001)
    hit = {tuple(c) for c in np.floor((pts - ORIGIN) / 0.02).astype(int)}
    centre = np.floor((np.asarray(pose[:2]) - ORIGIN) / 0.02).astype(int)
    got = {tuple(centre + np.array([i, j]) - window) for i, j in zip(*np.nonzero(np.asarray(under)))}
    assert got == hit
    assert float(highest_under_sole(emap, pose, 0.22, 0.12, window)) == pytest.approx(0.25)


def test_rectangles_overlap_against_sampling():
    rng = np.random.default_rng(2)
    fn = jax.jit(jax.vmap(lambda a, b: rectangles_overlap(a, b, 0.22, 0.12)))
    a = np.column_stack([np.zeros(400), np.zeros(400), rng.uniform(-np.pi, np.pi, 400)])
    b = np.column_stack([rng.uniform(-0.3, 0.3, 400), rng.uniform(-0.3, 0.3, 400), rng.uniform(-np.pi, np.pi, 400)])
    got = np.asarray(fn(jnp.asarray(a), jnp.asarray(b)))
    for pa, pb, g in zip(a, b, got):
        pts = sole_points(pb, 0.22, 0.12, 0.004)
        c, s = np.cos(pa[2]), np.sin(pa[2])
        local = (pts - pa[:2]) @ np.array([[c, -s], [s, c]])
        inside = np.any((np.abs(local[:, 0]) < 0.11) & (np.abs(local[:, 1]) < 0.06))
        if inside:
            assert g
        else:  # sampling may miss a sliver of overlap: then the overlap must be tiny
            if g:
                grown = (np.abs(local[:, 0]) < 0.11 + 0.004) & (np.abs(local[:, 1]) < 0.06 + 0.004)
                assert np.any(grown)


def test_map_is_a_pytree_batch_vmaps():
    maps = [make_map(), ElevationMap.from_boxes(BOXES[:1], ORIGIN, SIZE, 0.02, jnp.float64)]
    batch = jax.tree.map(lambda *x: jnp.stack(x), *maps)
    assert batch.resolution == 0.02
    h = jax.jit(jax.vmap(lambda m: m.height(jnp.array([0.5, 0.4]))))(batch)
    np.testing.assert_allclose(np.asarray(h), [0.25, 0.10])
    leaves, treedef = jax.tree.flatten(maps[0])
    assert len(leaves) == 2  # heights and origin are traced; the resolution is static


def test_sole_points_of_several_poses_are_each_poses_points_in_order():
    """The checker samples every swing pose at once (pose-major): bitwise the per-pose grids, concatenated."""
    poses = np.random.default_rng(4).normal(size=(5, 3))
    each = np.concatenate([sole_points(p, 0.22, 0.12, 0.01) for p in poses])
    assert np.array_equal(sole_points(poses, 0.22, 0.12, 0.01), each)
    assert sole_points(poses[0], 0.22, 0.12, 0.01).shape == (each.shape[0] // 5, 2)
