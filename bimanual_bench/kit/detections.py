"""The image-space outputs of the feature pipeline: ``2d_objects``, ``body_pose`` and ``hand_pose``.

``2d_objects/frame_<n>.json`` — the object detector's list of detections, boxes as image fractions (x, y = centre)::

    {"bounding_box": {"h": 0.2283, "w": 0.0769, "x": 0.7089, "y": 0.6918},
     "candidates": [{"certainty": 0.9995, "class_index": 11, "class_name": "cereals", "colour": [0, 255, 111]}],
     "class_count": 16, "object_name": ""}

Candidates' ``class_name`` is mapped **by name** to the dataset object id (:data:`bimanual_bench.vocab.OBJECT_ID`).

``body_pose/frame_<n>.json`` — a list of persons, each mapping an OpenPose BODY_25 joint name to
``{"confidence", "dominantColor": [r, g, b], "label", "x", "y"}`` in **pixels** (confidence 0 = not found).
``hand_pose/frame_<n>.json`` — the same shape with joints ``LHand_0..20``, ``RHand_0..20`` in **image fractions**.

Each frame becomes a small set of arrays (:class:`Objects2DFrame`, :class:`PoseFrame`); a recording's frames are a
list of them. Writers produce the dataset's layout (``indent=4, sort_keys=True``) for the simulator.
"""

from __future__ import annotations

import math
import os
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .. import vocab
from .jsonfiles import (
    KIND_BAD_VALUE,
    KIND_MISSING_FIELD,
    KIND_MISSING_FILE,
    KIND_UNKNOWN_CLASS,
    KIND_WRONG_TYPE,
    kit_error,
    load_json,
    write_frame_json,
)
from .paths import derived_frame_path, list_frames

BODY_25_JOINTS: tuple[str, ...] = (
    "Nose",
    "Neck",
    "RShoulder",
    "RElbow",
    "RWrist",
    "LShoulder",
    "LElbow",
    "LWrist",
    "MidHip",
    "RHip",
    "RKnee",
    "RAnkle",
    "LHip",
    "LKnee",
    "LAnkle",
    "REye",
    "LEye",
    "REar",
    "LEar",
    "LBigToe",
    "LSmallToe",
    "LHeel",
    "RBigToe",
    "RSmallToe",
    "RHeel",
)
"""OpenPose BODY_25 joint names in OpenPose's keypoint order (the joint axis of body-pose arrays)."""

HAND_JOINTS: tuple[str, ...] = tuple(f"LHand_{i}" for i in range(21)) + tuple(f"RHand_{i}" for i in range(21))
"""The 42 hand-pose keys: left hand 0..20, then right hand 0..20 (the joint axis of hand-pose arrays)."""

BOX_2D_FIELDS: tuple[str, ...] = ("x", "y", "w", "h")
"""2D box columns in array order: centre x, centre y, width, height (image fractions)."""

KEYPOINT_FIELDS: tuple[str, ...] = ("confidence", "dominantColor", "label", "x", "y")


def _is_number(v: Any) -> bool:
    """A JSON number a float holds (an integer of 401 digits overflowed ``float``; NaN and inf are floats)."""
    if isinstance(v, float):
        return True
    return isinstance(v, int) and not isinstance(v, bool) and -sys.float_info.max <= v <= sys.float_info.max


def _is_colour(c: Any) -> bool:
    return type(c) is list and len(c) == 3 and all(type(v) is int and 0 <= v <= 255 for v in c)


def _need(obj: dict, name: str, where: str, field: str, file: Any, frame: int | None) -> Any:
    try:
        return obj[name]
    except KeyError:
        raise kit_error(KIND_MISSING_FIELD, f"{where}: missing {name!r}", file=file, frame=frame, field=field) from None


def _number(v: Any, where: str, field: str, file: Any, frame: int | None) -> float:
    if not _is_number(v):
        raise kit_error(KIND_WRONG_TYPE, f"{where}: expected a number, got {v!r}", file=file, frame=frame, field=field)
    return float(v)


