"""Stage 2 point-cloud steps: the 5 mm voxel grid, the table crop, and Euclidean cluster extraction."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from bimanual_bench.perception.cloud import TableCrop, voxel_downsample
from bimanual_bench.perception.clustering import (
    cluster_labels,
    euclidean_clusters,
    kdtree_labels,
    largest_cluster_box,
)
from bimanual_bench.perception.synthetic import box_points

# --- voxel grid ----------------------------------------------------------------------------------------------------


def test_voxel_downsample_known_points():
    pts = np.array(
        [
            [1.0, 1.0, 1.0],
            [2.0, 2.0, 2.0],  # same 5 mm cube as the first: centroid (1.5, 1.5, 1.5)
            [6.0, 1.0, 1.0],  # cube (1, 0, 0)
            [-1.0, -1.0, -1.0],  # cube (-1, -1, -1)
            [5.0, 0.0, 0.0],  # on a cube face: belongs to the upper cube (floor), cube (1, 0, 0)
            [4.999, 4.999, 4.999],  # cube (0, 0, 0)
        ]
    )
    out = voxel_downsample(pts, 5.0)
    # Output in cube order: z-major, then y, then x.
    expected = [
        [-1.0, -1.0, -1.0],
        [(1 + 2 + 4.999) / 3, (1 + 2 + 4.999) / 3, (1 + 2 + 4.999) / 3],
        [5.5, 0.5, 0.5],
    ]
    assert np.allclose(out, expected)
    centroids, inverse = voxel_downsample(pts, 5.0, return_inverse=True)
    assert inverse.tolist() == [1, 1, 2, 0, 2, 1]
    assert np.allclose(centroids, out)


def test_voxel_downsample_grid_and_empty():
    # A 1 mm grid over a 10 mm cube: 1000 points in 2 x 2 x 2 cubes (the face at 10 mm starts new cubes).
    g = np.stack(np.meshgrid(*[np.arange(10.0)] * 3, indexing="ij"), -1).reshape(-1, 3)
    out = voxel_downsample(g, 5.0)
    assert len(out) == 8
    assert np.allclose(np.sort(out[:, 0]), [2] * 4 + [7] * 4)
    assert voxel_downsample(np.zeros((0, 3))).shape == (0, 3)
    with pytest.raises(ValueError, match="finite"):
        voxel_downsample(np.array([[np.nan, 0, 0]]))


def test_table_crop_is_a_closed_box_around_the_offsets():
    crop = TableCrop.from_cam_norm({"angle": 19, "offset_rl": 60, "offset_h": -810, "offset_d": -1300})
    assert crop.lower.tolist() == [-290, -830, -1650] and crop.upper.tolist() == [410, -790, -950]
    pts = np.array(
        [
            [60, -810, -1300],  # centre
            [410, -790, -950],  # corner: inside (closed box)
            [410.01, -810, -1300],
            [60, -789.9, -1300],  # 10 mm above the table top band: an object's bottom, kept
            [60, -831, -1300],
            [60, -810, -949],
        ],
        dtype=np.float32,
    )
    assert crop.inside(pts).tolist() == [True, True, False, False, False, False]
    cropped = crop.crop(pts)
    assert not cropped[:2].any() and np.array_equal(cropped[2:], pts[2:])


# --- clustering ----------------------------------------------------------------------------------------------------


def blob(centre, size=40.0, step=5.0):
    c = np.asarray(centre, dtype=np.float64)
    return box_points(np.array([c[0], c[0] + size, c[1], c[1] + size, c[2], c[2] + size]), step)


def test_clusters_of_separate_blobs():
    a = blob([0, 0, -1000])  # 9^3 = 729 points
    b = blob([100, 0, -1000], size=20)  # 125 points, 60 mm from a
    c = blob([0, 0, -1200], size=10)  # 27 points
    tiny = np.array([[500.0, 0, -1000], [510, 0, -1000]])  # 2 points: below the minimum size
    pts = np.concatenate([c, tiny, a, b])
    labels, count = cluster_labels(pts)
    assert count == 4
    clusters = euclidean_clusters(pts)
    assert [len(k) for k in clusters] == [729, 125, 27]
    assert np.array_equal(np.sort(clusters[0]), np.arange(29, 29 + 729))
    # Labels are numbered in the order of each cluster's first point.
    assert labels[0] == 0 and labels[27] == 1 and labels[29] == 2 and labels[-1] == 3


def test_neighbour_distance_is_inclusive():
    line = np.stack([np.arange(10) * 25.0, np.zeros(10), np.full(10, -1000.0)], axis=1)
    assert cluster_labels(line)[1] == 1
    assert cluster_labels(line * (25.001 / 25))[1] == 10
    assert cluster_labels(line, tolerance=24.999)[1] == 10


def test_chain_through_other_cells_is_one_cluster():
    # A helix of points 20 mm apart winds through many grid cells: still one connected component.
    t = np.arange(300) * 0.1
    pts = np.stack([200 * np.cos(t), 200 * np.sin(t), -1000 + 30 * t], axis=1)
    assert np.all(np.linalg.norm(np.diff(pts, axis=0), axis=1) <= 25)
    assert cluster_labels(pts)[1] == 1


def test_size_limits_5_to_25000():
    four = blob([0, 0, 0], size=5)[:4]
    five = blob([0, 0, 0], size=5)[:5]
    assert euclidean_clusters(four) == []
    assert [len(c) for c in euclidean_clusters(five)] == [5]
    # A 20 mm grid is connected through its 4 neighbours only (diagonals are 28 mm apart).
    big = np.stack(np.meshgrid(np.arange(125) * 20.0, np.arange(200) * 20.0, indexing="ij"), -1).reshape(-1, 2)
    big = np.column_stack([big, np.full(len(big), -1000.0)])
    assert len(big) == 25_000
    assert [len(c) for c in euclidean_clusters(big)] == [25_000]
    bigger = np.concatenate([big, [[125 * 20.0, 0.0, -1000.0]]])
    assert euclidean_clusters(bigger) == []  # 25 001 points: dropped, not split
    assert largest_cluster_box(bigger) is None


def test_largest_cluster_needs_a_z_extent():
    flat = np.stack(np.meshgrid(np.arange(20) * 5.0, np.arange(20) * 5.0, indexing="ij"), -1).reshape(-1, 2)
    flat = np.column_stack([flat, np.full(len(flat), -1000.0)])  # 400 points, all at z = -1000
    solid = blob([500, 0, -1000], size=20)  # 125 points
    box = largest_cluster_box(np.concatenate([flat, solid]))
    assert box.tolist() == [500, 520, 0, 20, -1000, -980]
    assert largest_cluster_box(flat) is None
    # The zeroed points of the original pipeline: a degenerate cluster at the origin is skipped.
    zeros = np.zeros((50, 3))
    assert largest_cluster_box(np.concatenate([zeros, solid])).tolist() == [500, 520, 0, 20, -1000, -980]


def test_largest_cluster_ties_go_to_the_first():
    a = blob([0, 0, -1000], size=10)
    b = blob([300, 0, -1000], size=10)
    assert largest_cluster_box(np.concatenate([b, a]))[0] == 300
    assert largest_cluster_box(np.concatenate([a, b]))[0] == 0


@settings(max_examples=60, deadline=None)
@given(
    n=st.integers(1, 300),
    scale=st.floats(5.0, 400.0),
    snap=st.booleans(),
    seed=st.integers(0, 2**32 - 1),
    tolerance=st.sampled_from([25.0, 10.0, 40.0]),
)
def test_clustering_matches_the_all_pairs_reference(n, scale, snap, seed, tolerance):
    rng = np.random.default_rng(seed)
    pts = rng.uniform(-scale, scale, (n, 3)) * rng.uniform(0.1, 1.0, 3) + rng.uniform(-3000, 3000, 3)
    if snap:  # many exact ties on cell faces
        pts = np.round(pts / 5) * 5
    assert all(np.array_equal(x, y) for x, y in zip(cluster_labels(pts, tolerance), kdtree_labels(pts, tolerance)))
    ours = largest_cluster_box(pts, tolerance)
    ref = largest_cluster_box(pts, tolerance, labeller=kdtree_labels)
    assert (ours is None and ref is None) or np.array_equal(ours, ref)


def test_clustering_of_a_noisy_scene_matches_the_reference():
    rng = np.random.default_rng(3)
    slabs = [[0, 150, 0, 150, -1000, -990], [0, 150, 0, 150, -1180, -1170], [400, 700, 0, 300, -2500, -2480]]
    pts = np.concatenate([box_points(np.array(s, dtype=float), 4.0) for s in slabs])
    pts += rng.normal(0, 3, pts.shape)
    pts = pts[rng.random(len(pts)) < 0.7]
    pts = voxel_downsample(pts)
    assert all(np.array_equal(x, y) for x, y in zip(cluster_labels(pts), kdtree_labels(pts)))


def test_cell_keys_pack_unpack_and_coarsen():
    from bimanual_bench.perception.cloud import KEY_STRIDES, coarsen_cells, pack_cells, unpack_cells

    rng = np.random.default_rng(4)
    cells = rng.integers(-20_000, 20_000, (500, 3))
    keys = pack_cells(cells[:, 0], cells[:, 1], cells[:, 2])
    assert np.array_equal(unpack_cells(keys), cells)
    for k in (2, 3):
        assert np.array_equal(unpack_cells(coarsen_cells(keys, k)), cells // k)
    # Sorting keys sorts cells z-major, then y, then x; neighbours are fixed key strides away.
    order = np.argsort(keys)
    assert np.array_equal(order, np.lexsort((cells[:, 0], cells[:, 1], cells[:, 2])))
    one = pack_cells(np.array([5]), np.array([-7]), np.array([9]))
    for axis, stride in enumerate(KEY_STRIDES):
        step = np.array([5, -7, 9])
        step[axis] += 1
        assert pack_cells(*[np.array([v]) for v in step])[0] == one[0] + stride


def test_given_sub_cells_must_be_small_enough():
    from bimanual_bench.perception.clustering import cell_clusters

    pts = blob([0, 0, 0], size=20)
    cells = np.zeros(len(pts), dtype=np.int64)
    with pytest.raises(ValueError, match="too large"):
        cell_clusters(pts, 25.0, cells=cells, cell_size=11.0)  # 11 · √6 = 26.9 > 25
    assert len(cell_clusters(pts, 25.0, cells=cells, cell_size=10.0).starts) == 1
