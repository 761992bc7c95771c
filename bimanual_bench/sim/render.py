"""Rendering simulated recordings as RGB-D frames, with the stage-1 stand-ins and the true geometry.

For one simulated recording (:func:`sim_scene`: the same script, scene and motion as :func:`~.generate.simulate`,
before any perception noise) this draws, frame by frame, with the dataset's intrinsics and the recording's cam-norm
tilt (:func:`~bimanual_bench.perception.inputs.camera_for_size`):

- the table (its top slab, at the cam-norm height, over the cam-norm crop box: :func:`table_box`), the floor and a
  back wall;
- the subject: torso (the abdomen box of :class:`~.world.Body`), head, both arms (chains of small cubes from the
  shoulders through the elbows to the hands) and both hands (the true hand boxes);
- every object as a solid box of its true (noise-free) extents, in its class's colour.

Rendering is exact ray casting of axis-aligned boxes: per box, the slab test over the pixels of its projected
window (numpy, vectorised), keeping the nearest hit (a z-buffer holding the depth along the optical axis, the value
the sensor stores). The static part (table, floor, wall, torso, head) is cast once per recording.

The depth is then degraded like a structured-light sensor's (:class:`RenderParams`): noise growing with the square
of the distance, millimetre quantisation, no depth beyond the working range, shadow bands beside depth edges (the
projector sits beside the camera), random drop-outs, and no depth at all on the green bottle (it absorbs the
infrared pattern; a recording's bottle is green with probability ``green_bottle_prob``).

Stage 1 is stood in for from the same frames: ``2d_objects`` holds the projected true box of every object visible
in the frame (enough unoccluded pixels), with pixel jitter, a true-class candidate and sometimes a confusable one,
occasionally on top (confusions), and a few misses; ``hand_pose`` holds 21 keypoints per hand spread over the
projected hand box. ``true_3d_objects/frame_<n>.json`` (the ``3d_objects`` schema) holds the noise-free boxes the
frames were drawn from, past boxes 333 ms back.

:func:`render_recording` writes one recording (optionally a clip of its frames) in the dataset's layout::

    ROOT/bimacs_rgbd_data/<key>/{rgb,depth}/metadata.csv, chunk_<n // 100>/frame_<n>.png
    ROOT/bimacs_derived_data/<key>/{2d_objects,hand_pose,true_3d_objects}/frame_<n>.json
    ROOT/bimacs_rgbd_data_cam_norm.json   (written if missing)

which :func:`bimanual_bench.perception.pipeline.extract_recording` reads directly.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .. import vocab
from ..kit.detections import HAND_JOINTS, Objects2DFrame, PoseFrame, write_hand_pose, write_objects_2d
from ..kit.jsonfiles import write_frame_json
from ..kit.metadata import default_metadata, write_cam_norm, write_metadata
from ..kit.objects import objects_to_json
from ..kit.paths import (
    DERIVED_DIR,
    cam_norm_path,
    check_key,
    depth_frame_path,
    frame_file_name,
    metadata_path,
    rgb_frame_path,
)
from ..perception.camera import Camera, box_corners, write_depth_png
from ..perception.cloud import TableCrop
from ..perception.inputs import camera_for_size
from ..perception.smoothing import PAST_WINDOW_MS
from ..recording import parse_key, recording_number
from .datasets import recording_fps
from .generate import _noise, cam_norm, camera_setup, streams
from .motion import Trajectories, simulate_motion
from .noise import CONFUSABLE, NoiseParams
from .scripts import sample_script
from .static_boxes import table_box as world_table_box
from .subjects import SUBJECTS
from .world import (
    CLASS_COLOUR,
    DETECTOR_CLASS,
    Body,
    SceneObject,
    build_scene,
    make_body,
)

TRUE_OBJECTS = "true_3d_objects"
"""The derived folder holding the noise-free boxes the frames were rendered from (``3d_objects`` schema)."""

OBJECT_RGB: dict[str, tuple[int, int, int]] = {
    "bowl": (235, 235, 225),
    "knife": (170, 175, 180),
    "screwdriver": (220, 40, 40),
    "cuttingboard": (190, 140, 80),
    "whisk": (200, 200, 205),
    "hammer": (90, 60, 40),
    "bottle": (40, 150, 60),  # the green bottle; a clear one is drawn bluish
    "cup": (240, 200, 40),
    "banana": (240, 220, 60),
    "cereals": (200, 60, 40),
    "sponge": (250, 230, 60),
    "woodenwedge": (200, 160, 100),
    "saw": (150, 150, 160),
    "harddrive": (120, 120, 130),
}
"""Drawing colour (r, g, b) of each object class."""

_SKIN = (225, 180, 150)
_SHIRT = (60, 80, 140)
_TABLE = (150, 120, 90)
_FLOOR = (110, 110, 105)
_WALL = (200, 200, 195)
_CLEAR_BOTTLE = (170, 200, 220)


@dataclass(frozen=True)
class RenderParams:
    """The sensor's and the stand-in detector's imperfections (all zero/off gives clean inputs)."""

    depth_noise_mm: float = 1.2
    """Depth noise sd at 1 m; it grows with the square of the distance (≈2 mm at 1.3 m)."""
    min_range_mm: float = 400.0
    max_range_mm: float = 4500.0
    """No depth outside this range."""
    shadow_px: int = 2
    """Width of the band without depth beside a depth edge (on the far side, image-right of a nearer surface)."""
    edge_mm: float = 40.0
    """A depth step above this between neighbouring pixels is an edge."""
    dropout: float = 0.005
    """Fraction of pixels without depth at random."""
    green_bottle_prob: float = 0.5
    """Chance that a recording's bottle is the green one (no depth on it at all)."""
    rgb_noise: float = 3.0
    """Sd of the RGB pixel noise (0..255)."""
    jitter_px: float = 2.0
    """Sd of the 2D boxes' centre jitter (pixels); the size jitters by the same amount."""
    miss_rate: float = 0.02
    """Fraction of visible objects the stand-in detector misses in a frame."""
    confusion_rate: float = 0.02
    """Fraction of detections whose top candidate is a confusable class (the true class stays a candidate)."""
    second_candidate_prob: float = 0.5
    """Chance that a detection carries a low-certainty confusable candidate besides its class."""
    min_visible_px: int = 40
    """An object with fewer unoccluded pixels in a frame is not detected."""