# --- 2d_objects ------------------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class Objects2DFrame:
    """One frame's ``2d_objects`` list: ``n`` detections with ``c`` candidate classes in all.

    The candidates of detection ``i`` are rows ``candidate_offsets[i]:candidate_offsets[i + 1]``.
    """

    boxes: np.ndarray  # float64 [n, 4] (x, y, w, h), image fractions, (x, y) = centre
    class_count: np.ndarray  # int32 [n]
    object_names: tuple[str, ...]  # [n]
    candidate_offsets: np.ndarray  # int64 [n + 1]
    candidate_class_ids: np.ndarray  # int8 [c], dataset object ids (by class_name)
    candidate_certainties: np.ndarray  # float64 [c]
    candidate_detector_class: np.ndarray  # int16 [c], the file's class_index
    candidate_colours: np.ndarray  # uint8 [c, 3]

    def __len__(self) -> int:
        return len(self.object_names)

    def candidates(self, i: int) -> slice:
        """Rows of detection ``i``'s candidates."""
        return slice(int(self.candidate_offsets[i]), int(self.candidate_offsets[i + 1]))

    def equals(self, other: Objects2DFrame) -> bool:
        return (
            self.object_names == other.object_names
            and np.array_equal(self.boxes, other.boxes, equal_nan=True)
            and np.array_equal(self.class_count, other.class_count)
            and np.array_equal(self.candidate_offsets, other.candidate_offsets)
            and np.array_equal(self.candidate_class_ids, other.candidate_class_ids)
            and np.array_equal(self.candidate_certainties, other.candidate_certainties, equal_nan=True)
            and np.array_equal(self.candidate_detector_class, other.candidate_detector_class)
            and np.array_equal(self.candidate_colours, other.candidate_colours)
        )


def parse_objects_2d_frame(
    data: Any, *, file: str | os.PathLike | None = None, frame: int | None = None
) -> Objects2DFrame:
    """One parsed ``2d_objects`` list as an :class:`Objects2DFrame`; bad input raises :class:`KitFormatError`."""
    if not isinstance(data, list):
        raise kit_error(
            KIND_WRONG_TYPE, f"expected a list of detections, got {type(data).__name__}", file=file, frame=frame
        )
    boxes: list[float] = []
    class_count: list[int] = []
    names: list[str] = []
    offsets = [0]
    c_ids: list[int] = []
    c_cert: list[float] = []
    c_index: list[int] = []
    c_col: list[int] = []
    for k, det in enumerate(data):
        where = f"detection {k}"
        if not isinstance(det, dict):
            raise kit_error(KIND_WRONG_TYPE, f"{where}: expected an object", file=file, frame=frame)
        box = _need(det, "bounding_box", where, "bounding_box", file, frame)
        if not isinstance(box, dict):
            raise kit_error(
                KIND_WRONG_TYPE, f"{where}: expected {{h, w, x, y}}", file=file, frame=frame, field="bounding_box"
            )
        for name in BOX_2D_FIELDS:
            field = f"bounding_box.{name}"
            boxes.append(_number(_need(box, name, where, field, file, frame), where, field, file, frame))
        count = _need(det, "class_count", where, "class_count", file, frame)
        if type(count) is not int:
            raise kit_error(
                KIND_WRONG_TYPE,
                f"{where}: expected an integer, got {count!r}",
                file=file,
                frame=frame,
                field="class_count",
            )
        name = _need(det, "object_name", where, "object_name", file, frame)
        if type(name) is not str:
            raise kit_error(
                KIND_WRONG_TYPE,
                f"{where}: expected a string, got {name!r}",
                file=file,
                frame=frame,
                field="object_name",
            )
        cands = _need(det, "candidates", where, "candidates", file, frame)
        if not isinstance(cands, list):
            raise kit_error(KIND_WRONG_TYPE, f"{where}: expected a list", file=file, frame=frame, field="candidates")
        for m, cand in enumerate(cands):
            cw = f"{where}, candidate {m}"
            if not isinstance(cand, dict):
                raise kit_error(
                    KIND_WRONG_TYPE, f"{cw}: expected an object", file=file, frame=frame, field="candidates"
                )
            cn = _need(cand, "class_name", cw, "candidates.class_name", file, frame)
            cid = vocab.OBJECT_ID.get(cn) if isinstance(cn, str) else None
            if cid is None:
                raise kit_error(
                    KIND_UNKNOWN_CLASS if isinstance(cn, str) else KIND_WRONG_TYPE,
                    f"{cw}: unknown class_name {cn!r}; expected one of {list(vocab.OBJECTS)}",
                    file=file,
                    frame=frame,
                    field="candidates.class_name",
                )
            cert = _number(
                _need(cand, "certainty", cw, "candidates.certainty", file, frame),
                cw,
                "candidates.certainty",
                file,
                frame,
            )
            ci = _need(cand, "class_index", cw, "candidates.class_index", file, frame)
            if type(ci) is not int or not -(2**15) <= ci < 2**15:
                raise kit_error(
                    KIND_WRONG_TYPE,
                    f"{cw}: expected an integer class_index, got {ci!r}",
                    file=file,
                    frame=frame,
                    field="candidates.class_index",
                )
            col = _need(cand, "colour", cw, "candidates.colour", file, frame)
            if not _is_colour(col):
                raise kit_error(
                    KIND_WRONG_TYPE,
                    f"{cw}: expected [r, g, b] with integers 0..255, got {col!r}",
                    file=file,
                    frame=frame,
                    field="candidates.colour",
                )
            c_ids.append(cid)
            c_cert.append(cert)
            c_index.append(ci)
            c_col.extend(col)
        class_count.append(count)
        names.append(name)
        offsets.append(len(c_ids))
    return Objects2DFrame(
        boxes=np.array(boxes, dtype=np.float64).reshape(-1, 4),
        class_count=np.array(class_count, dtype=np.int32),
        object_names=tuple(names),
        candidate_offsets=np.array(offsets, dtype=np.int64),
        candidate_class_ids=np.array(c_ids, dtype=np.int8),
        candidate_certainties=np.array(c_cert, dtype=np.float64),
        candidate_detector_class=np.array(c_index, dtype=np.int16),
        candidate_colours=np.array(c_col, dtype=np.uint8).reshape(-1, 3),
    )


