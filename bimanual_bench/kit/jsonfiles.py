"""Reading and writing the dataset's JSON files, and the kinds of problem a bad file can have.

Every per-frame file of ``bimacs_derived_data`` is written as ``json.dumps(obj, indent=4, sort_keys=True)``
(alphabetically sorted keys, four-space indent, no trailing newline). Reading takes the fast path: the file's bytes
go straight to :func:`json.loads` (which also accepts the ``NaN`` that Python's writer uses for missing boxes).

Only regular files are read (after following symbolic links), and at most :data:`MAX_JSON_BYTES`: a frame path that
is a FIFO, a device (``/dev/zero``), a socket or a symbolic-link loop, or a file larger than any real frame file,
is an error naming it instead of a hang, a memory blow-up or a traceback.

Errors are :class:`~bimanual_bench.errors.KitFormatError` naming the file, the frame and the field. Each one also
carries a short ``kind`` (one of the ``KIND_*`` strings below), which the skip mode of the recording reader uses to
summarise what went wrong ("skipped 3 frames: 2 malformed JSON, 1 unknown class_name").
"""

from __future__ import annotations

import errno
import json
import os
import stat
from pathlib import Path
from typing import Any

from ..errors import KitFormatError
from ..jsonread import FOLDER, MISSING, SPECIAL, TOO_LARGE, FileRefused, read_checked

KIND_MISSING_FILE = "missing file"
KIND_MALFORMED_JSON = "malformed JSON"
KIND_MISSING_FIELD = "missing field"
KIND_WRONG_TYPE = "wrong type"
KIND_BAD_VALUE = "bad value"
KIND_UNKNOWN_CLASS = "unknown class_name"
KIND_UNKNOWN_RELATION = "unknown relation_name"
KIND_RELATION_INDEX = "relation index out of range"
KIND_BAD_RELATIONS = "malformed relations"
KIND_NOT_REGULAR = "not a regular file"
KIND_TOO_LARGE = "file too large"

MAX_JSON_BYTES = 64 * 1024 * 1024
"""The largest JSON file :func:`load_json` reads (64 MB; the largest real per-frame file is a few hundred kB)."""

_SPECIAL_FILES = (
    (stat.S_ISFIFO, "a FIFO (named pipe)"),
    (stat.S_ISCHR, "a character device"),
    (stat.S_ISBLK, "a block device"),
    (stat.S_ISSOCK, "a socket"),
)


def kit_error(
    kind: str,
    message: str,
    *,
    file: str | os.PathLike | None = None,
    frame: int | None = None,
    field: str | None = None,
) -> KitFormatError:
    """A :class:`KitFormatError` tagged with a problem ``kind`` (a ``KIND_*`` string)."""
    exc = KitFormatError(message, file=None if file is None else str(file), frame=frame, field=field)
    exc.kind = kind
    return exc


def error_kind(exc: KitFormatError) -> str:
    """The problem kind of an error: its ``kind`` tag, or one inferred for errors raised by other modules."""
    kind = getattr(exc, "kind", None)
    if kind:
        return kind
    # Errors of bimanual_bench.relation_bits.relations_from_json carry no tag.
    reason = str(getattr(exc, "reason", exc))
    if exc.field == "relation_name":
        return KIND_UNKNOWN_RELATION
    if "out of range" in reason:
        return KIND_RELATION_INDEX
    if exc.field in ("subject_index", "object_index"):
        return KIND_BAD_RELATIONS
    return KIND_BAD_RELATIONS if "relation" in reason else KIND_BAD_VALUE


def _file_kind(mode: int) -> str:
    for test, name in _SPECIAL_FILES:
        if test(mode):
            return name
    return "not a regular file"


def _name(path: str | os.PathLike) -> str:
    return os.path.basename(os.fspath(path))


def _unreadable(path: str | os.PathLike, frame: int | None, what: str, exc: OSError) -> KitFormatError:
    if exc.errno == errno.ELOOP:
        message = f"{what} {_name(path)} is a symbolic link loop, not a regular file"
        return kit_error(KIND_NOT_REGULAR, message, file=path, frame=frame)
    return kit_error(KIND_MISSING_FILE, f"cannot read {what} {_name(path)} ({exc.strerror})", file=path, frame=frame)


def _too_large(path: str | os.PathLike, frame: int | None, what: str) -> KitFormatError:
    message = f"{what} {_name(path)} is over the {MAX_JSON_BYTES} byte bound of a KIT JSON file"
    return kit_error(KIND_TOO_LARGE, message, file=path, frame=frame)


def _read_regular(path: str | os.PathLike, frame: int | None, what: str) -> bytes:
    """The bytes of ``path`` if it is a regular file of at most :data:`MAX_JSON_BYTES`, else a :class:`KitFormatError`
    of the problem's kind: the package's one bounded reader (:func:`bimanual_bench.jsonread.read_checked`: a FIFO is
    never opened, a device never read, a file never read past the bound)."""
    try:
        return read_checked(path, MAX_JSON_BYTES)
    except FileRefused as refused:
        if refused.kind == MISSING:
            raise kit_error(KIND_MISSING_FILE, f"missing {what}", file=path, frame=frame) from None
        if refused.kind == FOLDER:
            raise kit_error(KIND_MISSING_FILE, f"expected a {what}, found a folder", file=path, frame=frame) from None
        if refused.kind == SPECIAL:
            message = f"{what} {_name(path)} is {_file_kind(refused.mode)}, not a regular file"
            raise kit_error(KIND_NOT_REGULAR, message, file=path, frame=frame) from None
        if refused.kind == TOO_LARGE:
            raise _too_large(path, frame, what) from None
        raise _unreadable(path, frame, what, refused.os_error) from None


