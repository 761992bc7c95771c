"""One KIT recording on disk ⇄ one :class:`~bimanual_bench.recording.Recording` in memory.

:func:`read_recording` reads a recording's ``3d_objects`` and ``spatial_relations`` frames, its ground truth and its
``metadata.csv``; :func:`write_recording` writes the same files back in the dataset's layout, so that
read → write → read is lossless and write → read → write gives byte-identical files.

Frame count and frame rate:

- the frame count is ``frameCount`` of ``bimacs_rgbd_data/<key>/rgb/metadata.csv`` when that file exists, else the
  number of ``3d_objects`` files, which must then run contiguously ``0..n−1`` (a gap is an error naming the first
  missing file, even when skipping bad frames, since the count would be a guess). Both modalities must cover exactly
  those frames; a frame file beyond the count is always an error.
- the frame rate is ``fps`` of ``metadata.csv``, else the ``fps`` argument, else an error asking for it (83
  recordings, inferred to be subject 1's, are at 15 fps; only ``metadata.csv`` says which).

With ``skip_bad_frames=True`` a frame whose ``3d_objects`` or ``spatial_relations`` file is missing or bad becomes
an empty frame (no instances) and is listed in :attr:`Recording.skipped`; :func:`summarize_skipped` counts them by
kind. Ground-truth and metadata errors are never skipped.
"""

from __future__ import annotations

import os
from collections import Counter
from collections.abc import Iterable
from pathlib import Path

import numpy as np
from tqdm import tqdm

from .. import vocab
from ..errors import KitFormatError
from ..recording import Recording, SkippedFrame
from ..relation_bits import relations_from_json, relations_to_json
from .jsonfiles import (
    KIND_BAD_VALUE,
    KIND_MISSING_FIELD,
    KIND_MISSING_FILE,
    KIND_WRONG_TYPE,
    error_kind,
    kit_error,
    load_json,
    write_frame_json,
)
from .labels import decode_labels, encode_labels, read_labels, validate_keyframes, write_labels
from .metadata import read_metadata, write_metadata
from .objects import ObjectColumns, ObjectsFrame, objects_to_json, parse_objects_into
from .paths import check_key, derived_dir, frame_file_name, ground_truth_path, list_frames, metadata_path

_FRAME_MODALITIES = ("3d_objects", "spatial_relations")


def _metadata_uint(metadata: dict, name: str, file: Path, *, positive: bool = False) -> int | None:
    value = metadata.get(name)
    if value is None:
        return None
    if not isinstance(value, int) or (positive and value <= 0):
        raise kit_error(
            KIND_WRONG_TYPE,
            f"expected {'a positive' if positive else 'an'} unsigned int, got {value!r}",
            file=file,
            field=name,
        )
    return value


def _frame_rate(metadata: dict, meta_file: Path, fps: float | None, key: str) -> float:
    from_file = _metadata_uint(metadata, "fps", meta_file, positive=True)
    if from_file is not None:
        return float(from_file)
    if fps is not None:
        if isinstance(fps, bool) or not isinstance(fps, (int, float)) or not fps > 0:
            raise ValueError(f"fps must be a positive number, got {fps!r}")
        return float(fps)
    where = "has no 'fps' row" if metadata else "is missing"
    raise kit_error(
        KIND_MISSING_FILE if not metadata else KIND_MISSING_FIELD,
        f"the frame rate of {key} is unknown: its metadata.csv {where}; pass fps= (--fps on the command "
        "line): 30 for most recordings, 15 for the 83 recordings captured at 15 fps",
        file=meta_file,
        field=None if not metadata else "fps",
    )


def _frame_count(root: Path, key: str, metadata: dict, meta_file: Path) -> tuple[int, dict[str, list[int]]]:
    listed = {m: list_frames(root, key, m) for m in _FRAME_MODALITIES}
    count = _metadata_uint(metadata, "frameCount", meta_file)
    if count is None:
        frames = listed["3d_objects"]
        count = len(frames)
        if frames != list(range(count)):
            have = set(frames)
            missing = next(n for n in range(count) if n not in have)
            raise kit_error(
                KIND_MISSING_FILE,
                f"missing 3d_objects frame file: without metadata.csv the frame count is the number of 3d_objects "
                f"files, which must be frames 0..n-1 (found {count} files up to frame_{frames[-1]}.json)",
                file=derived_dir(root, key, "3d_objects") / frame_file_name(missing),
                frame=missing,
            )
        source = f"the {count} 3d_objects files"
    else:
        source = f"frameCount {count} of {meta_file}"
    for modality, frames in listed.items():
        if frames and frames[-1] >= count:
            raise kit_error(
                KIND_BAD_VALUE,
                f"frame file beyond the recording's {count} frames (from {source})",
                file=derived_dir(root, key, modality) / frame_file_name(frames[-1]),
                frame=frames[-1],
            )
    return count, listed


