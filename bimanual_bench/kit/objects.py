"""The tracked 3D instances of one frame (``3d_objects``) and their relations (``spatial_relations``).

A ``3d_objects/frame_<n>.json`` file is a list of instances, hands included::

    {"bounding_box": {"x0": ..., "x1": ..., "y0": ..., "y1": ..., "z0": ..., "z1": ...},
     "certainty": 0.9998, "class_index": 10, "class_name": "banana", "colour": [0, 255, 31],
     "instance_name": "banana_2", "past_bounding_box": {...}}

Boxes are axis-aligned, in mm; they may be NaN (written ``NaN``; a ``null`` coordinate is read as NaN too, since
C++ JSON writers spell NaN that way). ``class_name`` is mapped to the dataset object id **by name**
(:data:`bimanual_bench.vocab.OBJECT_ID`); the file's ``class_index`` is kept only to write the file back faithfully.

``spatial_relations/frame_<n>.json`` lists ``{"object_index", "relation_name", "subject_index"}`` with indices into
the same frame's ``3d_objects`` list; it is decoded by
:func:`bimanual_bench.relation_bits.relations_from_json` into packed uint16 ``[N, N]`` masks.
"""

from __future__ import annotations

import math
import os
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .. import vocab
from ..relation_bits import relations_from_json, relations_to_json
from .jsonfiles import (
    KIND_BAD_VALUE,
    KIND_MISSING_FIELD,
    KIND_UNKNOWN_CLASS,
    KIND_WRONG_TYPE,
    kit_error,
    load_json,
    write_frame_json,
)
from .paths import derived_frame_path

BOX_FIELDS: tuple[str, ...] = ("x0", "x1", "y0", "y1", "z0", "z1")
"""Box coordinates in array column order (the order of :attr:`Recording.boxes`)."""

INSTANCE_FIELDS: tuple[str, ...] = (
    "bounding_box",
    "certainty",
    "class_index",
    "class_name",
    "colour",
    "instance_name",
    "past_bounding_box",
)
"""The fields of one ``3d_objects`` instance."""

_NAN = math.nan
_WIDTH = {"boxes": 6, "past_boxes": 6, "colours": 3}
_INT16 = (-(2**15), 2**15 - 1)


@dataclass(frozen=True, eq=False)
class ObjectsFrame:
    """One frame's ``3d_objects`` list as arrays (row ``i`` = the list's entry ``i``)."""

    class_ids: np.ndarray  # int8 [n], dataset object ids (by class_name)
    instance_names: tuple[str, ...]  # [n]
    boxes: np.ndarray  # float64 [n, 6] (x0, x1, y0, y1, z0, z1) mm
    past_boxes: np.ndarray  # float64 [n, 6]
    certainties: np.ndarray  # float64 [n]
    detector_class: np.ndarray  # int16 [n], the file's class_index
    colours: np.ndarray  # uint8 [n, 3]

    def __len__(self) -> int:
        return len(self.class_ids)

    def equals(self, other: ObjectsFrame) -> bool:
        """True iff both frames hold identical values (NaN boxes compare equal)."""
        return (
            self.instance_names == other.instance_names
            and np.array_equal(self.class_ids, other.class_ids)
            and np.array_equal(self.boxes, other.boxes, equal_nan=True)
            and np.array_equal(self.past_boxes, other.past_boxes, equal_nan=True)
            and np.array_equal(self.certainties, other.certainties, equal_nan=True)
            and np.array_equal(self.detector_class, other.detector_class)
            and np.array_equal(self.colours, other.colours)
        )


class ObjectColumns:
    """Growing per-instance columns (plain lists), turned into arrays once; shared by frame and recording readers."""

    __slots__ = ("boxes", "certainties", "class_ids", "colours", "detector_class", "instance_names", "past_boxes")

    def __init__(self) -> None:
        self.class_ids: list[int] = []
        self.instance_names: list[str] = []
        self.boxes: list[float] = []  # flat, 6 per instance
        self.past_boxes: list[float] = []
        self.certainties: list[float] = []
        self.detector_class: list[int] = []
        self.colours: list[int] = []  # flat, 3 per instance

    def __len__(self) -> int:
        return len(self.class_ids)

    def extend(self, other: ObjectColumns) -> None:
        for name in self.__slots__:
            getattr(self, name).extend(getattr(other, name))

    def truncate(self, n: int) -> None:
        """Drop every instance after the first ``n``."""
        for name in self.__slots__:
            width = _WIDTH.get(name, 1)
            del getattr(self, name)[n * width :]

    def arrays(self) -> dict[str, np.ndarray]:
        return {
            "class_ids": np.array(self.class_ids, dtype=np.int8),
            "boxes": np.array(self.boxes, dtype=np.float64).reshape(-1, 6),
            "past_boxes": np.array(self.past_boxes, dtype=np.float64).reshape(-1, 6),
            "certainties": np.array(self.certainties, dtype=np.float64),
            "detector_class": np.array(self.detector_class, dtype=np.int16),
            "colours": np.array(self.colours, dtype=np.uint8).reshape(-1, 3),
        }