CLEAN = RenderParams(
    depth_noise_mm=0.0, shadow_px=0, dropout=0.0, green_bottle_prob=0.0, rgb_noise=0.0, jitter_px=0.0,
    miss_rate=0.0, confusion_rate=0.0, second_candidate_prob=0.0,
)  # fmt: skip
"""A perfect sensor and detector (for tests of the geometry)."""


@dataclass(frozen=True, eq=False)
class SimScene:
    """What a recording is rendered from: its camera, body, objects and true motion (no perception noise)."""

    key: str
    seed: int
    fps: int
    cam_entry: dict
    camera: Camera
    body: Body
    objects: tuple[SceneObject, ...]
    traj: Trajectories
    green_bottle: bool
    rng_seed: np.random.SeedSequence = field(repr=False)

    @property
    def num_frames(self) -> int:
        return self.traj.boxes.shape[1]

    @property
    def class_names(self) -> tuple[str, ...]:
        return tuple(vocab.OBJECTS[c] for c in self.traj.class_ids.tolist())

    def true_boxes(self, t: int) -> np.ndarray:
        """float64 ``[E, 6]``: every entity's true box at frame ``t`` (hands first, then objects)."""
        return self.traj.boxes[:, t]

    def past_lag(self) -> int:
        """Frames back of the past box (333 ms)."""
        return int(np.floor(PAST_WINDOW_MS * self.fps / 1000.0 + 1e-6))


def _render_rng(seed: int, key: str) -> np.random.SeedSequence:
    return np.random.SeedSequence(entropy=int(seed), spawn_key=(recording_number(key), 0x52454E44))  # "REND"


def sim_scene(
    key: str, *, seed: int, noise: NoiseParams | str = "default", params: RenderParams | None = None
) -> SimScene:
    """The scene and true motion of a simulated recording, exactly as :func:`~.generate.simulate` draws them."""
    params = params or RenderParams()
    subject_id, task, _ = parse_key(key)
    noise_params = _noise(None, noise)
    subject = SUBJECTS[vocab.SUBJECTS[subject_id - 1]]
    fps = recording_fps(key)
    rng = streams(seed, key)
    script = sample_script(task, subject, fps, rng["script"], label_jitter_s=noise_params.label_jitter_s)
    entry = camera_setup(seed, subject_id)
    body = make_body(subject, entry["offset_h"] + 10.0, rng["scene"])
    objects = build_scene(task, script.used_classes(), body, rng["scene"])
    traj = simulate_motion(task, script, objects, body, subject, rng["motion"])
    ss = _render_rng(seed, key)
    green = bool(np.random.default_rng(ss.spawn(1)[0]).random() < params.green_bottle_prob)
    return SimScene(
        key=key,
        seed=int(seed),
        fps=int(fps),
        cam_entry=dict(entry),
        camera=camera_for_size(entry["angle"], 640, 480),
        body=body,
        objects=tuple(objects),
        traj=traj,
        green_bottle=green,
        rng_seed=ss,
    )