def load_json(path: str | os.PathLike, *, frame: int | None = None, what: str = "file") -> Any:
    """Parse one JSON file; a missing, non-regular or oversized file or malformed JSON raises :class:`KitFormatError`.

    The error names the file (see :func:`_read_regular` for what is refused, and :data:`MAX_JSON_BYTES`).
    """
    raw = _read_regular(path, frame, what)
    try:
        return json.loads(raw)
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise kit_error(KIND_MALFORMED_JSON, f"malformed JSON ({exc})", file=path, frame=frame) from None
    except RecursionError:
        raise kit_error(KIND_MALFORMED_JSON, "malformed JSON (nested too deeply)", file=path, frame=frame) from None
    except ValueError as exc:  # an integer beyond Python's 4300-digit conversion limit
        raise kit_error(KIND_MALFORMED_JSON, f"malformed JSON ({exc})", file=path, frame=frame) from None


_ENCODE_STR = json.encoder.encode_basestring_ascii
_INF = float("inf")
_BOX_KEYS = ("x0", "x1", "y0", "y1", "z0", "z1")
_OBJECT_KEYS = frozenset(
    ("bounding_box", "certainty", "class_index", "class_name", "colour", "instance_name", "past_bounding_box")
)
_RELATION_KEYS = frozenset(("object_index", "relation_name", "subject_index"))
_BOX = "{" + ",".join(f'\n            "{k}": %s' for k in _BOX_KEYS) + "\n        }"
_OBJECT = (
    '\n    {\n        "bounding_box": ' + _BOX + ',\n        "certainty": %s,\n        "class_index": %s,\n'
    '        "class_name": %s,\n        "colour": [\n            %s,\n            %s,\n            %s\n        ],\n'
    '        "instance_name": %s,\n        "past_bounding_box": ' + _BOX + "\n    }"
)
_RELATION = '\n    {\n        "object_index": %s,\n        "relation_name": %s,\n        "subject_index": %s\n    }'


class _NotTemplated(Exception):
    pass


def _number(v: Any) -> str:
    """A JSON number exactly as :func:`json.dumps` writes it (``NaN`` and ``Infinity`` included)."""
    t = type(v)
    if t is float:
        if v != v:
            return "NaN"
        if v == _INF:
            return "Infinity"
        if v == -_INF:
            return "-Infinity"
        return float.__repr__(v)
    if t is int:
        return int.__repr__(v)
    raise _NotTemplated


def _integer(v: Any) -> str:
    if type(v) is not int:
        raise _NotTemplated
    return int.__repr__(v)


def _string(v: Any) -> str:
    if type(v) is not str:
        raise _NotTemplated
    return _ENCODE_STR(v)


def _box(b: Any) -> tuple[str, ...]:
    if type(b) is not dict or len(b) != 6:
        raise _NotTemplated
    return tuple(_number(b[k]) for k in _BOX_KEYS)


def _object_text(e: dict) -> str:
    colour = e["colour"]
    if type(colour) is not list or len(colour) != 3:
        raise _NotTemplated
    return _OBJECT % (
        *_box(e["bounding_box"]),
        _number(e["certainty"]),
        _integer(e["class_index"]),
        _string(e["class_name"]),
        *(_integer(c) for c in colour),
        _string(e["instance_name"]),
        *_box(e["past_bounding_box"]),
    )


def _relation_text(e: dict) -> str:
    return _RELATION % (_integer(e["object_index"]), _string(e["relation_name"]), _integer(e["subject_index"]))


def _templated(obj: Any) -> str:
    """The 3d_objects and spatial_relations lists through fixed templates (several times faster than json)."""
    if type(obj) is not list or not obj:
        raise _NotTemplated
    first = obj[0]
    if type(first) is not dict:
        raise _NotTemplated
    keys = first.keys()
    if keys == _OBJECT_KEYS:
        render, expected = _object_text, _OBJECT_KEYS
    elif keys == _RELATION_KEYS:
        render, expected = _relation_text, _RELATION_KEYS
    else:
        raise _NotTemplated
    parts = []
    for e in obj:
        if type(e) is not dict or e.keys() != expected:
            raise _NotTemplated
        parts.append(render(e))
    return "[" + ",".join(parts) + "\n]"


def dump_frame_json(obj: Any) -> str:
    """The text of a derived per-frame file, exactly as the dataset writes it.

    That is ``json.dumps(obj, indent=4, sort_keys=True)``; the two per-frame schemas written most (``3d_objects``
    and ``spatial_relations`` lists) go through byte-identical templates, anything else through :mod:`json`.
    """
    try:
        return _templated(obj)
    except _NotTemplated:
        return json.dumps(obj, indent=4, sort_keys=True)


def write_text(path: str | os.PathLike, text: str) -> Path:
    """Write ``text`` (UTF-8, ``\\n`` line ends) to ``path``, creating parent folders."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w", encoding="utf-8", newline="\n") as f:
        f.write(text)
    return path


def write_frame_json(path: str | os.PathLike, obj: Any) -> Path:
    """Write one derived per-frame file in the dataset's layout (see :func:`dump_frame_json`)."""
    return write_text(path, dump_frame_json(obj))