def _is_number(v: Any) -> bool:
    """A JSON number a float holds (an integer of 401 digits overflowed ``float``; NaN and inf are floats)."""
    if isinstance(v, float):
        return True
    return isinstance(v, int) and not isinstance(v, bool) and -sys.float_info.max <= v <= sys.float_info.max


def _box(obj: dict, field: str, k: int, file: Any, frame: int | None) -> list[float]:
    try:
        b = obj[field]
    except KeyError:
        raise kit_error(
            KIND_MISSING_FIELD, f"instance {k}: missing {field!r}", file=file, frame=frame, field=field
        ) from None
    if not isinstance(b, dict):
        raise kit_error(
            KIND_WRONG_TYPE,
            f"instance {k}: expected an object {{x0, x1, y0, y1, z0, z1}}, got {type(b).__name__}",
            file=file,
            frame=frame,
            field=field,
        )
    try:
        vals = [b["x0"], b["x1"], b["y0"], b["y1"], b["z0"], b["z1"]]
    except KeyError as exc:
        name = exc.args[0]
        raise kit_error(
            KIND_MISSING_FIELD,
            f"instance {k}: box lacks {name!r}; expected {list(BOX_FIELDS)}",
            file=file,
            frame=frame,
            field=f"{field}.{name}",
        ) from None
    for i, v in enumerate(vals):
        if type(v) is float:
            continue
        if v is None:
            vals[i] = _NAN
        elif _is_number(v):
            vals[i] = float(v)
        else:
            raise kit_error(
                KIND_WRONG_TYPE,
                f"instance {k}: expected a number (or NaN), got {v!r}",
                file=file,
                frame=frame,
                field=f"{field}.{BOX_FIELDS[i]}",
            )
    return vals


def parse_objects_into(
    data: Any, columns: ObjectColumns, *, file: str | os.PathLike | None = None, frame: int | None = None
) -> int:
    """Append one frame's parsed ``3d_objects`` list to ``columns``; returns the number of instances.

    Raises :class:`KitFormatError` naming the file, frame and field (missing or mistyped fields, an unknown
    ``class_name`` with the valid spellings). On error ``columns`` is left unchanged.
    """
    if not isinstance(data, list):
        raise kit_error(
            KIND_WRONG_TYPE, f"expected a list of instances, got {type(data).__name__}", file=file, frame=frame
        )
    start = len(columns)
    try:
        _append_objects(data, columns, file, frame)
    except BaseException:
        columns.truncate(start)
        raise
    return len(columns) - start


def _append_objects(data: list, local: ObjectColumns, file: Any, frame: int | None) -> None:
    object_id = vocab.OBJECT_ID
    for k, obj in enumerate(data):
        if not isinstance(obj, dict):
            raise kit_error(
                KIND_WRONG_TYPE, f"instance {k}: expected an object, got {type(obj).__name__}", file=file, frame=frame
            )
        for name in INSTANCE_FIELDS:
            if name not in obj:
                raise kit_error(
                    KIND_MISSING_FIELD,
                    f"instance {k}: missing {name!r}; expected fields {list(INSTANCE_FIELDS)}",
                    file=file,
                    frame=frame,
                    field=name,
                )
        class_name = obj["class_name"]
        cid = object_id.get(class_name) if isinstance(class_name, str) else None
        if cid is None:
            kind = KIND_UNKNOWN_CLASS if isinstance(class_name, str) else KIND_WRONG_TYPE
            raise kit_error(
                kind,
                f"instance {k}: unknown class_name {class_name!r}; expected one of {list(vocab.OBJECTS)}",
                file=file,
                frame=frame,
                field="class_name",
            )
        certainty = obj["certainty"]
        if type(certainty) is not float:
            if not _is_number(certainty):
                raise kit_error(
                    KIND_WRONG_TYPE,
                    f"instance {k}: expected a number, got {certainty!r}",
                    file=file,
                    frame=frame,
                    field="certainty",
                )
            certainty = float(certainty)
        class_index = obj["class_index"]
        if type(class_index) is not int or not _INT16[0] <= class_index <= _INT16[1]:
            raise kit_error(
                KIND_WRONG_TYPE if type(class_index) is not int else KIND_BAD_VALUE,
                f"instance {k}: expected an integer class_index, got {class_index!r}",
                file=file,
                frame=frame,
                field="class_index",
            )
        instance_name = obj["instance_name"]
        if type(instance_name) is not str:
            raise kit_error(
                KIND_WRONG_TYPE,
                f"instance {k}: expected a string, got {instance_name!r}",
                file=file,
                frame=frame,
                field="instance_name",
            )
        colour = obj["colour"]
        if type(colour) is not list or len(colour) != 3 or not all(type(c) is int and 0 <= c <= 255 for c in colour):
            raise kit_error(
                KIND_WRONG_TYPE,
                f"instance {k}: expected [r, g, b] with integers 0..255, got {colour!r}",
                file=file,
                frame=frame,
                field="colour",
            )
        local.boxes.extend(_box(obj, "bounding_box", k, file, frame))
        local.past_boxes.extend(_box(obj, "past_bounding_box", k, file, frame))
        local.class_ids.append(cid)
        local.instance_names.append(instance_name)
        local.certainties.append(certainty)
        local.detector_class.append(class_index)
        local.colours.extend(colour)


