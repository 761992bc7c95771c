"""Stages 2–3 over a recording: RGB-D frames + stage-1 detections → tracked 3D boxes → spatial relations.

Per frame (:meth:`FrameExtractor.process`):

1. observations: the hands first (per person of ``hand_pose``: right hand, then left hand; 2D box from the valid
   keypoints, class RightHand/LeftHand, certainty 1, uncropped cloud), then the ``2d_objects`` detections in file
   order (table-cropped cloud); each 2D box becomes a 3D box (:func:`~bimanual_bench.perception.boxes.patch_box`:
   only the patch's valid pixels are back-projected, with the camera's cached ray factors, table-cropped and
   voxel-downsampled before clustering; with ``workers`` > 1 the patches run on that many threads), and a
   detection without a qualifying cluster is dropped for the frame; a detection without candidates is skipped
   (it can neither be matched nor start an instance);
2. the tracker (:class:`~bimanual_bench.perception.tracking.Tracker`) names, smooths and past-boxes them;
3. stage 3: :func:`~bimanual_bench.perception.relations.compute_relation_bits` on the frame's boxes and past boxes
   in ``kit`` (released files, quirks included) or ``corrected`` mode.

:func:`extract_recording` runs that over every frame of a recording (with a tqdm progress bar) and returns a
:class:`~bimanual_bench.recording.Recording`, which :func:`bimanual_bench.kit.write_recording` writes as
``3d_objects`` / ``spatial_relations`` files.
"""

from __future__ import annotations

import os
from collections.abc import Iterator, Mapping
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np
from tqdm import tqdm

from .. import vocab
from ..kit.detections import Objects2DFrame, PoseFrame
from ..kit.labels import decode_labels, read_labels
from ..recording import Recording
from .boxes import DEFAULT_PARAMS, BoxParams, hand_box_2d, patch_bounds, patch_box
from .camera import Camera
from .cloud import TableCrop
from .inputs import RecordingInputs, open_recording
from .relations import MODES, compute_relation_bits
from .tracking import NUM_CLASSES, Observations, TrackedFrame, Tracker

HAND_COLOURS: dict[int, tuple[int, int, int]] = {
    vocab.LEFT_HAND: (255, 0, 255),
    vocab.RIGHT_HAND: (255, 255, 0),
}
"""``colour`` written for hands (magenta left, yellow right, as the simulator writes them)."""

DEFAULT_WORKERS: int = min(2, os.cpu_count() or 1)
"""Threads the command line uses for a frame's patches (results do not depend on it)."""

HAND_DETECTOR_CLASS: int = 0
"""The ``class_index`` of hands in the files."""

_HANDS = ((vocab.RIGHT_HAND, slice(21, 42)), (vocab.LEFT_HAND, slice(0, 21)))  # HAND_JOINTS: LHand_0..20, RHand_0..20


@dataclass(frozen=True, eq=False)
class Detections:
    """Every 2D box of a frame (hands, then objects) and what stage 2 made of it, for drawing and diagnostics."""

    boxes_2d: np.ndarray  # float64 [m, 4] (x, y, w, h), image fractions
    candidates: np.ndarray  # bool [m, 16], the classes among the detection's candidates
    classes: np.ndarray  # int64 [m], top candidate class (-1 for a detection without candidates)
    certainties: np.ndarray  # float64 [m], top candidate certainty (NaN without candidates)
    detector_class: np.ndarray  # int16 [m], top candidate class_index
    colours: np.ndarray  # uint8 [m, 3], top candidate colour [r, g, b]
    is_hand: np.ndarray  # bool [m]
    boxes_3d: np.ndarray  # float64 [m, 6], raw 3D box, NaN where no qualifying cluster

    @property
    def has_box(self) -> np.ndarray:
        """bool [m]: the detections that got a 3D box (the tracker's observations, in this order)."""
        return np.isfinite(self.boxes_3d).all(axis=1)

    def observations(self) -> Observations:
        """The tracker's input: the detections that got a 3D box."""
        keep = np.flatnonzero(self.has_box)
        return Observations(
            centres=self.boxes_2d[keep, :2].copy(),
            boxes=self.boxes_3d[keep],
            candidates=self.candidates[keep],
            classes=self.classes[keep],
            certainties=self.certainties[keep],
            detector_class=self.detector_class[keep],
            colours=self.colours[keep],
        )


