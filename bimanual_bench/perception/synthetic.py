"""Small synthetic RGB-D inputs for tests and benchmarks: depth images of axis-aligned boxes, and their 2D files.

This is not the simulator's renderer: scenes are a handful of boxes in the dataset's 3D frame (mm, tilt-corrected),
ray-cast exactly through the camera model of :mod:`~bimanual_bench.perception.camera`, so the expected 3D boxes of
a test are known. :func:`write_inputs` writes a recording's depth and RGB PNGs, ``metadata.csv``, ``2d_objects``,
``hand_pose`` and a cam-norm file with the KIT writers, in the layout :mod:`~bimanual_bench.perception.inputs`
reads.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .. import vocab
from ..kit.detections import HAND_JOINTS, Objects2DFrame, PoseFrame, write_hand_pose, write_objects_2d
from ..kit.metadata import default_metadata, write_cam_norm, write_metadata
from ..kit.paths import cam_norm_path, depth_frame_path, metadata_path, rgb_frame_path
from ..recording import recording_number
from .camera import Camera, box_corners, write_depth_png


def _rays64(camera: Camera) -> np.ndarray:
    u = (np.arange(camera.width) - camera.cx) / camera.fx
    v = -(np.arange(camera.height) - camera.cy) / camera.fy
    cam = np.empty((camera.height, camera.width, 3))
    cam[..., 0] = u[None, :]
    cam[..., 1] = v[:, None]
    cam[..., 2] = -1.0
    return cam @ camera.rotation.T


def project_box_2d(camera: Camera, box: np.ndarray) -> np.ndarray:
    """The 2D box ``(x, y, w, h)`` (image fractions) around the projection of a 3D box's 8 corners."""
    uv = camera.project(box_corners(box))
    lo, hi = np.nanmin(uv, axis=0), np.nanmax(uv, axis=0)
    size = np.array([camera.width, camera.height], dtype=np.float64)
    return np.concatenate([(lo + hi) / 2 / size, (hi - lo) / size])


def render_depth(camera: Camera, boxes: np.ndarray | Sequence) -> np.ndarray:
    """Depth in mm (float64 ``[H, W]``, 0 where nothing is hit) of solid axis-aligned boxes ``[K, 6]``.

    Each pixel's ray ``d · ray(u, v)`` is intersected with every box (slab method); the nearest hit wins. ``d`` is
    the depth along the optical axis, the quantity the sensor stores.
    """
    rays = _rays64(camera)
    depth = np.full((camera.height, camera.width), np.inf)
    for box in np.asarray(boxes, dtype=np.float64).reshape(-1, 6):
        uv = camera.project(box_corners(box))
        if np.isnan(uv).any():
            c0, c1, r0, r1 = 0, camera.width, 0, camera.height
        else:
            c0, r0 = np.clip(np.floor(uv.min(axis=0)).astype(int) - 1, 0, [camera.width, camera.height])
            c1, r1 = np.clip(np.ceil(uv.max(axis=0)).astype(int) + 2, 0, [camera.width, camera.height])
        if c1 <= c0 or r1 <= r0:
            continue
        ray = rays[r0:r1, c0:c1]
        with np.errstate(divide="ignore", invalid="ignore"):
            t1 = box[0::2] / ray
            t2 = box[1::2] / ray
        near = np.fmax.reduce(np.fmin(t1, t2), axis=-1)
        far = np.fmin.reduce(np.fmax(t1, t2), axis=-1)
        hit = (near <= far) & (near > 0)
        window = depth[r0:r1, c0:c1]
        np.copyto(window, np.minimum(window, np.where(hit, near, np.inf)))
    depth[~np.isfinite(depth)] = 0
    return depth


def box_points(box: np.ndarray, step: float = 5.0) -> np.ndarray:
    """A regular grid of points ``[N, 3]`` filling a box (``step`` mm apart, faces included)."""
    box = np.asarray(box, dtype=np.float64)
    axes = [np.linspace(box[2 * a], box[2 * a + 1], max(2, int(round((box[2 * a + 1] - box[2 * a]) / step)) + 1))
            for a in range(3)]  # fmt: skip
    return np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)


