"""Recording metadata (``bimacs_rgbd_data/<key>/{rgb,depth}/metadata.csv``) and the camera file (cam_norm.json).

``metadata.csv`` has the columns ``name,type,value``::

    name,type,value
    fps,unsigned int,30
    framesPerChunk,unsigned int,100
    frameCount,unsigned int,427
    frameWidth,unsigned int,640
    frameHeight,unsigned int,480
    extension,string,.png

Read as a dict ``name -> value``: an ``int`` for ``unsigned int`` rows, the text (``str``) otherwise. Written back
with type ``unsigned int`` for ints and ``string`` for strings (the only two types the dataset uses).

``bimacs_rgbd_data_cam_norm.json`` is ``{"key_indices": [0, ...], "map": {"<key>": {"angle": deg, "offset_rl": mm,
"offset_h": mm, "offset_d": mm}}}``; recording number ``r`` (:func:`bimanual_bench.recording.recording_number`) uses
the entry of the smallest key greater than ``r`` (recording 42 uses key 90).
"""

from __future__ import annotations

import csv
import io
import json
import os
import re
import sys
from collections.abc import Mapping
from pathlib import Path

from ..jsonread import read_regular_file
from ..recording import parse_key, recording_number
from .jsonfiles import (
    KIND_BAD_VALUE,
    KIND_MISSING_FIELD,
    KIND_MISSING_FILE,
    KIND_WRONG_TYPE,
    kit_error,
    load_json,
    write_text,
)

METADATA_HEADER: tuple[str, str, str] = ("name", "type", "value")
MAX_METADATA_BYTES = 1024 * 1024
"""Upper bound of a ``metadata.csv`` (the KIT ones hold a few hundred bytes)."""


class _NotReadable(Exception):
    """What :func:`~bimanual_bench.jsonread.read_regular_file` refused; re-raised as a KIT anomaly."""


MAX_UNSIGNED = 10_000_000
"""The largest ``unsigned int`` value accepted (a frame count of 93 hours at 30 fps; the KIT ones are a few thousand
at most): a ``frameCount`` of 300 000 000 made ``kit inspect`` allocate without end, one of 30 digits overflowed."""

UNSIGNED_INT = "unsigned int"
STRING = "string"
_UINT = re.compile(r"^\d+$")


def default_metadata(num_frames: int, fps: int = 30, *, width: int = 640, height: int = 480) -> dict:
    """The ``metadata.csv`` values of a recording of ``num_frames`` frames, in the dataset's row order."""
    return {
        "fps": int(fps),
        "framesPerChunk": 100,
        "frameCount": int(num_frames),
        "frameWidth": int(width),
        "frameHeight": int(height),
        "extension": ".png",
    }


def parse_metadata(text: str, *, file: str | os.PathLike | None = None) -> dict:
    """The ``name -> value`` dict of a ``metadata.csv`` text (see the module docstring)."""
    try:
        rows = list(csv.reader(io.StringIO(text)))
    except csv.Error as exc:  # a field over the csv module's 131 072 characters, a NUL byte
        raise kit_error(KIND_BAD_VALUE, f"not a readable CSV file ({exc})", file=file) from None
    if not rows or tuple(rows[0]) != METADATA_HEADER:
        got = ",".join(rows[0]) if rows else "an empty file"
        raise kit_error(KIND_BAD_VALUE, f"expected the header 'name,type,value', got {got!r}", file=file)
    out: dict = {}
    for line, row in enumerate(rows[1:], start=2):
        if not row:
            continue
        if len(row) != 3:
            raise kit_error(
                KIND_BAD_VALUE, f"line {line}: expected 3 columns name,type,value, got {len(row)}: {row!r}", file=file
            )
        name, typ, value = row
        if name in out:
            raise kit_error(KIND_BAD_VALUE, f"line {line}: {name!r} is given twice", file=file, field=name)
        if typ == UNSIGNED_INT:
            if not _UINT.match(value):
                raise kit_error(
                    KIND_WRONG_TYPE,
                    f"line {line}: expected an unsigned integer, got {value!r}",
                    file=file,
                    field=name,
                )
            if len(value) > 9 or int(value) > MAX_UNSIGNED:  # checked on the text: no 30-digit int is made
                raise kit_error(
                    KIND_BAD_VALUE,
                    f"line {line}: {name} {value[:20]}{'…' if len(value) > 20 else ''} is larger than {MAX_UNSIGNED}",
                    file=file,
                    field=name,
                )
            out[name] = int(value)
        else:
            out[name] = value
    return out


def read_metadata(path: str | os.PathLike) -> dict:
    """Read a ``metadata.csv`` into ``name -> value`` (``int`` for ``unsigned int`` rows, ``str`` otherwise)."""
    if not os.path.lexists(path):
        raise kit_error(KIND_MISSING_FILE, "missing metadata.csv", file=path)
    try:
        raw = read_regular_file(path, what="metadata.csv", max_bytes=MAX_METADATA_BYTES, error=_NotReadable)
    except _NotReadable as exc:
        raise kit_error(KIND_BAD_VALUE, str(exc).split(": ", 1)[-1], file=path) from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise kit_error(KIND_BAD_VALUE, f"not UTF-8 text ({exc})", file=path) from None
    return parse_metadata(text, file=path)