def _frame_rng(scene: SimScene, stream: int, t: int) -> np.random.Generator:
    ss = scene.rng_seed
    return np.random.default_rng(np.random.SeedSequence(ss.entropy, spawn_key=(*ss.spawn_key, stream, t)))


TABLE_EDGE_MARGIN_MM = 3.0
"""How far the drawn table top stays inside the crop box's faces (depth noise moves its points ~1 mm across them)."""


def table_box(scene: SimScene) -> np.ndarray:
    """The drawn table top ``(x0, x1, y0, y1, z0, z1)``: the world's table slab (:func:`.static_boxes.table_box`,
    top at the body's ``table_y``) cut to the cam-norm crop box, less :data:`TABLE_EDGE_MARGIN_MM` (its top stays).

    The cam-norm offsets locate the table, and stage 2 removes it from object clouds with a box of half-extents
    (350, 20, 350) mm around them; a table drawn wider than that box (the world's is ±480 mm, and the crop is
    centred ~40 mm off the body) leaves strips that merge with every object standing on them into one Euclidean
    cluster. Objects laid out beyond the crop box's sides overhang the drawn table (nothing holds them up: the
    simulator has no physics), and are seen alone, as they would be on a table the crop removes.
    """
    crop = TableCrop.from_cam_norm(scene.cam_entry)
    box = world_table_box(scene.body)
    box[0::2] = np.maximum(box[0::2], crop.lower + TABLE_EDGE_MARGIN_MM)  # x0, y0, z0
    box[[1, 5]] = np.minimum(box[[1, 5]], (crop.upper - TABLE_EDGE_MARGIN_MM)[[0, 2]])  # x1, z1
    return box


# --- ray casting ---------------------------------------------------------------------------------------------------


class _ZBuffer:
    """Depth (along the optical axis) and primitive id per pixel; boxes are cast into it one at a time."""

    def __init__(self, camera: Camera) -> None:
        self.camera = camera
        ax, by, cz = camera.separable_rays  # point of (v, u) at depth d: (d·ax[u], d·by[v], d·cz[v])
        self.ax, self.by, self.cz = ax, by, cz
        with np.errstate(divide="ignore"):
            self.inv_ax, self.inv_by, self.inv_cz = 1.0 / ax, 1.0 / by, 1.0 / cz
        self.depth = np.full((camera.height, camera.width), np.inf)
        self.ids = np.full((camera.height, camera.width), -1, dtype=np.int32)
        self.face = np.zeros((camera.height, camera.width), dtype=np.int8)

    def copy(self) -> _ZBuffer:
        out = object.__new__(_ZBuffer)
        out.__dict__.update(self.__dict__)
        out.depth, out.ids, out.face = self.depth.copy(), self.ids.copy(), self.face.copy()
        return out

    def window(self, box: np.ndarray) -> tuple[int, int, int, int] | None:
        cam = self.camera
        uv = cam.project(box_corners(box))
        if np.isnan(uv).any():
            return 0, cam.width, 0, cam.height
        c0, r0 = np.clip(np.floor(uv.min(axis=0)).astype(int) - 1, 0, [cam.width, cam.height])
        c1, r1 = np.clip(np.ceil(uv.max(axis=0)).astype(int) + 2, 0, [cam.width, cam.height])
        if c1 <= c0 or r1 <= r0:
            return None
        return int(c0), int(c1), int(r0), int(r1)

    def cast(self, box: np.ndarray, pid: int) -> None:
        """Cast one solid box ``(x0, x1, y0, y1, z0, z1)``: pixels whose nearest hit it is take id ``pid``."""
        box = np.asarray(box, dtype=np.float64)
        win = self.window(box)
        if win is None:
            return
        c0, c1, r0, r1 = win
        with np.errstate(invalid="ignore"):
            # Slabs: x depends on the column only, y and z on the row only (the tilt turns about x).
            tx0, tx1 = box[0] * self.inv_ax[c0:c1], box[1] * self.inv_ax[c0:c1]
            ty0, ty1 = box[2] * self.inv_by[r0:r1], box[3] * self.inv_by[r0:r1]
            tz0, tz1 = box[4] * self.inv_cz[r0:r1], box[5] * self.inv_cz[r0:r1]
            nx, fx = np.fmin(tx0, tx1), np.fmax(tx0, tx1)
            ny, fy = np.fmin(ty0, ty1), np.fmax(ty0, ty1)
            nz, fz = np.fmin(tz0, tz1), np.fmax(tz0, tz1)
            nyz = np.fmax(ny, nz)[:, None]
            near = np.fmax(nyz, nx[None, :])
            far = np.fmin(np.fmin(fy, fz)[:, None], fx[None, :])
        hit = (near <= far) & (near > 0)
        win_depth = self.depth[r0:r1, c0:c1]
        better = hit & (near < win_depth)
        if not better.any():
            return
        win_depth[better] = near[better]
        self.ids[r0:r1, c0:c1][better] = pid
        # Which face was hit (0: x, 1: y, 2: z), for shading.
        face = np.where(nx[None, :] >= nyz, 0, np.where(ny[:, None] >= nz[:, None], 1, 2)).astype(np.int8)
        self.face[r0:r1, c0:c1][better] = face[better]