def objects_2d_frame_to_json(frame: Objects2DFrame) -> list[dict]:
    """The ``2d_objects`` list of an :class:`Objects2DFrame`."""
    ids = frame.candidate_class_ids.tolist()
    cert = frame.candidate_certainties.tolist()
    index = frame.candidate_detector_class.tolist()
    cols = frame.candidate_colours.tolist()
    offsets = frame.candidate_offsets.tolist()
    out = []
    for i, (box, count, name) in enumerate(
        zip(frame.boxes.tolist(), frame.class_count.tolist(), frame.object_names, strict=True)
    ):
        out.append(
            {
                "bounding_box": dict(zip(BOX_2D_FIELDS, box)),
                "candidates": [
                    {
                        "certainty": cert[m],
                        "class_index": index[m],
                        "class_name": vocab.OBJECTS[ids[m]],
                        "colour": cols[m],
                    }
                    for m in range(offsets[i], offsets[i + 1])
                ],
                "class_count": count,
                "object_name": name,
            }
        )
    return out


# --- body_pose and hand_pose -----------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class PoseFrame:
    """One frame's ``body_pose`` or ``hand_pose`` list: ``P`` persons × ``J`` joints.

    ``present[p, j]`` says whether person ``p``'s object holds joint ``j`` at all; absent joints have NaN points,
    colour 0 and label ``None`` (and are not written back).
    """

    joint_names: tuple[str, ...]  # [J], BODY_25_JOINTS or HAND_JOINTS
    points: np.ndarray  # float64 [P, J, 3] (x, y, confidence)
    colours: np.ndarray  # uint8 [P, J, 3], the keypoint's dominantColor
    labels: tuple[tuple[Any, ...], ...]  # [P][J], the keypoint's "label" value as written
    present: np.ndarray  # bool [P, J]

    def __len__(self) -> int:
        return len(self.points)

    def equals(self, other: PoseFrame) -> bool:
        return (
            self.joint_names == other.joint_names
            and self.labels == other.labels
            and np.array_equal(self.points, other.points, equal_nan=True)
            and np.array_equal(self.colours, other.colours)
            and np.array_equal(self.present, other.present)
        )


