"""Euclidean cluster extraction: connected components of the graph "two points are at most 25 mm apart".

This is PCL's ``EuclideanClusterExtraction`` (a cluster is a connected component; components with fewer than
``min_size`` or more than ``max_size`` points are dropped, not split), computed without enumerating every pair of
neighbours, which on a 5 mm grid with a 25 mm tolerance is ~30 pairs per point (:func:`kdtree_labels` is that plain
way, kept as the reference):

1. **Certain edges.** Space is cut into cubic sub-cells of size ``s`` with ``s·√6 ≤ r`` (``r`` the tolerance):
   ``r/√6`` by default, and 10 mm in stage 2, where two 5 mm voxel cubes make a sub-cell and the voxel grid gives
   every centroid's sub-cell for free. Two points in the same sub-cell (at most ``s·√3`` apart) or in sub-cells
   sharing a face (at most ``s·√6``) are always within ``r``, so those sub-cells are joined without looking at the
   points. The connected components of that sub-cell graph are a first partition ``A``; each part is connected
   for real.
2. **Exact check where it matters.** Every remaining edge ``(p, q)`` (``‖p − q‖ ≤ r``) that joins two parts of
   ``A`` has ``p`` and ``q`` in the same or adjacent cells of a coarse grid ``k`` sub-cells wide (``k·s ≥ r``).
   So only points whose 3×3×3 coarse neighbourhood holds more than one part can have such an edge (the min and
   max part over each neighbourhood, by separable filters on a small dense grid or by look-ups in the sorted
   coarse keys); those points alone go into a k-d tree (:class:`scipy.spatial.cKDTree`), whose pairs within ``r``
   that join different parts become edges between parts.
3. The connected components of the parts under those edges are the clusters: exactly the components of the full
   graph, whatever the partition of step 1 was.

Components are found with a vectorised union-find (hooking roots with ``np.minimum.at`` and pointer jumping).
Everything is vectorised (sorting, ``searchsorted`` neighbour look-ups, the union-find); no Python loop runs over
points or pairs. Distances are inclusive (``≤ r``), like a k-d tree radius search. Cluster labels are numbered in
the order of each cluster's first point; among equally large clusters the one with the earliest first point is
"the largest".
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from .cloud import KEY_STRIDES, pack_cells, unpack_cells

CLUSTER_TOLERANCE_MM: float = 25.0
MIN_CLUSTER_SIZE: int = 5
MAX_CLUSTER_SIZE: int = 25_000
MIN_Z_EXTENT_MM: float = 0.001
"""A cluster qualifies for a box only if its z-extent exceeds this (skips the degenerate cluster at the origin)."""

# The full 26-neighbourhood of a coarse cell.
_AROUND = np.array(
    [(i, j, k) for i in (-1, 0, 1) for j in (-1, 0, 1) for k in (-1, 0, 1) if (i, j, k) != (0, 0, 0)], dtype=np.int64
)


def _components(n: int, src: np.ndarray, dst: np.ndarray) -> np.ndarray:
    """Connected components of ``n`` nodes under undirected edges ``(src, dst)``: each node's root label.

    Vectorised union-find: every round hooks the larger root of each edge whose ends have different roots under
    the smaller one (``np.minimum.at``), then shortcuts parent pointers until every node points at its root. The
    root of a component is its smallest node.
    """
    parent = np.arange(n)
    while len(src):
        pu, pv = parent[src], parent[dst]
        open_ = pu != pv
        if not open_.any():
            break
        src, dst, pu, pv = src[open_], dst[open_], pu[open_], pv[open_]
        np.minimum.at(parent, np.maximum(pu, pv), np.minimum(pu, pv))
        while True:
            grand = parent[parent]
            if np.array_equal(grand, parent):
                break
            parent = grand
    return parent


def _face_edges(cells: np.ndarray, sy: int, sz: int) -> tuple[np.ndarray, np.ndarray]:
    """Edges between sorted unique packed sub-cell keys ``cells`` (strides 1, ``sy``, ``sz``) that share a face.

    The +x neighbour of a key is the next key when present; the +y and +z ones are found by binary search.
    """
    m = len(cells)
    src = [np.flatnonzero(cells[1:] == cells[:-1] + 1)]
    dst = [src[0] + 1]
    for stride in (sy, sz):
        target = cells + stride
        pos = np.minimum(np.searchsorted(cells, target), m - 1)
        idx = np.flatnonzero(cells[pos] == target)
        src.append(idx)
        dst.append(pos[idx])
    return np.concatenate(src), np.concatenate(dst)


def _neighbour_extremes(coords: np.ndarray, values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Min and max of ``values`` over the 3×3×3 neighbourhood of each item's integer cell ``coords`` ``[n, 3]``."""
    c = coords - (coords.min(axis=0) - 1)
    dims = c.max(axis=0) + 2
    size = int(dims[0]) * int(dims[1]) * int(dims[2])
    flat = c[:, 0] + dims[0] * (c[:, 1] + dims[1] * c[:, 2])
    if size <= _DENSE_CELLS_PER_ITEM * len(coords) + 4096:  # a small dense grid: separable 3-wide min/max filters
        shape = (int(dims[2]), int(dims[1]), int(dims[0]))
        out = []
        for func, fill in ((np.minimum, np.iinfo(np.int64).max), (np.maximum, -1)):
            grid = np.full(size, fill, dtype=np.int64)
            func.at(grid, flat, values)
            grid = grid.reshape(shape)
            for axis in range(3):  # out[i] = f(g[i - 1], g[i], g[i + 1]) along each axis; the padding stays
                a = [slice(None)] * 3
                b = [slice(None)] * 3
                a[axis], b[axis] = slice(0, -1), slice(1, None)
                pair = func(grid[tuple(a)], grid[tuple(b)])  # f(g[i], g[i + 1])
                inner = [slice(None)] * 3
                inner[axis] = slice(1, -1)
                func(pair[tuple(a)], pair[tuple(b)], out=grid[tuple(inner)])
            out.append(grid.reshape(-1)[flat])
        return out[0], out[1]
    # A sparse grid: look the 26 neighbours of every occupied cell up in the sorted cell keys, all at once.
    order = np.argsort(flat)
    keys = flat[order]
    new = np.empty(len(keys), dtype=bool)
    new[0] = True
    np.not_equal(keys[1:], keys[:-1], out=new[1:])
    starts = np.flatnonzero(new)
    cells = keys[starts]
    lo = np.minimum.reduceat(values[order], starts)
    hi = np.maximum.reduceat(values[order], starts)
    target = cells[:, None] + (_AROUND @ np.array([1, dims[0], dims[0] * dims[1]], dtype=np.int64))[None, :]
    pos = np.searchsorted(cells, target)
    np.minimum(pos, len(cells) - 1, out=pos)
    hit = cells[pos] == target
    near_lo = np.minimum(lo, np.where(hit, lo[pos], lo[:, None]).min(axis=1))
    near_hi = np.maximum(hi, np.where(hit, hi[pos], hi[:, None]).max(axis=1))
    cell_of = np.empty(len(flat), dtype=np.int64)
    cell_of[order] = np.cumsum(new) - 1
    return near_lo[cell_of], near_hi[cell_of]