def _arm_cubes(shoulder: np.ndarray, hand: np.ndarray, side: float, size: float = 70.0) -> np.ndarray:
    """Boxes ``[k, 6]`` of one arm: cubes along shoulder → elbow → the hand's back."""
    elbow = (shoulder + hand) / 2 + np.array([side * 70.0, -110.0, -40.0])
    pts = []
    for a, b in ((shoulder, elbow), (elbow, hand)):
        n = max(2, int(np.ceil(np.linalg.norm(b - a) / (0.6 * size))))
        s = np.linspace(0.0, 1.0, n, endpoint=False)[:, None]
        pts.append(a + (b - a) * s)
    pts.append(hand[None])
    c = np.concatenate(pts)
    half = size / 2
    return np.stack([c[:, 0] - half, c[:, 0] + half, c[:, 1] - half, c[:, 1] + half, c[:, 2] - half, c[:, 2] + half], 1)


@dataclass(frozen=True, eq=False)
class Frame:
    """One rendered frame: RGB (BGR order, OpenCV), depth in mm (uint16, 0 = none) and the primitive ids."""

    bgr: np.ndarray
    depth: np.ndarray
    clean_depth: np.ndarray
    ids: np.ndarray
    """int32 ``[H, W]``: entity index (hands 0, 1, then objects) or a negative id for static parts/body/none."""


# negative ids of the non-entity parts
_NONE, _TABLE_ID, _FLOOR_ID, _WALL_ID, _TORSO_ID, _HEAD_ID, _ARM_ID = -1, -2, -3, -4, -5, -6, -7


