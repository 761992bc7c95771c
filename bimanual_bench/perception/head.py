"""The subject's head as a 3D box, from the body-pose face keypoints and the depth image.

The scene graph's optional *head* node (:mod:`bimanual_bench.graphs`) needs a box for the head; the simulator knows
it, real recordings do not. The estimate uses what the dataset has: OpenPose ``body_pose`` keypoints (pixels) and
the depth frame.

Model: the head is a box of fixed size :data:`HEAD_SIZE_MM` (the simulator's head) facing the camera; each face
keypoint (:data:`FACE_KEYPOINTS`) sits on its front face at a fixed offset from the box centre in x and y. For every
keypoint with enough confidence, the depth is the median of the valid pixels (depth > 0) in a small patch around it
(robust to drop-outs and the shadow bands beside depth edges); back-projected with the recording's camera (tilt
corrected) it gives one estimate of the box centre (the point minus the keypoint's offset, half the head's depth
behind the face). The frame's centre is the per-axis median of those estimates; a recording's head
(:func:`estimate_recording_head`) is the per-coordinate median over a few frames spread over the recording, since
the subject stands in place. No usable keypoint gives a NaN box: the head node is then absent (no relations).
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from ..errors import KitFormatError
from ..kit.detections import BODY_25_JOINTS, PoseFrame, read_body_pose_frame
from ..kit.metadata import read_metadata
from ..kit.paths import depth_frame_path, metadata_path
from .camera import Camera, read_depth_png

HEAD_SIZE_MM: tuple[float, float, float] = (150.0, 220.0, 190.0)
"""Width (x), height (y) and depth (z) of the head box, mm (the simulator's head)."""

FACE_KEYPOINTS: dict[str, tuple[float, float]] = {
    "Nose": (0.0, -15.0),
    "REye": (-32.0, 20.0),
    "LEye": (32.0, 20.0),
}
"""Face keypoints used, with their (x, y) offset from the head box's centre in mm. They lie on the box's front face.
The subject faces the camera, so its right eye is image-left (smaller x). Ears are not used: their pixels often
show the background beside the head."""

MIN_CONFIDENCE: float = 0.1
"""Keypoints below this OpenPose confidence are ignored (0 means not found)."""
PATCH_RADIUS_PX: int = 3
"""Depth is read as the median of the valid pixels within this many pixels of the keypoint (a 7 × 7 patch)."""


def _patch_depth(depth: np.ndarray, u: float, v: float, radius: int) -> float:
    """Median of the valid (non-zero) depths around pixel ``(u, v)``; NaN if none or outside the image."""
    h, w = depth.shape
    c, r = int(round(u)), int(round(v))
    if not (0 <= c < w and 0 <= r < h):
        return float("nan")
    patch = depth[max(r - radius, 0) : r + radius + 1, max(c - radius, 0) : c + radius + 1]
    valid = patch[patch > 0]
    return float(np.median(valid)) if valid.size else float("nan")


def head_box_from_pose(
    pose: PoseFrame,
    depth: np.ndarray,
    camera: Camera,
    *,
    min_confidence: float = MIN_CONFIDENCE,
    patch_radius: int = PATCH_RADIUS_PX,
) -> np.ndarray:
    """The head box ``(x0, x1, y0, y1, z0, z1)`` (mm, float64 ``[6]``) of one frame; NaN if it cannot be estimated.

    ``pose`` is the frame's ``body_pose`` (BODY_25 joints, pixels); of several persons the one with the most
    confident face keypoints is used. ``depth`` is the frame's depth in mm (``[H, W]``, 0 = invalid), ``camera``
    the recording's (its tilt from cam-norm).
    """
    if pose.joint_names != BODY_25_JOINTS:
        raise ValueError("head_box_from_pose expects a body_pose frame (BODY_25 joints)")
    depth = np.asarray(depth)
    if depth.shape != (camera.height, camera.width):
        raise ValueError(f"depth has shape {depth.shape}, the camera is {camera.height}×{camera.width}")
    nan = np.full(6, np.nan)
    if len(pose) == 0:
        return nan
    joints = [BODY_25_JOINTS.index(name) for name in FACE_KEYPOINTS]
    conf = np.where(pose.present[:, joints], np.nan_to_num(pose.points[:, joints, 2]), 0.0)  # [P, K]
    person = int(np.argmax(np.where(conf >= min_confidence, conf, 0.0).sum(axis=1)))
    size = np.asarray(HEAD_SIZE_MM)
    centres = []
    for k, (dx, dy) in enumerate(FACE_KEYPOINTS.values()):
        if conf[person, k] < min_confidence:
            continue
        u, v = pose.points[person, joints[k], :2]
        d = _patch_depth(depth, u, v, patch_radius)
        if not np.isfinite(d):
            continue
        point = camera.backproject_pixels(u, v, d)[0]
        centres.append(point - np.array([dx, dy, size[2] / 2]))
    if not centres:
        return nan
    centre = np.median(np.asarray(centres), axis=0)
    lo, hi = centre - size / 2, centre + size / 2
    return np.array([lo[0], hi[0], lo[1], hi[1], lo[2], hi[2]])


def estimate_recording_head(
    root: str | os.PathLike,
    key: str,
    camera: Camera,
    *,
    num_frames: int = 15,
    metadata: Mapping | None = None,
) -> np.ndarray:
    """The static head box of a KIT recording: the per-coordinate median of :func:`head_box_from_pose` over
    ``num_frames`` frames spread evenly over the recording (NaN if no frame gives one).

    Reads ``bimacs_derived_data/<key>/body_pose/frame_<n>.json`` and the depth PNGs of those frames only; a missing
    or malformed file raises :class:`~bimanual_bench.errors.KitFormatError` naming it.
    """
    if num_frames < 1:
        raise ValueError(f"num_frames must be at least 1, got {num_frames}")
    root = Path(root)
    meta_file = metadata_path(root, key, "depth")
    meta = dict(metadata) if metadata is not None else read_metadata(meta_file)
    count = meta.get("frameCount")
    if not isinstance(count, int) or count <= 0:
        raise KitFormatError(f"expected a positive frameCount, got {count!r}", file=meta_file, field="frameCount")
    per_chunk = int(meta.get("framesPerChunk", 100))
    frames = np.unique(np.linspace(0, count - 1, min(num_frames, count)).round().astype(int))
    boxes = []
    for n in frames.tolist():
        pose = read_body_pose_frame(root, key, n)
        depth = read_depth_png(
            depth_frame_path(root, key, n, frames_per_chunk=per_chunk), shape=(camera.height, camera.width), frame=n
        )
        boxes.append(head_box_from_pose(pose, depth, camera))
    boxes = np.asarray(boxes)
    valid = np.isfinite(boxes).all(axis=1)
    if not valid.any():
        return np.full(6, np.nan)
    return np.median(boxes[valid], axis=0)
