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

Folders (a leaderboard entry) are replaced under :func:`folder_lock`, an exclusive lock every writer of the folder's
parent takes: :func:`install_folder` renames a fully written hidden ``.tmp-<name>-<random>`` folder into place
(refusing an existing target without ``overwrite``, the check and the rename under the one lock), moving the old
folder aside as ``.old-<name>-<random>`` first; :func:`recover_folders`, run by the next lock holder, puts back an
``.old-*`` folder whose target a kill left missing and removes every other leftover, so a kill at any step leaves
the old or the new folder, never none.
"""

from __future__ import annotations

import json
import os
import re
import secrets
import shutil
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


@contextmanager
def folder_lock(folder: str | os.PathLike) -> Iterator[Path]:
    """Hold an exclusive lock on ``folder`` (its ``.lock`` file, created if needed) until the block ends.

    An advisory lock of the operating system (``flock``; ``msvcrt.locking`` on Windows), so a killed holder releases
    it. Not re-entrant: a process must not take it twice.
    """
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    lock = folder / LOCK_NAME
    fd = os.open(lock, os.O_RDWR | os.O_CREAT, 0o666)
    try:
        if os.name == "nt":  # pragma: no cover - Windows only
            import msvcrt

            while True:
                try:
                    msvcrt.locking(fd, msvcrt.LK_LOCK, 1)
                    break
                except OSError:
                    continue
        else:
            import fcntl

            fcntl.flock(fd, fcntl.LOCK_EX)
        yield lock
    finally:
        os.close(fd)  # releases the lock


LOCK_NAME = ".lock"
"""The lock file :func:`folder_lock` creates in the folder it locks."""

_TMP, _OLD = ".tmp-", ".old-"


def _leftover_target(name: str) -> str | None:
    """The folder name a ``.tmp-<name>-<random>`` or ``.old-<name>-<random>`` folder belongs to (else None)."""
    for prefix in (_TMP, _OLD):
        if name.startswith(prefix) and "-" in name[len(prefix) :]:
            return name[len(prefix) :].rsplit("-", 1)[0] or None
    return None


def new_temp_folder(parent: str | os.PathLike, name: str) -> Path:
    """A new empty hidden folder ``<parent>/.tmp-<name>-<random>`` to build ``<parent>/<name>`` in (created with the
    usual permissions, 0o777 less the umask, which the installed folder keeps)."""
    parent = Path(parent)
    parent.mkdir(parents=True, exist_ok=True)
    while True:
        tmp = parent / f"{_TMP}{name}-{secrets.token_hex(4)}"
        try:
            os.mkdir(tmp)
            return tmp
        except FileExistsError:
            continue


def install_folder(tmp: str | os.PathLike, target: str | os.PathLike, *, overwrite: bool = False) -> None:
    """Rename the fully written folder ``tmp`` to ``target`` (same parent), under that parent's :func:`folder_lock`.

    Without ``overwrite`` an existing ``target`` (anything at that path) raises :class:`FileExistsError` and
    ``tmp`` is left to the caller. With it the old ``target`` is first renamed to a hidden ``.old-*`` folder,
    then removed once ``tmp`` is in place (put back if ``tmp`` cannot be renamed); a kill in between leaves the
    ``.old-*`` folder for :func:`recover_folders` to put back. The one folder swap of the package (leaderboard
    entries, the site, the simulator's KIT trees).
    """
    tmp, target = Path(tmp), Path(target)
    if os.path.lexists(target):
        if not overwrite:
            raise FileExistsError(f"{target} exists")
        old = target.with_name(f"{_OLD}{target.name}-{secrets.token_hex(4)}")
        os.rename(target, old)
        fsync_dir(target.parent)
        try:
            os.rename(tmp, target)
        except OSError:  # the old folder goes back; tmp stays the caller's
            os.rename(old, target)
            raise
        fsync_dir(target.parent)
        shutil.rmtree(old)
    else:
        os.rename(tmp, target)  # also fails where a folder that is not empty appeared (a writer without the lock)
        fsync_dir(target.parent)


def leftovers(parent: str | os.PathLike, *, temp_files_of: tuple[str, ...] = ()) -> list[Path]:
    """The ``.tmp-*`` and ``.old-*`` folders in ``parent`` and the temporary files of writes of
    ``parent/<name>`` for each name in ``temp_files_of``: what an interrupted :func:`install_folder` or atomic
    write left. Call it under ``parent``'s lock (a live writer's files are listed too otherwise)."""
    parent = Path(parent)
    try:
        names = sorted(p.name for p in parent.iterdir())
    except OSError:
        return []
    out = [parent / n for n in names if _leftover_target(n) is not None]
    for target in temp_files_of:
        prefix = _prefix(parent / target)
        out += [parent / n for n in names if n.startswith(prefix) and _writer(n, prefix) is not None]
    return out


def recover_folders(parent: str | os.PathLike, *, temp_files_of: tuple[str, ...] = ()) -> list[str]:
    """Undo what interrupted writes left in ``parent`` (call it under ``parent``'s :func:`folder_lock`): an
    ``.old-<name>-*`` folder whose ``<name>`` is missing is renamed back (the old folder returns); every other
    :func:`leftovers` entry is removed. Returns one line per action, naming the path."""
    actions = []
    for path in leftovers(parent, temp_files_of=temp_files_of):
        name = _leftover_target(path.name)
        target = path.with_name(name) if name is not None else None
        if path.name.startswith(_OLD) and target is not None and not os.path.lexists(target):
            os.rename(path, target)
            fsync_dir(path.parent)
            actions.append(f"{target}: put back from {path.name}, left by an interrupted replace")
        elif path.is_dir() and not path.is_symlink():
            shutil.rmtree(path)
            actions.append(f"{path}: removed, left by an interrupted write")
        else:
            path.unlink(missing_ok=True)
            actions.append(f"{path}: removed, left by an interrupted write")
    return actions


__all__ = [
    "LOCK_NAME",
    "STALE_SECONDS",
    "atomic_path",
    "atomic_write",
    "clean_stale_temp_files",
    "folder_lock",
    "fsync_dir",
    "install_folder",
    "leftovers",
    "new_temp_folder",
    "recover_folders",
    "stale_temp_files",
    "write_bytes_atomic",
    "write_json_atomic",
    "write_text_atomic",
]
