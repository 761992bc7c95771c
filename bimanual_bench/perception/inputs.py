"""Where the inputs of stages 2–3 are, and checking them before any frame is processed.

Input layout
------------
A recording is read from a KIT dataset root (the published stores merged), identified by its key
``subject_<s>/<task>/take_<k>``::

    ROOT/bimacs_rgbd_data/<key>/depth/metadata.csv            required (fps, frameCount, frameWidth, frameHeight)
    ROOT/bimacs_rgbd_data/<key>/depth/chunk_<n//100>/frame_<n>.png   depth, mm packed as R + 256·G, every frame
    ROOT/bimacs_rgbd_data/<key>/rgb/metadata.csv, rgb/chunk_*/frame_<n>.png   only for ``show`` (optional otherwise)
    ROOT/bimacs_derived_data/<key>/2d_objects/frame_<n>.json  stage 1: object detections, every frame
    ROOT/bimacs_derived_data/<key>/hand_pose/frame_<n>.json   stage 1: hand keypoints, every frame
    ROOT/bimacs_rgbd_data_cam_norm.json                       camera tilt and table offsets (or pass another file)
    ROOT/bimacs_rgbd_data_ground_truth/<key>.json             optional: labels, copied into the output

The recording can be named by its folder, ``ROOT/bimacs_rgbd_data/<key>`` or ``ROOT/bimacs_derived_data/<key>``
(the root and key are read off the path), or by ``ROOT`` plus the key. This is the dataset's own layout, so the
real dataset and the simulator's rendered recordings are read alike.

Checks (each a :class:`~bimanual_bench.errors.KitFormatError` naming the file): a missing ``metadata.csv`` or one
without ``fps`` / ``frameCount``; ``rgb/metadata.csv`` disagreeing with ``depth/metadata.csv``; a missing depth
frame; ``2d_objects`` or ``hand_pose`` files that do not run exactly over frames ``0..frameCount − 1``; a missing or
malformed cam-norm file. A wrongly encoded depth PNG (wrong size, one channel, 16-bit) is reported when its frame
is read.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import KitFormatError
from ..kit.detections import Objects2DFrame, PoseFrame, read_hand_pose, read_objects_2d
from ..kit.metadata import cam_norm_for, read_cam_norm, read_metadata, validate_cam_norm
from ..kit.paths import (
    CAM_NORM_FILE,
    DERIVED_DIR,
    RGBD_DIR,
    check_key,
    depth_frame_path,
    ground_truth_path,
    metadata_path,
    rgb_frame_path,
)
from ..recording import parse_key
from .camera import FOV_X_DEG, FOV_Y_DEG, Camera, read_depth_png, read_rgb_png
from .cloud import TableCrop

LAYOUT_HELP = (
    "expected a recording folder ROOT/bimacs_rgbd_data/subject_<s>/<task>/take_<k> (or the same under "
    "ROOT/bimacs_derived_data), or a dataset root together with a recording key"
)


def locate_recording(path: str | os.PathLike, key: str | None = None) -> tuple[Path, str]:
    """``(root, key)`` of a recording named by its folder (``key`` None) or by a dataset root and ``key``."""
    path = Path(path)
    if key is not None:
        check_key(key)
        return path, key
    parts = path.absolute().parts
    if len(parts) >= 5 and parts[-4] in (RGBD_DIR, DERIVED_DIR):
        candidate = "/".join(parts[-3:])
        try:
            parse_key(candidate)
        except ValueError:
            pass
        else:
            return Path(*parts[:-4]), candidate
    raise KitFormatError(LAYOUT_HELP, file=path)


def camera_for_size(tilt_deg: float, width: int, height: int) -> Camera:
    """The dataset's camera (54°×45° field of view, principal point at the centre) for a frame size."""
    return Camera(
        tilt_deg=float(tilt_deg),
        width=int(width),
        height=int(height),
        fx=(width / 2) / math.tan(math.radians(FOV_X_DEG / 2)),
        fy=(height / 2) / math.tan(math.radians(FOV_Y_DEG / 2)),
        cx=width / 2,
        cy=height / 2,
    )


def _uint(metadata: dict, name: str, file: Path, *, default: int | None = None) -> int:
    value = metadata.get(name, default)
    if value is None:
        raise KitFormatError(f"missing the {name!r} row", file=file, field=name)
    if not isinstance(value, int) or isinstance(value, bool) or value <= 0:
        raise KitFormatError(f"expected a positive unsigned int, got {value!r}", file=file, field=name)
    return value