def parse_objects_frame(data: Any, *, file: str | os.PathLike | None = None, frame: int | None = None) -> ObjectsFrame:
    """One parsed ``3d_objects`` list (as loaded by :func:`json.loads`) as an :class:`ObjectsFrame`."""
    columns = ObjectColumns()
    parse_objects_into(data, columns, file=file, frame=frame)
    return ObjectsFrame(instance_names=tuple(columns.instance_names), **columns.arrays())


def objects_to_json(
    class_ids: np.ndarray,
    instance_names: list[str] | tuple[str, ...],
    boxes: np.ndarray,
    past_boxes: np.ndarray,
    certainties: np.ndarray,
    detector_class: np.ndarray,
    colours: np.ndarray,
) -> list[dict]:
    """The ``3d_objects`` list of one frame from its per-instance arrays."""
    names = [vocab.OBJECTS[c] for c in np.asarray(class_ids).tolist()]
    out = []
    for cn, inst, box, past, cert, ci, col in zip(
        names,
        instance_names,
        np.asarray(boxes, dtype=np.float64).tolist(),
        np.asarray(past_boxes, dtype=np.float64).tolist(),
        np.asarray(certainties, dtype=np.float64).tolist(),
        np.asarray(detector_class).tolist(),
        np.asarray(colours).tolist(),
        strict=True,
    ):
        out.append(
            {
                "bounding_box": dict(zip(BOX_FIELDS, box)),
                "certainty": cert,
                "class_index": ci,
                "class_name": cn,
                "colour": col,
                "instance_name": inst,
                "past_bounding_box": dict(zip(BOX_FIELDS, past)),
            }
        )
    return out


def objects_frame_to_json(frame: ObjectsFrame) -> list[dict]:
    """The ``3d_objects`` list of an :class:`ObjectsFrame`."""
    return objects_to_json(
        frame.class_ids,
        frame.instance_names,
        frame.boxes,
        frame.past_boxes,
        frame.certainties,
        frame.detector_class,
        frame.colours,
    )


def read_objects_frame(root: str | os.PathLike, key: str, n: int) -> ObjectsFrame:
    """Read ``bimacs_derived_data/<key>/3d_objects/frame_<n>.json``."""
    path = derived_frame_path(root, key, "3d_objects", n)
    return parse_objects_frame(load_json(path, frame=n, what="3d_objects frame file"), file=path, frame=n)


def write_objects_frame(root: str | os.PathLike, key: str, n: int, frame: ObjectsFrame) -> Path:
    """Write ``bimacs_derived_data/<key>/3d_objects/frame_<n>.json`` in the dataset's layout."""
    return write_frame_json(derived_frame_path(root, key, "3d_objects", n), objects_frame_to_json(frame))


def read_relations_frame(root: str | os.PathLike, key: str, n: int, num_objects: int) -> np.ndarray:
    """Read ``spatial_relations/frame_<n>.json`` as packed uint16 ``[N, N]`` (``N`` = the frame's instances)."""
    path = derived_frame_path(root, key, "spatial_relations", n)
    data = load_json(path, frame=n, what="spatial_relations frame file")
    return relations_from_json(data, num_objects, file=str(path), frame=n)


def write_relations_frame(root: str | os.PathLike, key: str, n: int, relations: np.ndarray) -> Path:
    """Write ``spatial_relations/frame_<n>.json`` from ``[N, N]`` uint16 (or ``[N, N, 15]`` bool) relations."""
    return write_frame_json(derived_frame_path(root, key, "spatial_relations", n), relations_to_json(relations))
