"""Bounded reading of regular files: the one reader of the small JSON records the package and the baselines read back
(``meta.json``, ``scores.json``, ``checkpoint.json``, a run's ``run.json`` and ``result.json``), and the one way
their binary files (predictions ``.npz``, ``weights.pt``, the dataset cache, ``metadata.csv``) are opened.

:func:`open_regular_file` opens without blocking and checks the opened file itself (``fstat``), so a FIFO or a
device (``/dev/zero``) swapped in, or linked to, is refused instead of blocking or never ending.

A record is refused, naming the file, when it is not a regular file (a FIFO would block the reader forever, a
device never ends), larger than its bound, not UTF-8, not JSON, or JSON that Python cannot hold (an integer of
thousands of digits, nesting past the recursion limit). The KIT reader (:mod:`bimanual_bench.kit.jsonfiles`) applies
the same rules to the dataset's frame files with its own error kinds for the anomaly report.
"""

from __future__ import annotations

import json
import os
import stat
from collections.abc import Callable
from pathlib import Path
from typing import Any, BinaryIO

_OPEN_FLAGS = os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_BINARY", 0)


def open_regular_file(path: str | Path, *, what: str, error: Callable[[str], Exception] = ValueError) -> BinaryIO:
    """``path`` opened for binary reading, checked to be a regular file (links followed); a missing file, another
    kind of file or an unreadable one raises ``error(message)``, the message naming the file and the ``what``."""
    path = Path(path)
    try:
        fd = os.open(path, _OPEN_FLAGS)  # non-blocking: opening a FIFO returns at once
    except FileNotFoundError:
        raise error(f"{path}: no such {what} file") from None
    except OSError as exc:  # a folder, a symbolic-link loop, a permission
        reason = "a folder" if os.path.isdir(path) else (exc.strerror or str(exc))
        raise error(f"{path}: cannot read the {what} ({reason})") from None
    try:
        if not stat.S_ISREG(os.fstat(fd).st_mode):
            raise error(f"{path}: not a regular file; a {what} is a regular file")
        return os.fdopen(fd, "rb")
    except BaseException:
        os.close(fd)
        raise


def read_regular_file(
    path: str | Path, *, what: str, max_bytes: int, error: Callable[[str], Exception] = ValueError
) -> bytes:
    """The bytes of ``path``, a regular file of at most ``max_bytes`` (:func:`open_regular_file`'s checks)."""
    with open_regular_file(path, what=what, error=error) as fh:
        try:
            data = fh.read(max_bytes + 1)
        except OSError as exc:
            raise error(f"{path}: cannot read the {what} ({exc.strerror or exc})") from None
    if len(data) > max_bytes:
        raise error(f"{path}: larger than the {max_bytes / 1e6:.2f} MB a {what} may hold")
    return data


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


__all__ = ["open_regular_file", "read_json_file", "read_regular_file"]
