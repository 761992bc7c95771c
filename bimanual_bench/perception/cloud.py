"""Point-cloud steps of stage 2: cropping the table out of the object cloud, and the 5 mm voxel grid.

Table crop (objects only; hands use the uncropped cloud): the points inside the box centred at the cam-norm
``(offset_rl, offset_h, offset_d)`` with half-extents ``(350, 20, 350)`` mm in the tilt-corrected frame are zeroed
(moved to the origin). The box is closed (a point on its faces is inside), as in PCL's ``CropBox``.

Voxel grid (PCL's ``VoxelGrid``): space is cut into cubes of ``leaf`` mm aligned to multiples of ``leaf``
(``floor(p / leaf)``); each occupied cube becomes the centroid of its points. Output points are ordered by cube
index, z-major then y then x (PCL's order).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

TABLE_HALF_EXTENTS: tuple[float, float, float] = (350.0, 20.0, 350.0)
"""Half-extents (x, y, z) of the table crop box in mm."""

VOXEL_LEAF_MM: float = 5.0
"""Leaf size of the voxel grid."""

# Integer cell coordinates are packed into one int64 key, 21 bits per axis with a bias of 2^20 (±1 048 576 cells:
# ±5 km at 5 mm), z in the high bits: sorting keys sorts cells z-major, then y, then x, and the key of the cell
# (x + 1, y, z) is key + 1, of (x, y + 1, z) key + KEY_STRIDES[1], of (x, y, z + 1) key + KEY_STRIDES[2].
_BITS = 21
_BIAS = 1 << (_BITS - 1)
_MASK = (1 << _BITS) - 1
KEY_STRIDES: tuple[int, int, int] = (1, 1 << _BITS, 1 << (2 * _BITS))


def pack_cells(ix: np.ndarray, iy: np.ndarray, iz: np.ndarray) -> np.ndarray:
    """int64 keys of integer cell coordinates (each within ±2^20; see :data:`KEY_STRIDES`)."""
    keys = np.add(iz, _BIAS, dtype=np.int64)
    keys <<= _BITS
    keys |= np.add(iy, _BIAS, dtype=np.int64)
    keys <<= _BITS
    keys |= np.add(ix, _BIAS, dtype=np.int64)
    return keys


def unpack_cells(keys: np.ndarray) -> np.ndarray:
    """int64 ``[N, 3]`` cell coordinates of packed keys."""
    out = np.empty((len(keys), 3), dtype=np.int64)
    np.subtract(keys & _MASK, _BIAS, out=out[:, 0])
    np.subtract((keys >> _BITS) & _MASK, _BIAS, out=out[:, 1])
    np.subtract(keys >> (2 * _BITS), _BIAS, out=out[:, 2])
    return out


def coarsen_cells(keys: np.ndarray, k: int) -> np.ndarray:
    """Packed keys of the cells ``k`` times larger (``floor(cell / k)`` per axis) holding cells ``keys``."""
    if k == 2:  # a shift: drop each field's low bit (the bias is even, so floor division commutes with it)
        biased_half = (keys >> 1) & ~((1 << (_BITS - 1)) | (1 << (2 * _BITS - 1)))
        return biased_half + (_BIAS >> 1) * (1 + KEY_STRIDES[1] + KEY_STRIDES[2])  # re-bias: +2^19 per field
    c = unpack_cells(keys) // k
    return pack_cells(c[:, 0], c[:, 1], c[:, 2])


@dataclass(frozen=True)
class TableCrop:
    """The table box of one recording, from its cam-norm entry (mm, tilt-corrected frame)."""

    offset_rl: float
    offset_h: float
    offset_d: float
    half_extents: tuple[float, float, float] = TABLE_HALF_EXTENTS

    @classmethod
    def from_cam_norm(cls, entry: Mapping) -> TableCrop:
        """From a cam-norm entry ``{"angle", "offset_rl", "offset_h", "offset_d"}``."""
        return cls(float(entry["offset_rl"]), float(entry["offset_h"]), float(entry["offset_d"]))

    @property
    def lower(self) -> np.ndarray:
        """The box's minimum corner (x, y, z)."""
        return np.array([self.offset_rl, self.offset_h, self.offset_d]) - np.array(self.half_extents)

    @property
    def upper(self) -> np.ndarray:
        """The box's maximum corner (x, y, z)."""
        return np.array([self.offset_rl, self.offset_h, self.offset_d]) + np.array(self.half_extents)

    def inside(self, points: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """bool ``[...]``: which points ``[..., 3]`` lie in the closed crop box (``out`` reused if given)."""
        points = np.asarray(points)
        lo, hi = self.lower.astype(points.dtype), self.upper.astype(points.dtype)
        shape = points.shape[:-1]
        if out is None:
            out = np.empty(shape, dtype=bool)
        tmp = np.empty(shape, dtype=bool)
        np.greater_equal(points[..., 0], lo[0], out=out)
        for axis in range(3):
            if axis:
                np.greater_equal(points[..., axis], lo[axis], out=tmp)
                out &= tmp
            np.less_equal(points[..., axis], hi[axis], out=tmp)
            out &= tmp
        return out

    def outside_columns(self, x: np.ndarray, y: np.ndarray, z: np.ndarray) -> np.ndarray:
        """bool ``[N]``: which points, given as coordinate columns, lie outside the closed crop box."""
        lo, hi = self.lower, self.upper
        inside = (y >= lo[1]) & (y <= hi[1])  # the thin height band first: it rejects most points
        inside &= x >= lo[0]
        inside &= x <= hi[0]
        inside &= z >= lo[2]
        inside &= z <= hi[2]
        return ~inside

    def crop(self, cloud: np.ndarray) -> np.ndarray:
        """A copy of ``cloud`` ``[..., 3]`` with the points inside the box zeroed (the literal form of the step)."""
        out = np.array(cloud, copy=True)
        out[self.inside(out)] = 0
        return out


def voxel_centroids(
    x: np.ndarray, y: np.ndarray, z: np.ndarray, leaf: float = VOXEL_LEAF_MM
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The voxel grid on points given as float64 coordinate columns: ``(centroids [M, 3], cube keys [M], order,
    starts)``.

    ``cube keys`` are the packed (:func:`pack_cells`) cubes ``floor(p / leaf)`` of the centroids, sorted; ``order``
    sorts the points by cube, cube ``k`` holding the sorted points ``starts[k]:starts[k + 1]``. Points must be
    finite and within ±5 km of the origin (a depth image's are: at most 65.5 m).
    """
    inv = 1.0 / leaf
    keys = pack_cells(*(np.floor(c * inv).astype(np.int64) for c in (x, y, z)))
    order = np.argsort(keys)
    keys = keys[order]
    new = np.empty(len(keys), dtype=bool)
    new[0] = True
    np.not_equal(keys[1:], keys[:-1], out=new[1:])
    starts = np.flatnonzero(new)
    counts = np.diff(np.append(starts, len(keys))).astype(np.float64)
    out = np.empty((len(starts), 3))
    for axis, col in enumerate((x, y, z)):
        np.divide(np.add.reduceat(col[order], starts), counts, out=out[:, axis])
    return out, keys[starts], order, starts


def voxel_downsample(
    points: np.ndarray, leaf: float = VOXEL_LEAF_MM, *, return_inverse: bool = False
) -> np.ndarray | tuple[np.ndarray, np.ndarray]:
    """Voxel-grid downsampling: float64 ``[M, 3]``, the centroid of the points of each occupied ``leaf`` cube.

    Cubes are aligned to multiples of ``leaf`` and output in cube order (z-major, then y, then x). Points must be
    finite and within ±5 km of the origin. With ``return_inverse`` also returns the output row of each input point
    (int64 ``[N]``).
    """
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    if len(points) == 0:
        empty = np.zeros((0, 3))
        return (empty, np.zeros(0, dtype=np.int64)) if return_inverse else empty
    if not np.isfinite(points).all():
        raise ValueError("points must be finite")
    if np.abs(points).max() * (1.0 / leaf) >= _BIAS - 1:
        raise ValueError(f"points too far from the origin for a {leaf} mm voxel grid")
    cols = np.ascontiguousarray(points.T)
    centroids, _, order, starts = voxel_centroids(cols[0], cols[1], cols[2], leaf)
    if not return_inverse:
        return centroids
    group = np.zeros(len(order), dtype=np.int64)
    group[starts[1:]] = 1
    inverse = np.empty(len(order), dtype=np.int64)
    inverse[order] = np.cumsum(group)
    return centroids, inverse