@dataclass(frozen=True, eq=False)
class RecordingInputs:
    """A checked recording: its metadata, camera, table and stage-1 frames; depth and RGB are read per frame."""

    root: Path
    key: str
    fps: float
    num_frames: int
    width: int
    height: int
    frames_per_chunk: int
    metadata: dict
    camera: Camera
    table: TableCrop
    objects_2d: list[Objects2DFrame]
    hand_pose: list[PoseFrame]

    def time_ms(self, n: int) -> float:
        """The timestamp of frame ``n``: ``n · 1000 / fps``."""
        return n * 1000.0 / self.fps

    def depth_path(self, n: int) -> Path:
        return depth_frame_path(self.root, self.key, n, frames_per_chunk=self.frames_per_chunk)

    def rgb_path(self, n: int) -> Path:
        return rgb_frame_path(self.root, self.key, n, frames_per_chunk=self.frames_per_chunk)

    def read_depth(self, n: int) -> np.ndarray:
        """uint16 depth in mm ``[H, W]`` of frame ``n`` (:class:`KitFormatError` naming a bad or missing file)."""
        return read_depth_png(self.depth_path(n), shape=(self.height, self.width), frame=n)

    def read_rgb(self, n: int) -> np.ndarray:
        """BGR uint8 ``[H, W, 3]`` of frame ``n``."""
        return read_rgb_png(self.rgb_path(n), shape=(self.height, self.width), frame=n)

    @property
    def ground_truth_path(self) -> Path:
        return ground_truth_path(self.root, self.key)


def load_cam_norm(root: Path, key: str, cam_norm: str | os.PathLike | Mapping | None) -> dict:
    """The cam-norm entry of a recording, from a file, an already-read cam-norm object, or ``ROOT``'s own file."""
    if isinstance(cam_norm, Mapping):
        validate_cam_norm(dict(cam_norm))
        return cam_norm_for(cam_norm, key)
    path = Path(cam_norm) if cam_norm is not None else root / CAM_NORM_FILE
    if not path.is_file():
        hint = "" if cam_norm is not None else " (the dataset root's camera file; pass another one with --cam-norm)"
        raise KitFormatError(f"missing cam-norm file{hint}", file=path)
    return cam_norm_for(read_cam_norm(path), key, file=path)


def open_recording(
    path: str | os.PathLike,
    key: str | None = None,
    *,
    cam_norm: str | os.PathLike | Mapping | None = None,
    camera: Camera | None = None,
    table: TableCrop | None = None,
) -> RecordingInputs:
    """Locate and check a recording's inputs (see the module docstring); nothing is processed yet.

    ``cam_norm`` is a cam-norm file or object (default ``ROOT/bimacs_rgbd_data_cam_norm.json``). ``camera`` and
    ``table`` override what the cam-norm entry gives (then no cam-norm file is needed).
    """
    root, key = locate_recording(path, key)
    depth_meta_file = metadata_path(root, key, "depth")
    metadata = read_metadata(depth_meta_file)  # KitFormatError "missing metadata.csv" naming it
    fps = _uint(metadata, "fps", depth_meta_file)
    count = _uint(metadata, "frameCount", depth_meta_file)
    width = _uint(metadata, "frameWidth", depth_meta_file, default=640)
    height = _uint(metadata, "frameHeight", depth_meta_file, default=480)
    per_chunk = _uint(metadata, "framesPerChunk", depth_meta_file, default=100)
    rgb_meta_file = metadata_path(root, key, "rgb")
    if rgb_meta_file.is_file():
        rgb_meta = read_metadata(rgb_meta_file)
        for name in ("fps", "frameCount", "frameWidth", "frameHeight"):
            if name in rgb_meta and name in metadata and rgb_meta[name] != metadata[name]:
                raise KitFormatError(
                    f"{name} {rgb_meta[name]} disagrees with {metadata[name]} in {depth_meta_file}",
                    file=rgb_meta_file,
                    field=name,
                )

    if camera is None or table is None:
        entry = load_cam_norm(root, key, cam_norm)
        camera = camera or camera_for_size(entry["angle"], width, height)
        table = table or TableCrop.from_cam_norm(entry)
    if (camera.width, camera.height) != (width, height):
        raise KitFormatError(
            f"the camera is {camera.width}×{camera.height} but the frames are {width}×{height}", file=depth_meta_file
        )

    for n in range(count):
        p = depth_frame_path(root, key, n, frames_per_chunk=per_chunk)
        if not p.is_file():
            raise KitFormatError(
                f"missing depth frame; {depth_meta_file} gives frameCount {count}, "
                f"so frames 0..{count - 1} are expected",
                file=p,
                frame=n,
            )
    objects_2d = read_objects_2d(root, key, num_frames=count)
    hand_pose = read_hand_pose(root, key, num_frames=count)
    return RecordingInputs(
        root=root,
        key=key,
        fps=float(fps),
        num_frames=count,
        width=width,
        height=height,
        frames_per_chunk=per_chunk,
        metadata=metadata,
        camera=camera,
        table=table,
        objects_2d=objects_2d,
        hand_pose=hand_pose,
    )
