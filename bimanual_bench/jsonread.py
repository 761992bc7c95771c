"""Bounded JSON reading: the one reader of the small JSON records the package and the baselines read back
(``meta.json``, ``scores.json``, ``checkpoint.json``, a run's ``run.json`` and ``result.json``).

A record is refused, naming the file, when it is not a regular file (a FIFO would block the reader forever, a
device never ends), larger than its bound, not UTF-8, not JSON, or JSON that Python cannot hold (an integer of
thousands of digits, nesting past the recursion limit). The KIT reader (:mod:`bimanual_bench.kit.jsonfiles`) applies
the same rules to the dataset's frame files with its own error kinds for the anomaly report.
"""

from __future__ import annotations

import json
import os
import stat
from pathlib import Path
from typing import Any

_OPEN_FLAGS = os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_BINARY", 0)


def read_json_file(path: str | Path, *, what: str, max_bytes: int, error: type[Exception] = ValueError) -> Any:
    """The JSON document in ``path``, a regular file of at most ``max_bytes`` of UTF-8; any problem raises
    ``error`` (an exception type taking one message) naming the file and what is wrong."""
    path = Path(path)
    try:
        mode = os.stat(path).st_mode  # follows links; decides before anything is opened
    except FileNotFoundError:
        raise error(f"{path}: no such {what} file") from None
    except OSError as exc:  # a symbolic-link loop, a permission
        raise error(f"{path}: cannot read the {what} ({exc.strerror or exc})") from None
    if not stat.S_ISREG(mode):
        raise error(f"{path}: not a regular file; a {what} is a regular file")
    try:
        with os.fdopen(os.open(path, _OPEN_FLAGS), "rb") as fh:  # non-blocking: a FIFO swapped in cannot hang
            data = fh.read(max_bytes + 1)
    except OSError as exc:
        raise error(f"{path}: cannot read the {what} ({exc.strerror or exc})") from None
    if len(data) > max_bytes:
        raise error(f"{path}: larger than the {max_bytes / 1e6:.2f} MB a {what} may hold")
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


__all__ = ["read_json_file"]