_DENSE_CELLS_PER_ITEM = 8  # a dense coarse grid is used while it has at most this many cells per item (+4096)


@dataclass(frozen=True, eq=False)
class CellClusters:
    """Clusters of a point set, held per sub-cell: the points sorted by sub-cell, and each sub-cell's cluster root.

    ``order`` sorts the points by sub-cell; sub-cell ``c`` holds the sorted points ``starts[c]:starts[c] +
    counts[c]``; ``root[c]`` is its cluster (an arbitrary sub-cell number shared by the cluster's sub-cells).
    """

    order: np.ndarray  # int64 [N]
    starts: np.ndarray  # int64 [C]
    counts: np.ndarray  # int64 [C]
    root: np.ndarray  # int64 [C]

    def point_roots(self) -> np.ndarray:
        """The cluster root of each point (in the input order)."""
        out = np.empty(len(self.order), dtype=np.int64)
        out[self.order] = np.repeat(self.root, self.counts)
        return out


SQRT6 = math.sqrt(6.0)


def cell_clusters(
    points: np.ndarray,
    tolerance: float = CLUSTER_TOLERANCE_MM,
    *,
    cells: np.ndarray | None = None,
    cell_size: float | None = None,
) -> CellClusters:
    """Connected components of ``points`` ``[N, 3]`` under "at most ``tolerance`` apart" (the module's algorithm).

    ``cells`` (int64 ``[N]``) optionally gives each point's sub-cell ``floor(p / cell_size)`` as a packed key
    (:func:`~bimanual_bench.perception.cloud.pack_cells`), already known, e.g. from the voxel grid (a 5 mm cube
    lies inside one 10 mm sub-cell); ``cell_size · √6`` must not exceed ``tolerance``. By default sub-cells of
    ``tolerance / √6`` are computed from the points.
    """
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    n = len(points)
    if not tolerance > 0:
        raise ValueError(f"tolerance must be positive, got {tolerance}")
    if n == 0:
        z = np.zeros(0, dtype=np.int64)
        return CellClusters(z, z, z, z)
    r = float(tolerance)
    if cells is None:
        if not np.isfinite(points).all():
            raise ValueError("points must be finite")
        cell_size = r / SQRT6 * (1 - 1e-12)
        q = np.floor(points * (1.0 / cell_size)).astype(np.int64)
        if np.abs(q).max() >= (1 << 20) - 2:
            raise ValueError("points too far from the origin for the clustering grid")
        keys = pack_cells(q[:, 0], q[:, 1], q[:, 2])
    else:
        if cell_size is None or not 0 < cell_size * SQRT6 <= r:
            raise ValueError(f"sub-cells of {cell_size} mm are too large for a tolerance of {r} mm (size·√6 ≤ r)")
        keys = np.asarray(cells, dtype=np.int64).reshape(n)

    # 1. Sub-cells: points in the same or face-adjacent sub-cells are within r, so those sub-cells are joined.
    order = np.argsort(keys)
    sorted_keys = keys[order]
    new = np.empty(n, dtype=bool)
    new[0] = True
    np.not_equal(sorted_keys[1:], sorted_keys[:-1], out=new[1:])
    starts = np.flatnonzero(new)
    counts = np.diff(np.append(starts, n))
    cells_sorted = sorted_keys[starts]
    m = len(cells_sorted)
    root = _components(m, *_face_edges(cells_sorted, KEY_STRIDES[1], KEY_STRIDES[2]))
    if root.min() == root.max():
        return CellClusters(order, starts, counts, root)

    # 2. The points of sub-cells whose coarse neighbourhood holds another part; exact pairs among them. Coarse
    # cells are k sub-cells wide, k·size ≥ r, so two points within r are in the same or adjacent coarse cells.
    k = math.ceil(r / cell_size - 1e-9)
    near_lo, near_hi = _neighbour_extremes(unpack_cells(cells_sorted) // k, root)
    mixed = np.repeat(near_lo != near_hi, counts)  # per sorted point
    if mixed.any():
        idx = order[mixed]
        part = np.repeat(root, counts)[mixed]  # the part of each mixed point
        tree = cKDTree(points[idx], balanced_tree=False, compact_nodes=False)  # quicker to build, same pairs
        pairs = tree.query_pairs(r, output_type="ndarray")
        a, b = part[pairs[:, 0]], part[pairs[:, 1]]
        cross = a != b
        # 3. Join the parts the cross pairs link.
        if cross.any():
            root = _components(m, a[cross], b[cross])[root]
    return CellClusters(order, starts, counts, root)


def _first_order_labels(labels: np.ndarray) -> tuple[np.ndarray, int]:
    """Relabel so that clusters are numbered 0, 1, ... in the order of their first element."""
    _, first, inverse = np.unique(labels, return_index=True, return_inverse=True)
    rank = np.empty(len(first), dtype=np.int64)
    rank[np.argsort(first, kind="stable")] = np.arange(len(first))
    return rank[inverse.reshape(-1)], len(first)


def cluster_labels(points: np.ndarray, tolerance: float = CLUSTER_TOLERANCE_MM) -> tuple[np.ndarray, int]:
    """Connected components of ``points`` ``[N, 3]`` under "at most ``tolerance`` apart".

    Returns ``(labels, count)``: int64 ``[N]`` cluster labels ``0..count − 1``, numbered in the order of each
    cluster's first point.
    """
    roots = cell_clusters(points, tolerance).point_roots()
    if len(roots) == 0:
        return roots, 0
    return _first_order_labels(roots)


def kdtree_labels(points: np.ndarray, tolerance: float = CLUSTER_TOLERANCE_MM) -> tuple[np.ndarray, int]:
    """The same labels from every pair within ``tolerance`` (k-d tree pairs + union-find): the plain way."""
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    if len(points) == 0:
        return np.zeros(0, dtype=np.int64), 0
    pairs = cKDTree(points).query_pairs(float(tolerance), output_type="ndarray")
    return _first_order_labels(_components(len(points), pairs[:, 0], pairs[:, 1]))


def cluster_stats(points: np.ndarray, labels: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per distinct label, in the order of each cluster's first point: sizes int64 ``[K]``, boxes float64
    ``[K, 6]`` ``(x0, x1, y0, y1, z0, z1)`` (min/max) and the index of the first point ``[K]``."""
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    labels = np.asarray(labels)
    if len(labels) == 0:
        return np.zeros(0, dtype=np.int64), np.zeros((0, 6)), np.zeros(0, dtype=np.int64)
    order = np.argsort(labels, kind="stable")
    sorted_labels = labels[order]
    starts = np.flatnonzero(np.concatenate(([True], sorted_labels[1:] != sorted_labels[:-1])))
    sizes = np.diff(np.append(starts, len(labels)))
    first = order[starts]  # stable sort: the first point of each cluster
    sorted_points = points[order]
    boxes = np.empty((len(starts), 6))
    boxes[:, 0::2] = np.minimum.reduceat(sorted_points, starts, axis=0)
    boxes[:, 1::2] = np.maximum.reduceat(sorted_points, starts, axis=0)
    by_first = np.argsort(first, kind="stable")
    return sizes[by_first], boxes[by_first], first[by_first]


def euclidean_clusters(
    points: np.ndarray,
    tolerance: float = CLUSTER_TOLERANCE_MM,
    min_size: int = MIN_CLUSTER_SIZE,
    max_size: int = MAX_CLUSTER_SIZE,
) -> list[np.ndarray]:
    """PCL-style cluster extraction: index arrays of the clusters with ``min_size..max_size`` points.

    Sorted by size, largest first (equal sizes in the order of their first point); each array is sorted.
    """
    labels, count = cluster_labels(points, tolerance)
    sizes = np.bincount(labels, minlength=count)
    keep = np.flatnonzero((sizes >= min_size) & (sizes <= max_size))
    keep = keep[np.argsort(-sizes[keep], kind="stable")]
    order = np.argsort(labels, kind="stable")
    starts = np.concatenate(([0], np.cumsum(sizes)))
    return [order[starts[k] : starts[k + 1]] for k in keep.tolist()]


def largest_cluster_box(
    points: np.ndarray,
    tolerance: float = CLUSTER_TOLERANCE_MM,
    min_size: int = MIN_CLUSTER_SIZE,
    max_size: int = MAX_CLUSTER_SIZE,
    min_z_extent: float = MIN_Z_EXTENT_MM,
    *,
    labeller=None,
    cells: np.ndarray | None = None,
    cell_size: float | None = None,
) -> np.ndarray | None:
    """Steps 3–5 of the 2D → 3D box: the min/max box ``[6]`` of the largest qualifying cluster, or ``None``.

    A cluster qualifies when it has ``min_size..max_size`` points and a z-extent above ``min_z_extent`` mm; among
    equally large ones the one with the earliest first point wins. ``labeller`` (e.g. :func:`kdtree_labels`)
    replaces the clustering algorithm, for comparisons; ``cells`` / ``cell_size``: see :func:`cell_clusters`.
    """
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    if len(points) < min_size:
        return None
    if labeller is not None:
        sizes, boxes, _ = cluster_stats(points, labeller(points, tolerance)[0])
        ok = (sizes >= min_size) & (sizes <= max_size) & (boxes[:, 5] - boxes[:, 4] > min_z_extent)
        return boxes[int(np.argmax(np.where(ok, sizes, -1)))] if ok.any() else None
    cc = cell_clusters(points, tolerance, cells=cells, cell_size=cell_size)
    m = len(cc.starts)
    sizes = np.bincount(cc.root, weights=cc.counts, minlength=m)
    box = np.empty(6)
    if sizes[cc.root[0]] == len(points):  # one cluster
        if not (min_size <= len(points) <= max_size):
            return None
        box[0::2] = points.min(axis=0)
        box[1::2] = points.max(axis=0)
        return box if box[5] - box[4] > min_z_extent else None
    z = points[cc.order, 2]
    z_lo = np.minimum.reduceat(z, cc.starts)
    z_hi = np.maximum.reduceat(z, cc.starts)
    first = np.minimum.reduceat(cc.order, cc.starts)  # each sub-cell's first point
    np.minimum.at(z_lo, cc.root, z_lo.copy())  # fold the sub-cells into their roots
    np.maximum.at(z_hi, cc.root, z_hi.copy())
    np.minimum.at(first, cc.root, first.copy())
    ok = (sizes >= min_size) & (sizes <= max_size) & (z_hi - z_lo > min_z_extent)  # meaningful at roots only
    if not ok.any():
        return None
    best = np.flatnonzero(ok & (sizes == sizes[ok].max()))
    winner = best[np.argmin(first[best])]
    chosen = points[cc.order[np.repeat(cc.root == winner, cc.counts)]]
    box[0::2] = chosen.min(axis=0)
    box[1::2] = chosen.max(axis=0)
    return box
