"""Atomic file writes: a reader sees the old file or the whole new one, never a part, and a failed write leaves none.

Every writer of this package (and of the baselines) goes through here, so they share one guarantee: the data goes
to a temporary file in the target's folder, is flushed and ``fsync``-ed, then renamed over the target with
:func:`os.replace` (atomic on POSIX and Windows), and the folder is ``fsync``-ed where the platform allows it (so
the rename survives a power cut). Any failure, an interrupt included, removes the temporary file.

A temporary file is named ``.<name>.<host>.<pid>.<random>.tmp`` (plus the target's suffix for :func:`atomic_path`):
hidden, and naming its writer. A writer killed outright (SIGKILL, power cut) cannot remove its own; with
``clean_stale=True`` the next write of the same target removes the temporary files whose writer is gone — a process
of this host that no longer runs (and the file untouched for :data:`PID_GRACE_SECONDS`), or any file older than
:data:`STALE_SECONDS` — and never one that a live writer (another process building the same file at the same time)
is still writing.
"""

from __future__ import annotations

import json
import os
import re
import secrets
import socket
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import IO, Any

STALE_SECONDS = 24 * 3600.0
"""A temporary file this old is stale whoever wrote it (no write of this package takes a day)."""

PID_GRACE_SECONDS = 60.0
"""A temporary file written to within this time is kept even when no process of its writer's pid runs here: the
writer may run in another pid namespace (a container with the same host name sharing the folder)."""

_NAME_PART = 96  # of the target's name in a temporary file's name (names stay far below the usual 255-byte limit)


def _host() -> str:
    return re.sub(r"[^A-Za-z0-9-]", "_", socket.gethostname())[:64] or "host"


def _prefix(path: Path) -> str:
    return f".{path.name[:_NAME_PART]}."


def _temp_name(path: Path, suffix: str) -> str:
    return f"{_prefix(path)}{_host()}.{os.getpid()}.{secrets.token_hex(4)}.tmp{suffix}"


def fsync_dir(folder: str | os.PathLike) -> None:
    """``fsync`` a folder (makes a rename in it durable); a no-op where folders cannot be opened (Windows)."""
    try:
        fd = os.open(folder, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0))
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def _alive(pid: int) -> bool:
    """Whether a process ``pid`` runs on this host (True where that cannot be told: never remove a live file)."""
    if os.name == "nt":  # os.kill(pid, 0) would terminate it there
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:  # EPERM: it runs, as another user
        return True
    return True


def _writer(name: str, prefix: str) -> tuple[str, int] | None:
    """``(host, pid)`` of a temporary file of this module named ``<prefix><host>.<pid>.<random>.tmp[suffix]``."""
    parts = name[len(prefix) :].split(".")
    if len(parts) < 4 or parts[3] != "tmp" or not parts[1].isdigit():
        return None
    return parts[0], int(parts[1])


def stale_temp_files(path: str | os.PathLike, *, now: float | None = None) -> list[Path]:
    """The temporary files of writes of ``path`` whose writer is gone (see the module docstring).

    Also, by age only, the ``<name>.*.tmp`` files that writers before this module left (no writer in the name).
    """
    path = Path(path)
    now = time.time() if now is None else now
    prefix, host, me = _prefix(path), _host(), os.getpid()
    try:
        names = [p.name for p in path.parent.iterdir()]
    except OSError:
        return []
    stale = []
    for name in names:
        if name.startswith(prefix):
            writer = _writer(name, prefix)
            if writer is None:
                continue
        elif name.startswith(f"{path.name}.") and name.endswith(".tmp"):
            writer = None
        else:
            continue
        try:
            age = now - (path.parent / name).stat().st_mtime
        except OSError:  # removed meanwhile
            continue
        gone = (
            writer is not None
            and writer[0] == host
            and writer[1] != me
            and age > PID_GRACE_SECONDS
            and not _alive(writer[1])
        )
        if gone or age > STALE_SECONDS:
            stale.append(path.parent / name)
    return sorted(stale)


def clean_stale_temp_files(path: str | os.PathLike) -> list[Path]:
    """Remove :func:`stale_temp_files` of ``path``; returns those removed (one removed by another cleaner is fine)."""
    removed = []
    for p in stale_temp_files(path):
        try:
            p.unlink()
            removed.append(p)
        except FileNotFoundError:
            pass
    return removed


@contextmanager
def atomic_path(path: str | os.PathLike, *, clean_stale: bool = False) -> Iterator[Path]:
    """A temporary path beside ``path`` (same suffix, so writers that infer a format from it work) to write by name;
    on a clean exit it is ``fsync``-ed and renamed over ``path``; on any error it is removed.

    For writers that take a file name (a figure's ``savefig``); :func:`atomic_write` hands a file object instead.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    if clean_stale:
        clean_stale_temp_files(path)
    while True:
        tmp = path.with_name(_temp_name(path, path.suffix))
        try:  # created with the usual permissions (0o666 less the umask), as a plain open would
            os.close(os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666))
            break
        except FileExistsError:
            continue
    try:
        yield tmp
        with open(tmp, "rb+") as fh:
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    fsync_dir(path.parent)


@contextmanager
def atomic_write(
    path: str | os.PathLike, mode: str = "wb", *, encoding: str | None = None, clean_stale: bool = False
) -> Iterator[IO[Any]]:
    """Open a temporary file beside ``path`` for writing; on a clean exit it is flushed, ``fsync``-ed and renamed
    over ``path`` (the folder ``fsync``-ed too); on any error it is removed and ``path`` left as it was.

    ``mode``: ``"wb"`` (default) or ``"w"`` (text; ``encoding`` defaults to UTF-8). ``clean_stale``: first remove
    the temporary files of earlier writes of ``path`` whose writer is gone.
    """
    if mode not in ("wb", "w"):
        raise ValueError(f"atomic_write mode must be 'wb' or 'w', got {mode!r}")
    if mode == "w" and encoding is None:
        encoding = "utf-8"
    with atomic_path(path, clean_stale=clean_stale) as tmp, open(tmp, mode, encoding=encoding) as fh:
        yield fh
        fh.flush()


def write_bytes_atomic(path: str | os.PathLike, data: bytes, *, clean_stale: bool = False) -> Path:
    """Write ``data`` to ``path`` atomically (:func:`atomic_write`); returns ``path``."""
    with atomic_write(path, "wb", clean_stale=clean_stale) as fh:
        fh.write(data)
    return Path(path)


def write_text_atomic(path: str | os.PathLike, text: str, *, encoding: str = "utf-8") -> Path:
    """Write ``text`` encoded (no newline translation: the same bytes on every platform) to ``path`` atomically;
    returns ``path``."""
    return write_bytes_atomic(path, text.encode(encoding))


def write_json_atomic(path: str | os.PathLike, obj: Any, *, indent: int | None = 2, sort_keys: bool = False) -> Path:
    """Write ``obj`` as JSON (``indent``, a final newline) to ``path`` atomically; returns ``path``."""
    return write_text_atomic(path, json.dumps(obj, indent=indent, sort_keys=sort_keys) + "\n")


__all__ = [
    "STALE_SECONDS",
    "atomic_path",
    "atomic_write",
    "clean_stale_temp_files",
    "fsync_dir",
    "stale_temp_files",
    "write_bytes_atomic",
    "write_json_atomic",
    "write_text_atomic",
]