def read_recording(
    root: str | os.PathLike,
    key: str,
    *,
    fps: float | None = None,
    skip_bad_frames: bool = False,
    progress: bool = False,
) -> Recording:
    """Read one recording (``subject_<s>/<task>/take_<k>``) from a dataset root as a :class:`Recording`.

    Parameters
    ----------
    root
        The dataset root holding ``bimacs_derived_data/`` (and optionally ``bimacs_rgbd_data_ground_truth/`` and
        ``bimacs_rgbd_data/``).
    key
        The recording key.
    fps
        Frame rate to use when the recording has no ``metadata.csv`` (the file's ``fps`` always wins).
    skip_bad_frames
        Turn frames with missing or bad files into empty frames listed in ``Recording.skipped`` instead of raising.
    progress
        Show a progress bar over frames.

    Returns
    -------
    Recording
        Instances, relations, labels (``None`` without a ground-truth file; raw key frames in
        ``label_keyframes``) and the ``metadata.csv`` values.

    Raises
    ------
    KitFormatError
        Naming the file, frame and field of the first problem found.
    """
    check_key(key)
    root = Path(root)
    meta_file = metadata_path(root, key, "rgb")
    metadata = read_metadata(meta_file) if meta_file.is_file() else {}
    rate = _frame_rate(metadata, meta_file, fps, key)
    num_frames, _ = _frame_count(root, key, metadata, meta_file)

    obj_dir = os.fspath(derived_dir(root, key, "3d_objects"))
    rel_dir = os.fspath(derived_dir(root, key, "spatial_relations"))
    columns = ObjectColumns()
    counts = np.zeros(num_frames, dtype=np.int64)
    relation_chunks: list[np.ndarray] = []
    skipped: list[SkippedFrame] = []
    for t in tqdm(range(num_frames), desc=key, unit="frame", disable=not progress, leave=False):
        name = f"frame_{t}.json"
        obj_file = os.path.join(obj_dir, name)
        rel_file = os.path.join(rel_dir, name)
        current = obj_file
        before = len(columns)
        try:
            n = parse_objects_into(
                load_json(obj_file, frame=t, what="3d_objects frame file"), columns, file=obj_file, frame=t
            )
            current = rel_file
            bits = relations_from_json(
                load_json(rel_file, frame=t, what="spatial_relations frame file"), n, file=rel_file, frame=t
            )
        except KitFormatError as exc:
            if not skip_bad_frames:
                raise
            columns.truncate(before)
            skipped.append(SkippedFrame(frame=t, file=exc.file or current, reason=f"{error_kind(exc)}: {exc.reason}"))
            continue
        counts[t] = n
        if n:
            relation_chunks.append(bits.reshape(-1))

    ids: dict[str, int] = {}
    instance_ids = np.fromiter(
        (ids.setdefault(name, len(ids)) for name in columns.instance_names),
        dtype=np.int32,
        count=len(columns.instance_names),
    )
    frame_offsets = np.zeros(num_frames + 1, dtype=np.int64)
    np.cumsum(counts, out=frame_offsets[1:])
    relations = np.concatenate(relation_chunks) if relation_chunks else np.zeros(0, dtype=np.uint16)

    labels = None
    label_keyframes = None
    gt_file = ground_truth_path(root, key)
    if gt_file.is_file():
        right, left = read_labels(gt_file)
        labels = np.stack(
            [
                decode_labels(kf, num_frames, file=gt_file, hand=hand)
                for hand, kf in zip(vocab.HANDS, (right, left), strict=True)
            ]
        )
        label_keyframes = (tuple(right), tuple(left))

    return Recording(
        key=key,
        fps=rate,
        frame_offsets=frame_offsets,
        instance_ids=instance_ids,
        instance_names=tuple(ids),
        relations=relations.astype(np.uint16, copy=False),
        labels=labels,
        label_keyframes=label_keyframes,
        metadata=metadata,
        skipped=tuple(skipped),
        **columns.arrays(),
    )