@dataclass(frozen=True, eq=False)
class FrameResult:
    """One frame's output: the tracked instances, their relations, and the frame's detections."""

    t_ms: float
    tracked: TrackedFrame
    relations: np.ndarray  # uint16 [k, k]
    observations: Observations
    detections: Detections


class FrameExtractor:
    """Stages 2–3, frame by frame, holding the tracker's state.

    ``camera`` gives the intrinsics and tilt, ``table`` the crop box, ``mode`` the relation mode, ``params`` the box
    parameters (the paper's by default), ``tracker`` a configured :class:`Tracker` (a default one otherwise).
    """

    def __init__(
        self,
        camera: Camera,
        table: TableCrop,
        *,
        mode: str = "kit",
        params: BoxParams = DEFAULT_PARAMS,
        tracker: Tracker | None = None,
        workers: int = 1,
        downsample: bool = True,
        labeller=None,
    ) -> None:
        if mode not in MODES:
            raise ValueError(f"unknown relation mode {mode!r}; expected one of {list(MODES)}")
        if not isinstance(workers, int) or workers < 1:
            raise ValueError(f"workers must be a positive integer, got {workers!r}")
        self.camera = camera
        self.table = table
        self.mode = mode
        self.params = params
        self.tracker = tracker if tracker is not None else Tracker()
        self.workers = workers
        self._rays = camera.separable_rays  # computed once, read by every worker thread
        self._pool: ThreadPoolExecutor | None = None
        self._downsample = downsample
        self._labeller = labeller

    def close(self) -> None:
        """Stop the worker threads (if any); the extractor can still be used, single-threaded pools restart."""
        if self._pool is not None:
            self._pool.shutdown(wait=True)
            self._pool = None

    def __enter__(self) -> FrameExtractor:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def _boxes(self, depth: np.ndarray, jobs: list[tuple[np.ndarray, TableCrop | None]]) -> list[np.ndarray | None]:
        """The 3D boxes of ``(box_2d, table or None)`` jobs over one depth frame, on ``workers`` threads."""
        if self.workers == 1 or len(jobs) < 2:
            return [self._box(depth, b2, table) for b2, table in jobs]
        if self._pool is None:
            self._pool = ThreadPoolExecutor(self.workers, thread_name_prefix="stage2")
        # numpy and the k-d tree release the GIL in their loops, so patches overlap on several cores.
        return list(self._pool.map(lambda job: self._box(depth, *job), jobs))

    def _box(self, depth: np.ndarray, box2d: np.ndarray, table: TableCrop | None) -> np.ndarray | None:
        bounds = patch_bounds(box2d, self.camera.width, self.camera.height)
        return patch_box(
            depth,
            self._rays,
            bounds,
            self.params,
            table=table,
            downsample=self._downsample,
            labeller=self._labeller,
        )

    def observe(self, depth: np.ndarray, objects_2d: Objects2DFrame, hands: PoseFrame | None) -> Detections:
        """Stage 2 up to the raw 3D boxes: every 2D box of the frame and its 3D box (NaN if none)."""
        depth = np.asarray(depth)
        if depth.shape != (self.camera.height, self.camera.width):
            raise ValueError(
                f"expected a depth image of shape {(self.camera.height, self.camera.width)}, got {depth.shape}"
            )
        rows: list[tuple] = []  # (box_2d, candidate ids, class, certainty, detector class, colour, is_hand, table)
        if hands is not None:
            for person in hands.points:
                for cls, joints in _HANDS:
                    b2 = hand_box_2d(person[joints])
                    if b2 is not None:
                        rows.append((b2, [cls], cls, 1.0, HAND_DETECTOR_CLASS, HAND_COLOURS[cls], True, None))
        offsets = objects_2d.candidate_offsets.tolist()
        for i in range(len(objects_2d)):
            lo, hi = offsets[i], offsets[i + 1]
            b2 = objects_2d.boxes[i]
            if hi > lo:
                top = lo + int(np.argmax(objects_2d.candidate_certainties[lo:hi]))
                rows.append(
                    (
                        b2,
                        objects_2d.candidate_class_ids[lo:hi].tolist(),
                        int(objects_2d.candidate_class_ids[top]),
                        float(objects_2d.candidate_certainties[top]),
                        int(objects_2d.candidate_detector_class[top]),
                        objects_2d.candidate_colours[top].tolist(),
                        False,
                        self.table,
                    )
                )
            else:  # no candidates: it can neither be matched nor start an instance
                rows.append((b2, [], -1, float("nan"), 0, (128, 128, 128), False, None))
        jobs = [k for k, r in enumerate(rows) if r[1]]
        boxes_3d = np.full((len(rows), 6), np.nan)
        for k, box in zip(jobs, self._boxes(depth, [(rows[k][0], rows[k][7]) for k in jobs]), strict=True):
            if box is not None:
                boxes_3d[k] = box
        m = len(rows)
        candidates = np.zeros((m, NUM_CLASSES), dtype=bool)
        for k, row in enumerate(rows):
            candidates[k, row[1]] = True
        return Detections(
            boxes_2d=np.array([r[0] for r in rows], dtype=np.float64).reshape(m, 4),
            candidates=candidates,
            classes=np.array([r[2] for r in rows], dtype=np.int64),
            certainties=np.array([r[3] for r in rows], dtype=np.float64),
            detector_class=np.array([r[4] for r in rows], dtype=np.int16),
            colours=np.array([r[5] for r in rows], dtype=np.uint8).reshape(m, 3),
            is_hand=np.array([r[6] for r in rows], dtype=bool),
            boxes_3d=boxes_3d,
        )

    def process(
        self, depth: np.ndarray, objects_2d: Objects2DFrame, hands: PoseFrame | None, t_ms: float
    ) -> FrameResult:
        """Stages 2–3 on one frame at time ``t_ms`` (ms since the recording's start)."""
        detections = self.observe(depth, objects_2d, hands)
        obs = detections.observations()
        tracked = self.tracker.update(t_ms, obs)
        k = len(tracked)
        if k:
            relations = compute_relation_bits(tracked.boxes[None], tracked.past_boxes[None], mode=self.mode)[0]
        else:
            relations = np.zeros((0, 0), dtype=np.uint16)
        return FrameResult(t_ms=t_ms, tracked=tracked, relations=relations, observations=obs, detections=detections)