def metadata_to_csv(metadata: Mapping) -> str:
    """The ``metadata.csv`` text of ``name -> value`` (ints as ``unsigned int``, strings as ``string``)."""
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(METADATA_HEADER)
    for name, value in metadata.items():
        if isinstance(value, bool) or not isinstance(value, (int, str)):
            raise ValueError(f"metadata {name!r}: expected an int or a str, got {value!r}")
        if isinstance(value, int):
            if value < 0:
                raise ValueError(f"metadata {name!r}: {value} is negative; 'unsigned int' rows must be >= 0")
            writer.writerow((name, UNSIGNED_INT, str(value)))
        else:
            writer.writerow((name, STRING, value))
    return buf.getvalue()


def write_metadata(path: str | os.PathLike, metadata: Mapping) -> Path:
    """Write a ``metadata.csv`` (creating parent folders)."""
    return write_text(path, metadata_to_csv(metadata))


CAM_NORM_FIELDS: tuple[str, ...] = ("angle", "offset_rl", "offset_h", "offset_d")
"""The fields of one cam-norm entry: camera tilt in degrees and the table's offsets in mm."""


def _is_number(v: object) -> bool:
    """A JSON number a float holds (an integer of 401 digits overflowed ``float``; NaN and inf are floats)."""
    if isinstance(v, float):
        return True
    return isinstance(v, int) and not isinstance(v, bool) and -sys.float_info.max <= v <= sys.float_info.max


def validate_cam_norm(cam_norm: object, *, file: str | os.PathLike | None = None) -> None:
    """Check the structure of a cam-norm object; raise :class:`KitFormatError` naming the file and field."""
    if not isinstance(cam_norm, dict):
        raise kit_error(
            KIND_WRONG_TYPE,
            f"expected an object with 'key_indices' and 'map', got {type(cam_norm).__name__}",
            file=file,
        )
    for name in ("key_indices", "map"):
        if name not in cam_norm:
            raise kit_error(KIND_MISSING_FIELD, f"missing {name!r}", file=file, field=name)
    keys = cam_norm["key_indices"]
    if not isinstance(keys, list) or not all(isinstance(k, int) and not isinstance(k, bool) for k in keys):
        raise kit_error(KIND_WRONG_TYPE, "expected a list of integer keys", file=file, field="key_indices")
    table = cam_norm["map"]
    if not isinstance(table, dict):
        raise kit_error(KIND_WRONG_TYPE, "expected an object '<key>' -> entry", file=file, field="map")
    for k, entry in table.items():
        if not isinstance(entry, dict):
            raise kit_error(KIND_WRONG_TYPE, "expected an object", file=file, field=f"map.{k}")
        for name in CAM_NORM_FIELDS:
            if name not in entry:
                raise kit_error(
                    KIND_MISSING_FIELD,
                    f"missing {name!r}; expected {list(CAM_NORM_FIELDS)}",
                    file=file,
                    field=f"map.{k}.{name}",
                )
            if not _is_number(entry[name]):
                raise kit_error(
                    KIND_WRONG_TYPE, f"expected a number, got {entry[name]!r}", file=file, field=f"map.{k}.{name}"
                )


def read_cam_norm(path: str | os.PathLike) -> dict:
    """Read and check ``bimacs_rgbd_data_cam_norm.json``."""
    data = load_json(path, what="cam-norm file")
    validate_cam_norm(data, file=path)
    return data


def write_cam_norm(path: str | os.PathLike, cam_norm: Mapping) -> Path:
    """Write a cam-norm file (``indent=4, sort_keys=True``, like the derived files); checks it first."""
    cam_norm = dict(cam_norm)
    validate_cam_norm(cam_norm, file=path)
    return write_text(path, json.dumps(cam_norm, indent=4, sort_keys=True))


def cam_norm_for(cam_norm: Mapping, key: str | int, *, file: str | os.PathLike | None = None) -> dict:
    """The ``{"angle", "offset_rl", "offset_h", "offset_d"}`` entry that applies to a recording.

    ``key`` is a recording key (``"subject_1/task_5_k_cereals/take_2"``) or its recording number
    ``(subject-1)*90 + (task-1)*10 + take``. The entry is the one of the smallest key in ``key_indices`` that is
    **greater than** the recording number (recording 42 uses key 90). Raises :class:`KitFormatError` when no key
    is greater or the chosen key has no entry in ``map``.
    """
    validate_cam_norm(cam_norm, file=file)
    if isinstance(key, str):
        try:
            parse_key(key)
        except ValueError as exc:
            raise kit_error(KIND_BAD_VALUE, str(exc), file=file) from None
        r = recording_number(key)
        what = f"recording {key} (number {r})"
    else:
        r = int(key)
        what = f"recording number {r}"
    greater = [k for k in cam_norm["key_indices"] if k > r]
    if not greater:
        last = max(cam_norm["key_indices"], default=None)
        raise kit_error(
            KIND_BAD_VALUE,
            f"no cam-norm key is greater than {what}; key_indices end at {last}",
            file=file,
            field="key_indices",
        )
    chosen = min(greater)
    entry = cam_norm["map"].get(str(chosen))
    if entry is None:
        raise kit_error(
            KIND_MISSING_FIELD, f"key {chosen} (used by {what}) has no entry in 'map'", file=file, field="map"
        )
    return {name: entry[name] for name in CAM_NORM_FIELDS}