def parse_pose_frame(
    data: Any,
    joint_names: Sequence[str],
    *,
    file: str | os.PathLike | None = None,
    frame: int | None = None,
) -> PoseFrame:
    """One parsed pose list (persons mapping joint names to keypoints) as a :class:`PoseFrame`."""
    joint_names = tuple(joint_names)
    index = {name: j for j, name in enumerate(joint_names)}
    if not isinstance(data, list):
        raise kit_error(
            KIND_WRONG_TYPE, f"expected a list of persons, got {type(data).__name__}", file=file, frame=frame
        )
    num_j = len(joint_names)
    pts = [math.nan] * (len(data) * num_j * 3)
    cols = [0] * (len(data) * num_j * 3)
    present = [False] * (len(data) * num_j)
    labels: list[tuple] = []
    for p, person in enumerate(data):
        if not isinstance(person, dict):
            raise kit_error(
                KIND_WRONG_TYPE,
                f"person {p}: expected an object mapping joint names to keypoints",
                file=file,
                frame=frame,
            )
        person_labels: list[Any] = [None] * num_j
        for name, kp in person.items():
            where = f"person {p}, joint {name!r}"
            j = index.get(name)
            if j is None:
                raise kit_error(
                    KIND_BAD_VALUE,
                    f"person {p}: unknown joint name {name!r}; expected one of {list(joint_names)}",
                    file=file,
                    frame=frame,
                    field=name,
                )
            if not isinstance(kp, dict):
                raise kit_error(KIND_WRONG_TYPE, f"{where}: expected an object", file=file, frame=frame, field=name)
            x = _number(_need(kp, "x", where, f"{name}.x", file, frame), where, f"{name}.x", file, frame)
            y = _number(_need(kp, "y", where, f"{name}.y", file, frame), where, f"{name}.y", file, frame)
            conf = _number(
                _need(kp, "confidence", where, f"{name}.confidence", file, frame),
                where,
                f"{name}.confidence",
                file,
                frame,
            )
            col = _need(kp, "dominantColor", where, f"{name}.dominantColor", file, frame)
            if not _is_colour(col):
                raise kit_error(
                    KIND_WRONG_TYPE,
                    f"{where}: expected [r, g, b] with integers 0..255, got {col!r}",
                    file=file,
                    frame=frame,
                    field=f"{name}.dominantColor",
                )
            label = _need(kp, "label", where, f"{name}.label", file, frame)
            if isinstance(label, (bool, list, dict)):
                raise kit_error(
                    KIND_WRONG_TYPE,
                    f"{where}: expected a string or number label, got {label!r}",
                    file=file,
                    frame=frame,
                    field=f"{name}.label",
                )
            base = (p * num_j + j) * 3
            pts[base : base + 3] = (x, y, conf)
            cols[base : base + 3] = col
            present[p * num_j + j] = True
            person_labels[j] = label
        labels.append(tuple(person_labels))
    shape = (len(data), num_j)
    return PoseFrame(
        joint_names=joint_names,
        points=np.array(pts, dtype=np.float64).reshape(*shape, 3),
        colours=np.array(cols, dtype=np.uint8).reshape(*shape, 3),
        labels=tuple(labels),
        present=np.array(present, dtype=bool).reshape(shape),
    )


def parse_body_pose_frame(data: Any, *, file: str | os.PathLike | None = None, frame: int | None = None) -> PoseFrame:
    """A parsed ``body_pose`` list (BODY_25 joints, pixels)."""
    return parse_pose_frame(data, BODY_25_JOINTS, file=file, frame=frame)


def parse_hand_pose_frame(data: Any, *, file: str | os.PathLike | None = None, frame: int | None = None) -> PoseFrame:
    """A parsed ``hand_pose`` list (``LHand_0..20``, ``RHand_0..20``, image fractions)."""
    return parse_pose_frame(data, HAND_JOINTS, file=file, frame=frame)


def pose_frame_to_json(frame: PoseFrame) -> list[dict]:
    """The pose list of a :class:`PoseFrame` (present joints only)."""
    pts = frame.points.tolist()
    cols = frame.colours.tolist()
    present = frame.present.tolist()
    out = []
    for p in range(len(pts)):
        person = {}
        for j, name in enumerate(frame.joint_names):
            if present[p][j]:
                x, y, conf = pts[p][j]
                person[name] = {
                    "confidence": conf,
                    "dominantColor": cols[p][j],
                    "label": frame.labels[p][j],
                    "x": x,
                    "y": y,
                }
        out.append(person)
    return out


# --- files -----------------------------------------------------------------------------------------------------

_PARSERS: dict[str, Callable[..., Any]] = {
    "2d_objects": parse_objects_2d_frame,
    "body_pose": parse_body_pose_frame,
    "hand_pose": parse_hand_pose_frame,
}
_WRITERS: dict[str, Callable[[Any], list]] = {
    "2d_objects": objects_2d_frame_to_json,
    "body_pose": pose_frame_to_json,
    "hand_pose": pose_frame_to_json,
}


def _read_frame(root: str | os.PathLike, key: str, modality: str, n: int) -> Any:
    path = derived_frame_path(root, key, modality, n)
    return _PARSERS[modality](load_json(path, frame=n, what=f"{modality} frame file"), file=path, frame=n)


