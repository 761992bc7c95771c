"""The dataset's camera: intrinsics, depth PNG packing, back-projection with the tilt correction, projection.

The numbers are the ones used to make the dataset's 3D data (PrimeSense Carmine 1.09, 640×480, a 54°×45° field of
view): ``fx = 320 / tan 27° ≈ 628.035``, ``fy = 240 / tan 22.5° ≈ 579.411``, ``cx = 320``, ``cy = 240``.

Depth PNGs hold millimetres packed into two colour channels, ``depth = R + 256·G`` (in OpenCV's BGR order
``img[..., 2] + 256 * img[..., 1]``); 0 means "no depth" (the sensor's minimum range is about 300 mm).

Back-projection of pixel ``(u, v)`` (column, row) with depth ``d`` mm::

    X = (u − cx)·d/fx,   Y = −(v − cy)·d/fy,   Z = −d

then a rotation about the x axis by ``−tilt`` (``tilt`` the cam-norm ``angle``, degrees, about 19°)::

    x = X,   y = Y·cos(tilt) + Z·sin(tilt),   z = −Y·sin(tilt) + Z·cos(tilt)

There is no translation: +x is image-right, +y up (level, after the tilt correction), +z toward the camera; objects
sit at z ≈ −1000 mm. Every coordinate of a back-projected pixel is its depth times a fixed per-pixel factor
(:attr:`Camera.rays`), so a whole frame is back-projected with one multiplication. Invalid pixels (depth 0) land
on the origin.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

import numpy as np

from ..errors import KitFormatError

WIDTH: int = 640
HEIGHT: int = 480
FOV_X_DEG: float = 54.0
FOV_Y_DEG: float = 45.0
FX: float = (WIDTH / 2) / math.tan(math.radians(FOV_X_DEG / 2))
"""320 / tan 27° ≈ 628.035 px."""
FY: float = (HEIGHT / 2) / math.tan(math.radians(FOV_Y_DEG / 2))
"""240 / tan 22.5° ≈ 579.411 px."""
CX: float = WIDTH / 2
CY: float = HEIGHT / 2
MAX_DEPTH_MM: int = 65535
"""The largest depth a PNG can hold (R + 256·G with 8-bit channels)."""


def rotation_x(angle_deg: float) -> np.ndarray:
    """The 3×3 rotation about the x axis by ``angle_deg`` (right-handed: +y turns toward +z)."""
    a = math.radians(angle_deg)
    c, s = math.cos(a), math.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


@dataclass(frozen=True)
class Camera:
    """Pinhole intrinsics plus the cam-norm tilt; defaults are the dataset's camera with no tilt."""

    tilt_deg: float = 0.0
    width: int = WIDTH
    height: int = HEIGHT
    fx: float = FX
    fy: float = FY
    cx: float = CX
    cy: float = CY

    @property
    def rotation(self) -> np.ndarray:
        """Camera frame → the dataset's 3D frame: the rotation about x by ``−tilt``."""
        return rotation_x(-self.tilt_deg)

    @cached_property
    def rays(self) -> np.ndarray:
        """float64 ``[H, W, 3]``: the 3D point of pixel ``(v, u)`` is ``depth[v, u] * rays[v, u]`` (read-only)."""
        u = (np.arange(self.width, dtype=np.float64) - self.cx) / self.fx
        v = -(np.arange(self.height, dtype=np.float64) - self.cy) / self.fy
        cam = np.empty((self.height, self.width, 3))
        cam[..., 0] = u[None, :]
        cam[..., 1] = v[:, None]
        cam[..., 2] = -1.0
        out = cam @ self.rotation.T
        out.flags.writeable = False
        return out

    @cached_property
    def separable_rays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(ax [W], by [H], cz [H])``: pixel ``(v, u)`` at depth ``d`` is ``(d·ax[u], d·by[v], d·cz[v])``.

        The tilt turns about the x axis only, so x depends on the column alone and y, z on the row alone.
        """
        rot = self.rotation
        ax = (np.arange(self.width, dtype=np.float64) - self.cx) / self.fx * rot[0, 0]
        ry = -(np.arange(self.height, dtype=np.float64) - self.cy) / self.fy
        by = rot[1, 1] * ry - rot[1, 2]
        cz = rot[2, 1] * ry - rot[2, 2]
        for a in (ax, by, cz):
            a.flags.writeable = False
        return ax, by, cz

    def backproject(self, depth: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """The organised cloud float32 ``[H, W, 3]`` (mm, tilt-corrected) of a depth image ``[H, W]`` in mm.

        Pixels with depth 0 (invalid) come out at the origin. ``out`` (float32 ``[H, W, 3]``) is reused if given.
        """
        depth = np.asarray(depth)
        if depth.shape != (self.height, self.width):
            raise ValueError(f"expected a depth image of shape {(self.height, self.width)}, got {depth.shape}")
        if out is None:
            out = np.empty((self.height, self.width, 3), dtype=np.float32)
        np.multiply(self.rays, depth[..., None], out=out, casting="unsafe")
        return out

    def backproject_pixels(self, u: np.ndarray, v: np.ndarray, depth: np.ndarray) -> np.ndarray:
        """float64 ``[N, 3]`` points of pixels ``(u, v)`` (any real coordinates) with depths ``depth`` (mm)."""
        u, v, d = (np.asarray(a, dtype=np.float64).reshape(-1) for a in (u, v, depth))
        cam = np.stack([(u - self.cx) * d / self.fx, -(v - self.cy) * d / self.fy, -d], axis=-1)
        return cam @ self.rotation.T

    def to_camera_frame(self, points: np.ndarray) -> np.ndarray:
        """Undo the tilt correction: dataset-frame points ``[..., 3]`` in the camera's own frame."""
        return np.asarray(points, dtype=np.float64) @ self.rotation  # R is orthogonal: R⁻¹ = Rᵀ

    def project(self, points: np.ndarray) -> np.ndarray:
        """Pixel coordinates ``[..., 2]`` (u, v) of dataset-frame points ``[..., 3]``; NaN for points not in front."""
        cam = self.to_camera_frame(points)
        d = -cam[..., 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            u = self.cx + cam[..., 0] * self.fx / d
            v = self.cy - cam[..., 1] * self.fy / d
        uv = np.stack([u, v], axis=-1)
        uv[~(d > 0)] = np.nan
        return uv


def box_corners(box: np.ndarray) -> np.ndarray:
    """The 8 corners ``[..., 8, 3]`` of boxes ``[..., 6]`` ``(x0, x1, y0, y1, z0, z1)``; corner k has bits (x, y, z)."""
    box = np.asarray(box, dtype=np.float64)
    k = np.arange(8)
    xs = np.where(k & 1, box[..., 1:2], box[..., 0:1])
    ys = np.where(k & 2, box[..., 3:4], box[..., 2:3])
    zs = np.where(k & 4, box[..., 5:6], box[..., 4:5])
    return np.stack([xs, ys, zs], axis=-1)


BOX_EDGES: tuple[tuple[int, int], ...] = tuple((a, a | bit) for bit in (1, 2, 4) for a in range(8) if not a & bit)
"""The 12 edges of a box as pairs of :func:`box_corners` indices."""


# --- depth PNGs ------------------------------------------------------------------------------------------------


def encode_depth(depth: np.ndarray) -> np.ndarray:
    """A depth image in mm (integers 0..65535, 0 = invalid) as the dataset's 3-channel BGR uint8 image.

    ``G = depth // 256``, ``R = depth % 256``, ``B = 0``. Non-integer depths are rounded; values outside 0..65535
    or non-finite raise ``ValueError``.
    """
    depth = np.asarray(depth)
    if depth.ndim != 2:
        raise ValueError(f"expected a depth image [H, W], got shape {depth.shape}")
    if not np.issubdtype(depth.dtype, np.integer):
        if not np.isfinite(depth).all():
            raise ValueError("depth holds non-finite values; use 0 for invalid pixels")
        depth = np.rint(depth)
    if depth.size and (depth.min() < 0 or depth.max() > MAX_DEPTH_MM):
        raise ValueError(f"depth must be within 0..{MAX_DEPTH_MM} mm, got {depth.min()}..{depth.max()}")
    d = depth.astype(np.uint16)
    out = np.zeros((*d.shape, 3), dtype=np.uint8)
    out[..., 1] = d >> 8
    out[..., 2] = d & 0xFF
    return out


def decode_depth(
    image: np.ndarray,
    *,
    shape: tuple[int, int] | None = None,
    file: str | os.PathLike | None = None,
    frame: int | None = None,
) -> np.ndarray:
    """uint16 depth in mm ``[H, W]`` of a dataset depth image (BGR uint8 ``[H, W, 3]``): ``R + 256·G``.

    ``shape`` ``(H, W)`` is the expected frame size. Anything else (one channel, 16-bit, another size) raises
    :class:`KitFormatError` naming ``file`` and ``frame``.
    """
    image = np.asarray(image)
    expected = f"a {shape[1]}×{shape[0]}" if shape else "an"
    want = f"expected {expected} 3-channel 8-bit image with depth packed as R + 256·G"
    if image.ndim == 2:
        raise KitFormatError(
            f"{want}, got a 1-channel {image.dtype} image {image.shape[1]}×{image.shape[0]}", file=file, frame=frame
        )
    if image.ndim != 3 or image.shape[2] != 3:
        got = f"{image.shape[2]} channels" if image.ndim == 3 else f"shape {image.shape}"
        raise KitFormatError(f"{want}, got {got}", file=file, frame=frame)
    if image.dtype != np.uint8:
        raise KitFormatError(f"{want}, got {image.dtype} channels", file=file, frame=frame)
    if shape is not None and image.shape[:2] != tuple(shape):
        raise KitFormatError(f"{want}, got {image.shape[1]}×{image.shape[0]} (width × height)", file=file, frame=frame)
    depth = image[..., 1].astype(np.uint16)
    depth <<= 8
    depth |= image[..., 2]
    return depth


def read_depth_png(
    path: str | os.PathLike, *, shape: tuple[int, int] | None = (HEIGHT, WIDTH), frame: int | None = None
) -> np.ndarray:
    """Read one depth PNG as uint16 mm ``[H, W]``; a missing, unreadable or wrongly encoded file raises
    :class:`KitFormatError` naming it."""
    import cv2

    path = Path(path)
    if not path.is_file():
        raise KitFormatError("missing depth frame" if not path.exists() else "expected a file", file=path, frame=frame)
    image = cv2.imread(os.fspath(path), cv2.IMREAD_UNCHANGED)
    if image is None:
        raise KitFormatError("cannot decode the image (not a PNG, or corrupt)", file=path, frame=frame)
    return decode_depth(image, shape=shape, file=path, frame=frame)


def write_depth_png(path: str | os.PathLike, depth: np.ndarray) -> Path:
    """Write a depth image in mm as the dataset's packed PNG (creating parent folders)."""
    import cv2

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(os.fspath(path), encode_depth(depth)):
        raise OSError(f"{path}: could not write the PNG")
    return path


def read_rgb_png(
    path: str | os.PathLike, *, shape: tuple[int, int] | None = (HEIGHT, WIDTH), frame: int | None = None
) -> np.ndarray:
    """Read one RGB frame as OpenCV's BGR uint8 ``[H, W, 3]``; bad files raise :class:`KitFormatError`."""
    import cv2

    path = Path(path)
    if not path.is_file():
        raise KitFormatError("missing RGB frame" if not path.exists() else "expected a file", file=path, frame=frame)
    image = cv2.imread(os.fspath(path), cv2.IMREAD_COLOR)
    if image is None:
        raise KitFormatError("cannot decode the image (not a PNG, or corrupt)", file=path, frame=frame)
    if shape is not None and image.shape[:2] != tuple(shape):
        raise KitFormatError(
            f"expected a {shape[1]}×{shape[0]} image, got {image.shape[1]}×{image.shape[0]}", file=path, frame=frame
        )
    return image