def objects_frame(recording: Recording, t: int) -> ObjectsFrame:
    """Frame ``t`` of a recording as an :class:`~bimanual_bench.kit.objects.ObjectsFrame`."""
    s = recording.frame_slice(t)
    return ObjectsFrame(
        class_ids=recording.class_ids[s],
        instance_names=tuple(recording.instance_names[i] for i in recording.instance_ids[s].tolist()),
        boxes=recording.boxes[s],
        past_boxes=recording.past_boxes[s],
        certainties=recording.certainties[s],
        detector_class=recording.detector_class[s],
        colours=recording.colours[s],
    )


def _check_writable(recording: Recording) -> None:
    t = recording.num_frames
    md = recording.metadata
    if "frameCount" in md and md["frameCount"] != t:
        raise ValueError(f"{recording.key}: metadata frameCount {md['frameCount']} != the recording's {t} frames")
    if "fps" in md and md["fps"] != recording.fps:
        raise ValueError(f"{recording.key}: metadata fps {md['fps']} != the recording's fps {recording.fps}")
    if len(recording.class_ids) and (recording.class_ids.min() < 0 or recording.class_ids.max() >= len(vocab.OBJECTS)):
        raise ValueError(f"{recording.key}: class_ids outside 0..{len(vocab.OBJECTS) - 1}")
    if recording.label_keyframes is not None:
        for hand, kf in zip(vocab.HANDS, recording.label_keyframes, strict=True):
            validate_keyframes(kf, num_frames=t, file=recording.key, hand=hand)


def write_recording(root: str | os.PathLike, recording: Recording) -> list[Path]:
    """Write a recording's ``3d_objects``, ``spatial_relations``, ground truth and ``metadata.csv`` under ``root``.

    Ground truth is written from ``label_keyframes`` when present (they keep same-id segment boundaries), else from
    ``labels`` via :func:`~bimanual_bench.kit.labels.encode_labels`, and not at all when the recording has neither.
    ``metadata.csv`` is written to both ``rgb/`` and ``depth/`` when ``recording.metadata`` is non-empty. Folders are
    created; a folder that already holds frame files beyond the recording's frames is refused (``ValueError``),
    since reading it back would fail. Returns the paths written.
    """
    check_key(recording.key)
    root = Path(root)
    key = recording.key
    _check_writable(recording)
    num_frames = recording.num_frames
    for modality in _FRAME_MODALITIES:
        folder = derived_dir(root, key, modality)
        if folder.is_dir():
            stale = [n for n in list_frames(root, key, modality) if n >= num_frames]
            if stale:
                raise ValueError(
                    f"{folder} already holds frame_{stale[-1]}.json, beyond the recording's {num_frames} frames; "
                    "write into an empty folder"
                )

    obj_dir = derived_dir(root, key, "3d_objects")
    rel_dir = derived_dir(root, key, "spatial_relations")
    names = recording.instance_names
    written: list[Path] = []
    for t in range(num_frames):
        s = recording.frame_slice(t)
        objects = objects_to_json(
            recording.class_ids[s],
            [names[i] for i in recording.instance_ids[s].tolist()],
            recording.boxes[s],
            recording.past_boxes[s],
            recording.certainties[s],
            recording.detector_class[s],
            recording.colours[s],
        )
        written.append(write_frame_json(obj_dir / frame_file_name(t), objects))
        written.append(write_frame_json(rel_dir / frame_file_name(t), relations_to_json(recording.frame_relations(t))))

    if recording.label_keyframes is not None:
        right, left = recording.label_keyframes
        written.append(write_labels(ground_truth_path(root, key), list(right), list(left)))
    elif recording.labels is not None:
        right, left = (encode_labels(recording.labels[h]) for h in range(2))
        written.append(write_labels(ground_truth_path(root, key), right, left))

    if recording.metadata:
        for stream in ("rgb", "depth"):
            written.append(write_metadata(metadata_path(root, key, stream), recording.metadata))
    return written


def summarize_skipped(skipped: Iterable[SkippedFrame]) -> str:
    """One line counting skipped frames by kind: ``"skipped 3 frames: 2 malformed JSON, 1 unknown class_name"``."""
    skipped = list(skipped)
    n = len(skipped)
    head = f"skipped {n} frame{'' if n == 1 else 's'}"
    if not n:
        return head
    kinds = Counter(s.reason.split(": ", 1)[0] for s in skipped)
    parts = [f"{c} {k}" for k, c in sorted(kinds.items(), key=lambda kc: (-kc[1], kc[0]))]
    return f"{head}: {', '.join(parts)}"