def objects_2d_frame(
    boxes_2d: np.ndarray | Sequence, candidates: Sequence[Sequence[tuple[int, float]]]
) -> Objects2DFrame:
    """A ``2d_objects`` frame from 2D boxes ``[n, 4]`` and, per box, its ``(class_id, certainty)`` candidates."""
    boxes_2d = np.asarray(boxes_2d, dtype=np.float64).reshape(-1, 4)
    if len(candidates) != len(boxes_2d):
        raise ValueError(f"{len(boxes_2d)} boxes but {len(candidates)} candidate lists")
    flat = [c for cands in candidates for c in cands]
    ids = np.array([c for c, _ in flat], dtype=np.int8)
    palette = np.array([[(37 * c) % 256, (91 * c + 60) % 256, (151 * c + 120) % 256] for c in range(16)], np.uint8)
    return Objects2DFrame(
        boxes=boxes_2d,
        class_count=np.full(len(boxes_2d), 16, dtype=np.int32),
        object_names=("",) * len(boxes_2d),
        candidate_offsets=np.concatenate(([0], np.cumsum([len(c) for c in candidates]))).astype(np.int64),
        candidate_class_ids=ids,
        candidate_certainties=np.array([p for _, p in flat], dtype=np.float64),
        candidate_detector_class=np.array([vocab.DETECTOR_CLASS_INDEX[c] for c in ids.tolist()], dtype=np.int16),
        candidate_colours=palette[ids.astype(np.intp)].reshape(-1, 3),
    )


def hand_keypoints(box_2d: np.ndarray) -> np.ndarray:
    """21 keypoints ``[21, 3]`` ``(x, y, confidence 1)`` spread over a 2D box (its corners included)."""
    x, y, w, h = np.asarray(box_2d, dtype=np.float64)
    gx, gy = np.meshgrid(np.linspace(x - w / 2, x + w / 2, 5), np.linspace(y - h / 2, y + h / 2, 4))
    pts = np.stack([gx.ravel(), gy.ravel(), np.ones(20)], axis=1)
    return np.concatenate([pts, [[x, y, 1.0]]])


def hand_pose_frame(persons: Sequence[Mapping[str, np.ndarray | None]]) -> PoseFrame:
    """A ``hand_pose`` frame: per person, ``{"left": [21, 3] or None, "right": [21, 3] or None}`` keypoints."""
    p = len(persons)
    points = np.full((p, 42, 3), np.nan)
    present = np.zeros((p, 42), dtype=bool)
    for i, person in enumerate(persons):
        for hand, sl in (("left", slice(0, 21)), ("right", slice(21, 42))):
            kp = person.get(hand)
            if kp is not None:
                points[i, sl] = np.asarray(kp, dtype=np.float64).reshape(21, 3)
                present[i, sl] = True
    labels = tuple(tuple(name if present[i, j] else None for j, name in enumerate(HAND_JOINTS)) for i in range(p))
    return PoseFrame(
        joint_names=HAND_JOINTS,
        points=points,
        colours=np.zeros((p, 42, 3), dtype=np.uint8),
        labels=labels,
        present=present,
    )


def rgb_from_depth(depth: np.ndarray) -> np.ndarray:
    """A grey BGR picture of a depth image (near is bright), to stand in for the RGB stream."""
    d = np.asarray(depth, dtype=np.float64)
    grey = np.where(d > 0, np.clip(255 - (d - 500) / 12, 30, 255), 0).astype(np.uint8)
    return np.repeat(grey[..., None], 3, axis=-1)


def write_inputs(
    root: str | os.PathLike,
    key: str,
    depth_frames: Sequence[np.ndarray],
    objects_2d: Sequence[Objects2DFrame],
    hand_pose: Sequence[PoseFrame],
    *,
    fps: int = 30,
    cam_norm: Mapping | None = None,
    rgb: bool = True,
) -> Path:
    """Write one recording's stage-2 inputs under a KIT root (see :mod:`~bimanual_bench.perception.inputs`).

    ``cam_norm`` is the recording's entry ``{"angle", "offset_rl", "offset_h", "offset_d"}``; a cam-norm file
    holding it for this recording is written at the root. Returns the recording folder
    ``ROOT/bimacs_rgbd_data/<key>``.
    """
    import cv2

    root = Path(root)
    n = len(depth_frames)
    h, w = np.asarray(depth_frames[0]).shape if n else (480, 640)
    meta = default_metadata(n, fps, width=w, height=h)
    for stream in ("rgb", "depth"):
        write_metadata(metadata_path(root, key, stream), meta)
    for t, depth in enumerate(depth_frames):
        write_depth_png(depth_frame_path(root, key, t), depth)
        if rgb:
            path = rgb_frame_path(root, key, t)
            path.parent.mkdir(parents=True, exist_ok=True)
            cv2.imwrite(os.fspath(path), rgb_from_depth(depth))
    write_objects_2d(root, key, objects_2d)
    write_hand_pose(root, key, hand_pose)
    if cam_norm is not None:
        write_cam_norm(
            cam_norm_path(root),
            {"key_indices": [recording_number(key) + 1], "map": {str(recording_number(key) + 1): dict(cam_norm)}},
        )
    return root / "bimacs_rgbd_data" / Path(*key.split("/"))