def iter_frames(
    inputs: RecordingInputs,
    *,
    mode: str = "kit",
    stop: int | None = None,
    progress: bool = False,
    workers: int = 1,
    extractor: FrameExtractor | None = None,
) -> Iterator[FrameResult]:
    """Run stages 2–3 over frames ``0..stop − 1`` (all by default) of a checked recording, yielding each result.

    With ``workers`` > 1 the patches of a frame are processed on that many threads and the next depth frame is
    read (PNG decoding) while the current one is processed.
    """
    own = extractor is None
    extractor = extractor or FrameExtractor(inputs.camera, inputs.table, mode=mode, workers=workers)
    stop = inputs.num_frames if stop is None else min(int(stop), inputs.num_frames)
    reader = ThreadPoolExecutor(1, thread_name_prefix="depth-reader") if workers > 1 and stop > 1 else None
    try:
        pending = reader.submit(inputs.read_depth, 0) if reader and stop else None
        for n in tqdm(range(stop), desc=inputs.key, unit="frame", disable=not progress, leave=False):
            if reader is not None:
                depth = pending.result()
                if n + 1 < stop:
                    pending = reader.submit(inputs.read_depth, n + 1)
            else:
                depth = inputs.read_depth(n)
            yield extractor.process(depth, inputs.objects_2d[n], inputs.hand_pose[n], inputs.time_ms(n))
    finally:
        if reader is not None:
            reader.shutdown(wait=True, cancel_futures=True)
        if own:
            extractor.close()


