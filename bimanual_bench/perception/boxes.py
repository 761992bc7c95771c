"""2D box → 3D axis-aligned box (stage 2), and the 2D boxes of hands from their keypoints.

For one 2D box ``(x, y, w, h)`` (image fractions, ``(x, y)`` the centre) over the back-projected depth image:

1. take the patch of rows ``⌊ymin·H⌋..⌊ymax·H⌋`` and columns ``⌊xmin·W⌋..⌊xmax·W⌋`` (end exclusive, clipped to
   the image), with ``xmin = x − w/2`` etc.;
2. voxel-grid downsample it with a 5 mm leaf (:func:`~bimanual_bench.perception.cloud.voxel_centroids`);
3. extract Euclidean clusters, 25 mm tolerance, 5..25 000 points (:mod:`~bimanual_bench.perception.clustering`);
4. take the **largest** cluster whose z-extent exceeds 0.001 mm;
5. its min/max is the box ``(x0, x1, y0, y1, z0, z1)``; no qualifying cluster → no box (``None``).

:func:`patch_box` does all five steps from the depth image, back-projecting only the patch's valid pixels;
:func:`box_from_points` does steps 2–5 on given points. Zeroed points (invalid depth, and for objects the cropped
table) are left out of the patch before step 2. In the original they form one voxel at the origin, which is a
single-point cluster (below the 5-point minimum, and rejected by the z-extent rule anyway) and, as the sensor's
minimum range is 300 mm, never within 25 mm of a real point, so leaving them out changes no box.

Hands: the 2D box of a hand is the min/max of its valid keypoints (a keypoint at exactly (0, 0) or with confidence
0 is invalid), as ``(x, y, w, h)`` in image fractions like the detector's boxes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .cloud import VOXEL_LEAF_MM, TableCrop, coarsen_cells, voxel_centroids, voxel_downsample
from .clustering import (
    CLUSTER_TOLERANCE_MM,
    MAX_CLUSTER_SIZE,
    MIN_CLUSTER_SIZE,
    MIN_Z_EXTENT_MM,
    SQRT6,
    largest_cluster_box,
)


def patch_bounds(box2d: np.ndarray, width: int, height: int) -> tuple[int, int, int, int]:
    """Step 1: ``(row0, row1, col0, col1)`` of a 2D box ``(x, y, w, h)`` in image fractions (end exclusive).

    Rows ``⌊(y − h/2)·H⌋..⌊(y + h/2)·H⌋`` and columns ``⌊(x − w/2)·W⌋..⌊(x + w/2)·W⌋``, clipped to the image; a
    box with a non-finite coordinate gives an empty patch.
    """
    x, y, w, h = (float(v) for v in box2d)
    if not all(math.isfinite(v) for v in (x, y, w, h)):
        return 0, 0, 0, 0

    def clip(v: float, n: int) -> int:
        return min(max(math.floor(v), 0), n)

    r0, r1 = clip((y - h / 2) * height, height), clip((y + h / 2) * height, height)
    c0, c1 = clip((x - w / 2) * width, width), clip((x + w / 2) * width, width)
    return r0, max(r0, r1), c0, max(c0, c1)


def hand_box_2d(keypoints: np.ndarray) -> np.ndarray | None:
    """The 2D box ``(x, y, w, h)`` (image fractions) of one hand's keypoints ``[J, 3]`` ``(x, y, confidence)``.

    Invalid keypoints (at exactly (0, 0), with confidence 0, or not finite) are ignored; ``None`` if none is valid.
    """
    kp = np.asarray(keypoints, dtype=np.float64).reshape(-1, 3)
    valid = np.isfinite(kp).all(axis=1) & (kp[:, 2] != 0) & ~((kp[:, 0] == 0) & (kp[:, 1] == 0))
    if not valid.any():
        return None
    pts = kp[valid, :2]
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    return np.array([(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, hi[0] - lo[0], hi[1] - lo[1]])


def boxes_2d_corners(boxes2d: np.ndarray) -> np.ndarray:
    """``[N, 4]`` ``(xmin, ymin, xmax, ymax)`` (image fractions) of ``[N, 4]`` ``(x, y, w, h)`` boxes."""
    b = np.asarray(boxes2d, dtype=np.float64).reshape(-1, 4)
    half = b[:, 2:] / 2
    return np.concatenate([b[:, :2] - half, b[:, :2] + half], axis=1)


@dataclass(frozen=True)
class BoxParams:
    """The parameters of steps 2–4 (the paper's values by default)."""

    leaf: float = VOXEL_LEAF_MM
    tolerance: float = CLUSTER_TOLERANCE_MM
    min_size: int = MIN_CLUSTER_SIZE
    max_size: int = MAX_CLUSTER_SIZE
    min_z_extent: float = MIN_Z_EXTENT_MM


DEFAULT_PARAMS = BoxParams()


def box_from_points(
    points: np.ndarray, params: BoxParams = DEFAULT_PARAMS, *, downsample: bool = True, labeller=None
) -> np.ndarray | None:
    """Steps 2–5 on the valid points ``[N, 3]`` of one patch: the 3D box ``[6]`` or ``None``.

    ``downsample=False`` skips step 2 and ``labeller`` swaps the clustering algorithm (both only for comparisons).
    """
    pts = voxel_downsample(points, params.leaf) if downsample else np.asarray(points, dtype=np.float64)
    return largest_cluster_box(
        pts, params.tolerance, params.min_size, params.max_size, params.min_z_extent, labeller=labeller
    )


def patch_box(
    depth: np.ndarray,
    rays: np.ndarray,
    bounds: tuple[int, int, int, int],
    params: BoxParams = DEFAULT_PARAMS,
    *,
    table: TableCrop | None = None,
    downsample: bool = True,
    labeller=None,
) -> np.ndarray | None:
    """Steps 1–5 straight from the depth image: the 3D box ``[6]`` of the patch ``bounds`` of ``depth`` or ``None``.

    ``rays`` are the camera's separable ray factors (:attr:`Camera.separable_rays`); only the patch's valid pixels
    are back-projected (as coordinate columns), and the points inside ``table`` (objects) are dropped.
    ``downsample`` and ``labeller``: see :func:`box_from_points`.
    """
    r0, r1, c0, c1 = bounds
    if r1 <= r0 or c1 <= c0:
        return None
    dp = depth[r0:r1, c0:c1]
    rows, cols = np.nonzero(dp)
    if len(rows) < params.min_size:
        return None
    d = dp[rows, cols].astype(np.float64)
    ax, by, cz = rays
    rows += r0
    x = d * ax[cols + c0]
    y = d * by[rows]
    z = d * cz[rows]
    if table is not None:
        keep = table.outside_columns(x, y, z)
        x, y, z = x[keep], y[keep], z[keep]
        if len(x) < params.min_size:
            return None
    if not downsample:
        return box_from_points(np.stack([x, y, z], axis=1), params, downsample=False, labeller=labeller)
    centroids, cubes = voxel_centroids(x, y, z, params.leaf)[:2]
    # Sub-cells for the clustering made of whole voxel cubes: k cubes wide with k·leaf·√6 ≤ tolerance (k = 2).
    k = int(params.tolerance / (params.leaf * SQRT6))
    fast = labeller is None and k >= 1
    return largest_cluster_box(
        centroids,
        params.tolerance,
        params.min_size,
        params.max_size,
        params.min_z_extent,
        labeller=labeller,
        cells=coarsen_cells(cubes, k) if fast and k > 1 else cubes if fast else None,
        cell_size=k * params.leaf if fast else None,
    )