@dataclass(frozen=True)
class TableScene:
    """A seeded table-top scene: table, torso, head, arms, two hands and objects (boxes in mm), and its frames."""

    camera: Camera
    cam_norm: dict
    static: np.ndarray  # [S, 6] table, torso, head, wall
    objects: np.ndarray  # [K, 6]
    classes: tuple[int, ...]  # [K]
    hands: np.ndarray  # [2, 6] right, left


def table_scene(num_objects: int = 8, *, seed: int = 0, tilt: float = 19.0) -> TableScene:
    """The benchmark's scene: ``num_objects`` objects of the dataset's typical sizes on a table ~1.2 m away."""
    rng = np.random.default_rng(seed)
    cam_norm = {"angle": tilt, "offset_rl": 40, "offset_h": -810, "offset_d": -1300}
    top = -800.0
    static = np.array(
        [
            [-310, 390, top - 30, top, -1650, -950],  # table top (the crop box)
            [-175, 175, top - 150, -380, -1880, -1690],  # torso
            [-80, 80, -380, -150, -1830, -1690],  # head
            [-175, -115, top + 80, -380, -1690, -1380],  # right arm (image-left)
            [115, 175, top + 80, -380, -1690, -1380],  # left arm
            [-3000, 3000, -2500, 1500, -3600, -3500],  # back wall
        ],
        dtype=np.float64,
    )
    sizes = [(165, 75, 165), (86, 100, 86), (76, 260, 76), (110, 45, 75), (200, 290, 70), (190, 40, 70),
             (320, 22, 220), (270, 62, 62), (180, 70, 100), (102, 26, 147)]  # fmt: skip
    classes = (0, 7, 6, 10, 9, 8, 3, 4, 11, 13)
    spots = [(-330, -1130), (60, -1140), (-120, -1400), (330, -1380), (-360, -1450), (150, -1420), (300, -1100),
             (-40, -1260), (420, -1250), (-420, -1250)]  # fmt: skip
    objects = []
    for k in range(num_objects):
        sx, sy, sz = sizes[k % len(sizes)]
        x, z = spots[k % len(spots)]
        x += rng.uniform(-15, 15)
        z += rng.uniform(-15, 15)
        objects.append([x - sx / 2, x + sx / 2, top, top + sy, z - sz / 2, z + sz / 2])
    hands = np.array(
        [[-230, -130, top + 80, top + 140, -1420, -1320], [130, 230, top + 90, top + 150, -1400, -1300]],
        dtype=np.float64,
    )
    return TableScene(
        camera=Camera(tilt_deg=tilt),
        cam_norm=cam_norm,
        static=static,
        objects=np.array(objects, dtype=np.float64).reshape(-1, 6),
        classes=tuple(classes[k % len(classes)] for k in range(num_objects)),
        hands=hands,
    )


def scene_frames(
    scene: TableScene, num_frames: int, *, seed: int = 0, noise_mm: float = 1.5, invalid: float = 0.03
) -> tuple[list[np.ndarray], list[Objects2DFrame], list[PoseFrame], list[np.ndarray]]:
    """Frames of a scene whose hands sweep slowly: (uint16 depth, 2d_objects, hand_pose, true boxes [K + 2, 6]).

    Depth gets Gaussian noise growing with distance² (``noise_mm`` at 1 m) and a fraction ``invalid`` of pixels
    without depth; 2D boxes get a few pixels of jitter.
    """
    rng = np.random.default_rng(seed)
    cam = scene.camera
    depths, dets, poses, truth = [], [], [], []
    still = render_depth(cam, np.concatenate([scene.static, scene.objects]))
    still[still == 0] = np.inf
    for t in range(num_frames):
        shift = np.zeros(6)
        shift[0:2] = 40 * np.sin(t / 15)
        shift[4:6] = 20 * np.cos(t / 20)
        hands = scene.hands + shift
        moving = render_depth(cam, hands)
        depth = np.minimum(still, np.where(moving > 0, moving, np.inf))
        depth[~np.isfinite(depth)] = 0
        depth += rng.normal(0, 1, depth.shape) * noise_mm * (depth / 1000) ** 2
        depth[rng.random(depth.shape) < invalid] = 0
        depth = np.clip(np.rint(depth), 0, 65535).astype(np.uint16)
        b2 = np.array([project_box_2d(cam, b) for b in scene.objects]).reshape(-1, 4)
        b2[:, :2] += rng.normal(0, 2, (len(b2), 2)) / [cam.width, cam.height]
        cands = [[(c, 0.9)] + ([(vocab.OBJECT_ID["cup"], 0.05)] if c == 0 else []) for c in scene.classes]
        dets.append(objects_2d_frame(b2, cands))
        right, left = (hand_keypoints(project_box_2d(cam, hb)) for hb in hands)
        poses.append(hand_pose_frame([{"left": left, "right": right}]))
        depths.append(depth)
        truth.append(np.concatenate([scene.objects, hands]))
    return depths, dets, poses, truth