class Renderer:
    """Renders the frames of a :class:`SimScene` (see the module docstring)."""

    def __init__(self, scene: SimScene, params: RenderParams | None = None) -> None:
        self.scene = scene
        self.params = params or RenderParams()
        self.camera = scene.camera
        body = scene.body
        bx, ty = body.table_x, body.table_y
        self.table = table_box(scene)
        t = body.torso
        shoulder_y = t[3]
        self.head = np.array([bx - 75.0, bx + 75.0, shoulder_y + 40.0, shoulder_y + 260.0, t[4] + 10.0, t[5] + 10.0])
        zc = (t[4] + t[5]) / 2
        self.shoulders = np.array(
            [[t[0] + 35.0, shoulder_y - 40.0, zc + 30.0], [t[1] - 35.0, shoulder_y - 40.0, zc + 30.0]]
        )  # right (image-left), left
        zb = _ZBuffer(self.camera)
        zb.cast(np.array([-4000.0, 4000.0, -2500.0, 2500.0, -3620.0, -3600.0]), _WALL_ID)
        zb.cast(np.array([-4000.0, 4000.0, ty - 780.0, ty - 760.0, -3600.0, 0.0]), _FLOOR_ID)
        zb.cast(self.table, _TABLE_ID)
        zb.cast(t, _TORSO_ID)
        zb.cast(self.head, _HEAD_ID)
        self._static = zb
        names = scene.class_names
        colours = [_SKIN, _SKIN]
        for name in names[2:]:
            rgb = OBJECT_RGB[name]
            if name == "bottle" and not scene.green_bottle:
                rgb = _CLEAR_BOTTLE
            colours.append(rgb)
        # palette index: entity e at e, the static parts at len + (-id)
        E = len(names)
        self._E = E
        pal = np.zeros((E + 8, 3), dtype=np.float64)
        pal[:E] = colours
        for pid, rgb in ((_NONE, (0, 0, 0)), (_TABLE_ID, _TABLE), (_FLOOR_ID, _FLOOR), (_WALL_ID, _WALL),
                         (_TORSO_ID, _SHIRT), (_HEAD_ID, _SKIN), (_ARM_ID, _SHIRT)):  # fmt: skip
            pal[E - pid] = rgb
        shade = np.array([0.78, 1.0, 0.88])  # by the face hit: x, y (top), z (front)
        self._shaded = np.clip(pal[:, None, ::-1] * shade[None, :, None], 0, 255).astype(np.uint8).reshape(-1, 3)
        grain_rng = np.random.default_rng(scene.rng_seed.spawn(2)[1])
        h, w = self.camera.height, self.camera.width
        self._grain = np.rint(grain_rng.normal(0.0, self.params.rgb_noise, (h, w * 3 + 997))).astype(np.int16)
        self._no_depth = np.zeros(E + 8, dtype=bool)
        if scene.green_bottle:
            self._no_depth[[e for e, n in enumerate(names) if n == "bottle"]] = True

    def _rng(self, t: int) -> np.random.Generator:
        return _frame_rng(self.scene, 1, t)

    def zbuffer(self, t: int) -> _ZBuffer:
        """The noise-free z-buffer of frame ``t``."""
        zb = self._static.copy()
        boxes = self.scene.true_boxes(t)
        for h, side in ((0, -1.0), (1, 1.0)):
            hb = boxes[h]
            hc = np.array([(hb[0] + hb[1]) / 2, (hb[2] + hb[3]) / 2, hb[4]])  # the hand's back face (toward the body)
            for cube in _arm_cubes(self.shoulders[h], hc, side):
                zb.cast(cube, _ARM_ID)
        for e in range(len(boxes)):
            zb.cast(boxes[e], e)
        return zb

    def render(self, t: int) -> Frame:
        """Frame ``t``: colour, sensor depth (noisy, with holes) and the ids of what each pixel shows."""
        p = self.params
        zb = self.zbuffer(t)
        rng = self._rng(t)
        ids = zb.ids
        pal_idx = np.where(ids >= 0, ids, self._E - ids)
        clean = np.where(np.isfinite(zb.depth), zb.depth, 0.0).astype(np.float32)
        bgr = self._shaded[pal_idx * 3 + zb.face]  # uint8 [H, W, 3]
        if p.rgb_noise:  # a fixed noise texture, shifted by a random offset each frame (cheap, looks alike)
            off = int(rng.integers(self._grain.shape[1] - bgr.shape[1] * 3))
            grain = self._grain[:, off : off + bgr.shape[1] * 3].reshape(bgr.shape)
            bgr = np.clip(bgr.astype(np.int16) + grain, 0, 255).astype(np.uint8)

        d = clean.copy()
        if p.depth_noise_mm:
            noise = rng.standard_normal(d.shape, dtype=np.float32)
            d += noise * (np.float32(p.depth_noise_mm * 1e-6) * d * d)
        np.rint(d, out=d)
        bad = (d < p.min_range_mm) | (d > p.max_range_mm) | self._no_depth[pal_idx]
        if p.shadow_px:
            # the projector is to the camera's right: a nearer surface's right edge casts a band without depth
            edge = np.zeros_like(bad)
            edge[:, 1:] = (clean[:, 1:] - clean[:, :-1]) > p.edge_mm  # the pixel to the right is farther
            band = edge.copy()
            for k in range(1, p.shadow_px):
                band[:, k:] |= edge[:, :-k]
            bad |= band
        if p.dropout:
            bad |= rng.random(d.shape, dtype=np.float32) < p.dropout
        d[bad] = 0
        return Frame(bgr=bgr, depth=d.astype(np.uint16), clean_depth=clean, ids=ids)

    # --- stage-1 stand-ins -----------------------------------------------------------------------------------------

    def box_2d(self, box: np.ndarray) -> np.ndarray | None:
        """``(x, y, w, h)`` image fractions around the projected box, clipped to the image; None if outside."""
        cam = self.camera
        uv = cam.project(box_corners(box))
        if np.isnan(uv).any():
            return None
        lo = np.clip(uv.min(axis=0), 0, [cam.width, cam.height])
        hi = np.clip(uv.max(axis=0), 0, [cam.width, cam.height])
        if (hi - lo).min() < 2:
            return None
        size = np.array([cam.width, cam.height], dtype=np.float64)
        return np.concatenate([(lo + hi) / 2 / size, (hi - lo) / size])

    def detections(self, t: int, frame: Frame) -> tuple[Objects2DFrame, PoseFrame]:
        """The ``2d_objects`` and ``hand_pose`` frames of frame ``t``."""
        p = self.params
        rng = _frame_rng(self.scene, 2, t)
        cam = self.camera
        size = np.array([cam.width, cam.height], dtype=np.float64)
        visible = np.bincount(frame.ids[frame.ids >= 0].ravel(), minlength=self._E)
        boxes = self.scene.true_boxes(t)
        names = self.scene.class_names
        b2s, cands = [], []
        for e in range(2, self._E):
            if visible[e] < p.min_visible_px or rng.random() < p.miss_rate:
                continue
            b2 = self.box_2d(boxes[e])
            if b2 is None:
                continue
            if p.jitter_px:
                b2 = b2 + np.concatenate([rng.normal(0, p.jitter_px, 2), rng.normal(0, p.jitter_px, 2)]) / np.tile(
                    size, 2
                )
                b2[2:] = np.maximum(b2[2:], 2.0 / size)
            cid = vocab.OBJECT_ID[names[e]]
            top = float(np.round(rng.uniform(0.6, 0.99), 4))
            c = [(cid, top)]
            alts = CONFUSABLE.get(names[e], ())
            if alts and rng.random() < p.confusion_rate:
                alt = vocab.OBJECT_ID[alts[int(rng.integers(len(alts)))]]
                c = [(alt, top), (cid, float(np.round(top * rng.uniform(0.3, 0.9), 4)))]
            elif alts and rng.random() < p.second_candidate_prob:
                alt = vocab.OBJECT_ID[alts[int(rng.integers(len(alts)))]]
                c.append((alt, float(np.round(rng.uniform(0.02, 0.2), 4))))
            b2s.append(b2)
            cands.append(c)
        flat = [c for cs in cands for c in cs]
        ids = np.array([c for c, _ in flat], dtype=np.int8)
        objects = Objects2DFrame(
            boxes=np.array(b2s, dtype=np.float64).reshape(-1, 4),
            class_count=np.full(len(b2s), 16, dtype=np.int32),
            object_names=tuple(vocab.OBJECTS[cs[0][0]] for cs in cands),
            candidate_offsets=np.concatenate(([0], np.cumsum([len(cs) for cs in cands]))).astype(np.int64),
            candidate_class_ids=ids,
            candidate_certainties=np.array([q for _, q in flat], dtype=np.float64),
            candidate_detector_class=DETECTOR_CLASS[ids.astype(np.intp)].astype(np.int16),
            candidate_colours=CLASS_COLOUR[ids.astype(np.intp)].reshape(-1, 3),
        )
        points = np.full((1, 42, 3), np.nan)
        present = np.zeros((1, 42), dtype=bool)
        for h, sl in ((0, slice(21, 42)), (1, slice(0, 21))):  # RightHand: RHand_*, LeftHand: LHand_*
            if visible[h] < p.min_visible_px:
                continue
            b2 = self.box_2d(boxes[h])
            if b2 is None:
                continue
            x, y, w, hh = b2
            gx, gy = np.meshgrid(np.linspace(x - 0.4 * w, x + 0.4 * w, 5), np.linspace(y - 0.4 * hh, y + 0.4 * hh, 4))
            kp = np.stack([gx.ravel(), gy.ravel()], axis=1)
            kp = np.concatenate([kp, [[x, y]]])
            if p.jitter_px:
                kp = kp + rng.normal(0, p.jitter_px, kp.shape) / size
            points[0, sl, :2] = np.clip(kp, 1e-4, 1.0)
            points[0, sl, 2] = np.round(rng.uniform(0.3, 0.9, 21), 4) if p.jitter_px else 1.0
            present[0, sl] = True
        labels = (tuple(n if present[0, j] else None for j, n in enumerate(HAND_JOINTS)),)
        pose = PoseFrame(
            joint_names=HAND_JOINTS,
            points=points,
            colours=np.zeros((1, 42, 3), np.uint8),
            labels=labels,
            present=present,
        )
        return objects, pose

    def true_objects(self, t: int, t0: int = 0) -> list[dict]:
        """The ``3d_objects`` list of the true boxes in view at frame ``t`` (past boxes 333 ms back, not before
        ``t0``)."""
        boxes = self.scene.true_boxes(t)
        past = self.scene.true_boxes(max(t0, t - self.scene.past_lag()))
        keep = [e for e in range(self._E) if self.box_2d(boxes[e]) is not None]
        cids = self.scene.traj.class_ids[keep]
        return objects_to_json(
            cids,
            [self.scene.traj.labels[e] for e in keep],
            np.round(boxes[keep], 2),
            np.round(past[keep], 2),
            np.ones(len(keep)),
            DETECTOR_CLASS[cids],
            CLASS_COLOUR[cids],
        )


