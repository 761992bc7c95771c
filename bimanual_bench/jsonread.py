"""Bounded reading of regular files: the one reader of the small JSON records the package and the baselines read back
(``meta.json``, ``scores.json``, ``checkpoint.json``, a run's ``run.json`` and ``result.json``), and the one way
their binary files (predictions ``.npz``, ``weights.pt``, the dataset cache, ``metadata.csv``) are opened.

:func:`open_regular_file` opens without blocking and checks the opened file itself (``fstat``), so a FIFO or a
device (``/dev/zero``) swapped in, or linked to, is refused instead of blocking or never ending.

A record is refused, naming the file, when it is not a regular file (a FIFO would block the reader forever, a
device never ends), larger than its bound, not UTF-8, not JSON, or JSON that Python cannot hold (an integer of
thousands of digits, nesting past the recursion limit). The KIT reader (:mod:`bimanual_bench.kit.jsonfiles`) reads
the dataset's frame files through the same :func:`read_checked`, turning its :class:`FileRefused` into its own error
kinds for the anomaly report.
"""

from __future__ import annotations

import json
import os
import stat
from collections.abc import Callable
from pathlib import Path
from typing import Any, BinaryIO

_OPEN_FLAGS = os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_BINARY", 0)

MISSING, FOLDER, SPECIAL, TOO_LARGE, UNREADABLE = "missing", "folder", "special", "too large", "unreadable"
"""The kinds of :class:`FileRefused`."""


class FileRefused(Exception):
    """Why a path was not read: ``kind`` (:data:`MISSING`, :data:`FOLDER`, :data:`SPECIAL`: a FIFO, a device, a
    socket; :data:`TOO_LARGE`, :data:`UNREADABLE`: the ``os_error``, e.g. a symbolic-link loop or a permission),
    with the file's ``mode`` where it was seen. Callers turn it into their own error (:func:`open_regular_file`'s
    ``error``, the KIT reader's kinds)."""

    def __init__(self, kind: str, *, mode: int | None = None, os_error: OSError | None = None) -> None:
        super().__init__(kind)
        self.kind, self.mode, self.os_error = kind, mode, os_error


def _refused_mode(mode: int) -> FileRefused:
    return FileRefused(FOLDER if stat.S_ISDIR(mode) else SPECIAL, mode=mode)


def open_checked(path: str | Path) -> tuple[BinaryIO, os.stat_result]:
    """``path`` opened for binary reading and its ``fstat``, or :class:`FileRefused`.

    ``os.stat`` (links followed) decides first, so a FIFO is never opened and a device never read; the file is then
    opened without blocking and the opened file itself checked (``fstat``), so one swapped in between is refused too.
    """
    try:
        mode = os.stat(path).st_mode
    except FileNotFoundError:
        raise FileRefused(MISSING) from None
    except OSError as exc:  # a symbolic-link loop, a permission on a folder above
        raise FileRefused(UNREADABLE, os_error=exc) from None
    if not stat.S_ISREG(mode):
        raise _refused_mode(mode)
    try:
        fd = os.open(path, _OPEN_FLAGS)  # non-blocking: a FIFO swapped in since the stat opens at once
    except FileNotFoundError:
        raise FileRefused(MISSING) from None
    except OSError as exc:
        raise FileRefused(UNREADABLE, os_error=exc) from None
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            raise _refused_mode(st.st_mode)
        return os.fdopen(fd, "rb"), st
    except BaseException:
        os.close(fd)
        raise


def read_checked(path: str | Path, max_bytes: int) -> bytes:
    """The bytes of ``path``, a regular file of at most ``max_bytes`` (:func:`open_checked`), or :class:`FileRefused`.

    The size is checked before reading; the file is read to its size and, if it grew since, on up to the bound
    only, so neither a large file nor one that keeps growing is held in memory.
    """
    fh, st = open_checked(path)
    with fh:
        if st.st_size > max_bytes:
            raise FileRefused(TOO_LARGE, mode=st.st_mode)
        try:
            data = fh.read(st.st_size + 1)
            if len(data) > st.st_size:  # it grew since the stat: read on, up to the bound
                data += fh.read(max_bytes + 1 - len(data))
        except OSError as exc:
            raise FileRefused(UNREADABLE, os_error=exc) from None
    if len(data) > max_bytes:
        raise FileRefused(TOO_LARGE, mode=st.st_mode)
    return data


def _message(refused: FileRefused, path: Path, what: str, max_bytes: int | None = None) -> str:
    if refused.kind == MISSING:
        return f"{path}: no such {what} file"
    if refused.kind in (FOLDER, SPECIAL):
        return f"{path}: not a regular file; a {what} is a regular file"
    if refused.kind == TOO_LARGE:
        return f"{path}: larger than the {max_bytes / 1e6:.2f} MB a {what} may hold"
    exc = refused.os_error
    return f"{path}: cannot read the {what} ({exc.strerror or exc})"


def open_regular_file(path: str | Path, *, what: str, error: Callable[[str], Exception] = ValueError) -> BinaryIO:
    """``path`` opened for binary reading, checked to be a regular file (links followed); a missing file, another
    kind of file or an unreadable one raises ``error(message)``, the message naming the file and the ``what``."""
    try:
        return open_checked(path)[0]
    except FileRefused as refused:
        raise error(_message(refused, Path(path), what)) from None


def read_regular_file(
    path: str | Path, *, what: str, max_bytes: int, error: Callable[[str], Exception] = ValueError
) -> bytes:
    """The bytes of ``path``, a regular file of at most ``max_bytes`` (:func:`open_regular_file`'s checks)."""
    try:
        return read_checked(path, max_bytes)
    except FileRefused as refused:
        raise error(_message(refused, Path(path), what, max_bytes)) from None


def read_json_file(path: str | Path, *, what: str, max_bytes: int, error: type[Exception] = ValueError) -> Any:
    """The JSON document in ``path``, a regular file of at most ``max_bytes`` of UTF-8; any problem raises
    ``error`` (an exception type taking one message) naming the file and what is wrong."""
    path = Path(path)
    data = read_regular_file(path, what=what, max_bytes=max_bytes, error=error)
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise error(f"{path}: not UTF-8 text (byte {exc.start}); a {what} is UTF-8 JSON") from None
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise error(f"{path}: not valid JSON (line {exc.lineno}, column {exc.colno}: {exc.msg})") from None
    except ValueError as exc:  # e.g. an integer beyond Python's 4300-digit conversion limit
        raise error(f"{path}: not a valid {what} ({exc})") from None
    except RecursionError:
        raise error(f"{path}: not a valid {what} (nested too deeply)") from None


__all__ = [
    "FileRefused",
    "open_checked",
    "open_regular_file",
    "read_checked",
    "read_json_file",
    "read_regular_file",
]