def _read_all(root: str | os.PathLike, key: str, modality: str, num_frames: int | None) -> list:
    frames = list_frames(root, key, modality)
    present = set(frames)
    count = len(frames) if num_frames is None else num_frames
    for n in range(count):
        if n not in present:
            raise kit_error(
                KIND_MISSING_FILE,
                f"missing {modality} frame file; expected frames 0..{count - 1}",
                file=derived_frame_path(root, key, modality, n),
                frame=n,
            )
    extra = [n for n in frames if n >= count]
    if extra:
        raise kit_error(
            KIND_BAD_VALUE,
            f"frame file beyond the recording's {count} frames",
            file=derived_frame_path(root, key, modality, extra[0]),
            frame=extra[0],
        )
    return [_read_frame(root, key, modality, n) for n in range(count)]


_JOINTS = {"body_pose": BODY_25_JOINTS, "hand_pose": HAND_JOINTS}


def _write_frame(root: str | os.PathLike, key: str, modality: str, n: int, frame: Any) -> Path:
    joints = _JOINTS.get(modality)
    if joints is not None and frame.joint_names != joints:
        raise ValueError(f"{modality} frames need the joints {list(joints)}, got {list(frame.joint_names)}")
    return write_frame_json(derived_frame_path(root, key, modality, n), _WRITERS[modality](frame))


def _write_all(root: str | os.PathLike, key: str, modality: str, frames: Sequence) -> list[Path]:
    return [_write_frame(root, key, modality, n, f) for n, f in enumerate(frames)]


def read_objects_2d_frame(root: str | os.PathLike, key: str, n: int) -> Objects2DFrame:
    """Read ``bimacs_derived_data/<key>/2d_objects/frame_<n>.json``."""
    return _read_frame(root, key, "2d_objects", n)


def read_body_pose_frame(root: str | os.PathLike, key: str, n: int) -> PoseFrame:
    """Read ``bimacs_derived_data/<key>/body_pose/frame_<n>.json``."""
    return _read_frame(root, key, "body_pose", n)


def read_hand_pose_frame(root: str | os.PathLike, key: str, n: int) -> PoseFrame:
    """Read ``bimacs_derived_data/<key>/hand_pose/frame_<n>.json``."""
    return _read_frame(root, key, "hand_pose", n)


def read_objects_2d(root: str | os.PathLike, key: str, *, num_frames: int | None = None) -> list[Objects2DFrame]:
    """Every ``2d_objects`` frame of a recording (files must run 0..n−1; ``num_frames`` checks n)."""
    return _read_all(root, key, "2d_objects", num_frames)


def read_body_pose(root: str | os.PathLike, key: str, *, num_frames: int | None = None) -> list[PoseFrame]:
    """Every ``body_pose`` frame of a recording (files must run 0..n−1; ``num_frames`` checks n)."""
    return _read_all(root, key, "body_pose", num_frames)


def read_hand_pose(root: str | os.PathLike, key: str, *, num_frames: int | None = None) -> list[PoseFrame]:
    """Every ``hand_pose`` frame of a recording (files must run 0..n−1; ``num_frames`` checks n)."""
    return _read_all(root, key, "hand_pose", num_frames)


def write_objects_2d_frame(root: str | os.PathLike, key: str, n: int, frame: Objects2DFrame) -> Path:
    """Write ``2d_objects/frame_<n>.json`` in the dataset's layout."""
    return _write_frame(root, key, "2d_objects", n, frame)


def write_body_pose_frame(root: str | os.PathLike, key: str, n: int, frame: PoseFrame) -> Path:
    """Write ``body_pose/frame_<n>.json`` in the dataset's layout."""
    return _write_frame(root, key, "body_pose", n, frame)


def write_hand_pose_frame(root: str | os.PathLike, key: str, n: int, frame: PoseFrame) -> Path:
    """Write ``hand_pose/frame_<n>.json`` in the dataset's layout."""
    return _write_frame(root, key, "hand_pose", n, frame)


def write_objects_2d(root: str | os.PathLike, key: str, frames: Sequence[Objects2DFrame]) -> list[Path]:
    """Write a recording's ``2d_objects`` frames 0..len−1."""
    return _write_all(root, key, "2d_objects", frames)


def write_body_pose(root: str | os.PathLike, key: str, frames: Sequence[PoseFrame]) -> list[Path]:
    """Write a recording's ``body_pose`` frames 0..len−1."""
    return _write_all(root, key, "body_pose", frames)


def write_hand_pose(root: str | os.PathLike, key: str, frames: Sequence[PoseFrame]) -> list[Path]:
    """Write a recording's ``hand_pose`` frames 0..len−1."""
    return _write_all(root, key, "hand_pose", frames)