def true_objects_path(root: str | os.PathLike, key: str, n: int) -> Path:
    """``ROOT/bimacs_derived_data/<key>/true_3d_objects/frame_<n>.json``."""
    check_key(key)
    return Path(root, DERIVED_DIR, *key.split("/"), TRUE_OBJECTS, frame_file_name(n))


def render_recording(
    root: str | os.PathLike,
    key: str,
    *,
    seed: int,
    noise: NoiseParams | str = "default",
    frames: Sequence[int] | range | None = None,
    params: RenderParams | None = None,
    progress: bool = False,
    scene: SimScene | None = None,
    on_frame: Callable[[int, Frame], None] | None = None,
    rgb: bool = True,
) -> Path:
    """Render a simulated recording (or the clip ``frames`` of it, renumbered from 0) under the KIT root ``root``.

    Writes RGB and depth PNGs with their ``metadata.csv``, ``2d_objects``, ``hand_pose`` and ``true_3d_objects``,
    and the seed's cam-norm file if the root has none. ``on_frame(t, frame)`` is called with every rendered
    :class:`Frame` (``t`` the simulator's frame). ``rgb=False`` leaves the RGB stream out (stages 2–3 do not
    read it; only ``show`` does). Returns the recording's RGB-D folder.
    """
    import cv2
    from tqdm import tqdm

    params = params or RenderParams()
    scene = scene or sim_scene(key, seed=seed, noise=noise, params=params)
    frames = range(scene.num_frames) if frames is None else frames
    frames = [int(f) for f in frames]
    if not frames or min(frames) < 0 or max(frames) >= scene.num_frames:
        raise ValueError(f"{key}: frames must lie within 0..{scene.num_frames - 1}")
    renderer = Renderer(scene, params)
    root = Path(root)
    meta = default_metadata(len(frames), scene.fps)
    for stream in ("rgb", "depth") if rgb else ("depth",):
        write_metadata(metadata_path(root, key, stream), meta)
    dets, poses = [], []
    t0 = frames[0]
    for n, t in enumerate(tqdm(frames, desc=f"rendering {key}", unit="frame", disable=not progress, leave=False)):
        frame = renderer.render(t)
        if on_frame is not None:
            on_frame(t, frame)
        write_depth_png(depth_frame_path(root, key, n), frame.depth)
        if rgb:
            rgb_path = rgb_frame_path(root, key, n)
            rgb_path.parent.mkdir(parents=True, exist_ok=True)
            if not cv2.imwrite(os.fspath(rgb_path), frame.bgr, [cv2.IMWRITE_PNG_COMPRESSION, 1]):
                raise OSError(f"{rgb_path}: could not write the PNG")
        o2d, pose = renderer.detections(t, frame)
        dets.append(o2d)
        poses.append(pose)
        write_frame_json(true_objects_path(root, key, n), renderer.true_objects(t, t0))
    write_objects_2d(root, key, dets)
    write_hand_pose(root, key, poses)
    if not cam_norm_path(root).is_file():
        write_cam_norm(cam_norm_path(root), cam_norm(seed))
    return metadata_path(root, key, "rgb").parent.parent