def _labels(inputs: RecordingInputs) -> tuple[np.ndarray | None, tuple | None]:
    path = inputs.ground_truth_path
    if not path.is_file():
        return None, None
    right, left = read_labels(path)
    labels = np.stack(
        [
            decode_labels(kf, inputs.num_frames, file=path, hand=hand)
            for hand, kf in zip(vocab.HANDS, (right, left), strict=True)
        ]
    )
    return labels, (tuple(right), tuple(left))


def recording_from_frames(inputs: RecordingInputs, frames: list[FrameResult], *, with_labels: bool = True) -> Recording:
    """Assemble a :class:`Recording` (flat arrays) from per-frame results."""
    ids: dict[str, int] = {}
    counts = np.array([len(f.tracked) for f in frames], dtype=np.int64)
    offsets = np.zeros(len(frames) + 1, dtype=np.int64)
    np.cumsum(counts, out=offsets[1:])

    def cat(name: str, width: int | None, dtype) -> np.ndarray:
        parts = [getattr(f.tracked, name) for f in frames]
        shape = (0,) if width is None else (0, width)
        return np.concatenate(parts).astype(dtype) if parts else np.zeros(shape, dtype=dtype)

    instance_ids = np.array(
        [ids.setdefault(name, len(ids)) for f in frames for name in f.tracked.names], dtype=np.int32
    )
    relations = [f.relations.reshape(-1) for f in frames]
    labels, keyframes = _labels(inputs) if with_labels else (None, None)
    return Recording(
        key=inputs.key,
        fps=inputs.fps,
        frame_offsets=offsets,
        class_ids=cat("class_ids", None, np.int8),
        instance_ids=instance_ids,
        instance_names=tuple(ids),
        boxes=cat("boxes", 6, np.float64),
        past_boxes=cat("past_boxes", 6, np.float64),
        certainties=cat("certainties", None, np.float64),
        detector_class=cat("detector_class", None, np.int16),
        colours=cat("colours", 3, np.uint8),
        relations=np.concatenate(relations).astype(np.uint16) if relations else np.zeros(0, dtype=np.uint16),
        labels=labels,
        label_keyframes=keyframes,
        metadata=dict(inputs.metadata),
    )


def extract_recording(
    path: str | os.PathLike | RecordingInputs,
    key: str | None = None,
    *,
    cam_norm: str | os.PathLike | Mapping | None = None,
    mode: str = "kit",
    progress: bool = True,
    with_labels: bool = True,
    workers: int = 1,
) -> Recording:
    """Stages 2–3 over every frame of a recording; returns its tracked instances and relations as a Recording.

    ``path`` is a recording folder (``ROOT/bimacs_rgbd_data/<key>``), a dataset root with ``key``, or already
    checked :class:`RecordingInputs` (layout and checks: :mod:`~bimanual_bench.perception.inputs`). ``cam_norm``
    is the cam-norm file (default: the root's). ``mode`` is the relation mode, ``kit`` or ``corrected``. The
    ground truth, when the root has it, is carried over as the recording's labels (``with_labels``), and the
    ``metadata.csv`` values as its metadata. ``workers`` > 1 spreads each frame's patches over that many threads
    (see :func:`iter_frames`). Bad input raises :class:`~bimanual_bench.errors.KitFormatError` naming the file.
    """
    if mode not in MODES:
        raise ValueError(f"unknown relation mode {mode!r}; expected one of {list(MODES)}")
    inputs = path if isinstance(path, RecordingInputs) else open_recording(path, key, cam_norm=cam_norm)
    frames = list(iter_frames(inputs, mode=mode, progress=progress, workers=workers))
    return recording_from_frames(inputs, frames, with_labels=with_labels)
