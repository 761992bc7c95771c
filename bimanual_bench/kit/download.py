"""Fetching the KIT Bimanual Actions archives and merging them into one dataset root.

:func:`download` fetches one zip per requested part from the dataset's site (or a mirror, ``base_url``)::

    <base_url>/bimacs_derived_data_<modality>.zip     (3d_objects, spatial_relations, 2d_objects, body_pose, hand_pose)
    <base_url>/bimacs_rgbd_data_ground_truth.zip      (ground_truth)

For each archive it:

1. skips it when the state file (:data:`STATE_FILE`, beside the data) says it was verified and unpacked already,
   and its store folder is still there: a second run downloads nothing;
2. downloads to ``<root>/.download/<archive>.part`` with a progress bar, resuming a partial file with an HTTP
   ``Range`` request (also within one run: a transfer cut short is retried from where it stopped, ``retries``
   times), and renames it to ``<archive>`` only once complete;
3. verifies its SHA-256 against a pinned value when one is configured (``sha256=``, ``--sha256`` on the command line;
   the site lists one per archive), else against the hash recorded by an earlier download, else records the hash it
   saw; a mismatch is refused and the file deleted. Every zip member's CRC is checked too (``zipfile.testzip``);
   before that, from the zip's directory, every member path must be safe and, without a pinned hash, the members
   may add up to at most :data:`MAX_UNPACK_RATIO` times the archive's size (and to no more than the free disk);
   nothing is unpacked from an archive that fails any check;
4. unpacks it into a temporary folder and moves its files into the root, merging the stores (an archive's top-level
   folder ``bimacs_derived_data_3d_objects/`` is merged into ``bimacs_derived_data/``), then deletes the zip
   (``keep_archives`` keeps it).

Failures raise :class:`DownloadError` with a message that says what to do: no network (or a wrong mirror), an HTTP
error, a full disk (checked before writing when the server gives the size), a checksum mismatch.
"""

from __future__ import annotations

import contextlib
import errno
import hashlib
import http.client
import os
import shutil
import tempfile
import time
import urllib.error
import urllib.request
import zipfile
import zlib
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path, PurePosixPath

from tqdm import tqdm

from ..atomic import write_json_atomic
from ..errors import BimanualBenchError
from ..jsonread import read_json_file
from .paths import CAM_NORM_FILE, DERIVED_DIR, GROUND_TRUTH_DIR, MODALITIES, RGBD_DIR

DEFAULT_BASE_URL = "https://bimanual-actions.humanoids.kit.edu/download/"
"""The dataset's own download folder (kit-format.md)."""

GROUND_TRUTH = "ground_truth"
PARTS: tuple[str, ...] = (*MODALITIES, GROUND_TRUTH)
"""What ``--modalities`` may name: the five derived modalities and the ground truth."""

DEFAULT_PARTS: tuple[str, ...] = ("3d_objects", "spatial_relations", GROUND_TRUTH)
"""What the benchmark reads (the default of ``bimanual-bench download``)."""

STATE_FILE = "bimacs_download.json"
"""The state file under the root: per archive its URL, size, SHA-256 (pinned or as seen) and whether it is unpacked."""

DOWNLOAD_DIR = ".download"
"""Partial and complete archives live in ``<root>/.download/`` until unpacked."""

STATE_VERSION = 1
MAX_STATE_BYTES = 16 * 1024 * 1024  # the state of every archive: a few kilobytes
CHUNK = 1 << 16

MAX_UNPACK_RATIO = 100
"""Without a pinned SHA-256, an archive's members may unpack to at most this many times its size (checked from the
zip's directory before extracting): far above what archives of JSON frame files reach (per-member deflate of a few
kB files), far below the ~1000x of a zip bomb (a 51 kB archive of zeros unpacks to 50 MB)."""
_STORES = (DERIVED_DIR, GROUND_TRUTH_DIR, RGBD_DIR)


class DownloadError(BimanualBenchError):
    """A download that cannot go on: no network, an HTTP error, a full disk, a checksum or archive mismatch."""


class ChecksumError(DownloadError):
    """An archive whose SHA-256 or zip CRCs do not match, or whose members are unsafe or too large: refused, nothing
    unpacked."""


def archive_name(part: str) -> str:
    """The archive file name of a part (``3d_objects`` → ``bimacs_derived_data_3d_objects.zip``)."""
    if part == GROUND_TRUTH:
        return f"{GROUND_TRUTH_DIR}.zip"
    if part in MODALITIES:
        return f"{DERIVED_DIR}_{part}.zip"
    raise ValueError(f"unknown part {part!r}; expected one of {list(PARTS)}")


def archive_store(part: str) -> str:
    """The store folder an archive's files land in."""
    return GROUND_TRUTH_DIR if part == GROUND_TRUTH else DERIVED_DIR


def parse_parts(text: str | Iterable[str] | None) -> tuple[str, ...]:
    """``"3d_objects,ground_truth"`` (or a list) → validated parts, in the given order, without repeats."""
    if text is None:
        return DEFAULT_PARTS
    items = [p.strip() for p in text.split(",")] if isinstance(text, str) else [str(p).strip() for p in text]
    items = [p for p in items if p]
    if not items:
        raise DownloadError(f"no modalities given; expected a comma-separated list among {', '.join(PARTS)}")
    for p in items:
        if p not in PARTS:
            raise DownloadError(f"unknown modality {p!r}; expected a comma-separated list among {', '.join(PARTS)}")
    return tuple(dict.fromkeys(items))


def _url(base_url: str, name: str) -> str:
    return base_url.rstrip("/") + "/" + name


def sha256_file(path: str | os.PathLike) -> str:
    """Hex SHA-256 of a file, read in chunks."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


# --- state file --------------------------------------------------------------------------------------------------


def read_state(root: str | os.PathLike) -> dict:
    """The state file's content (``{"version": 1, "archives": {name: {...}}}``), empty when absent or unreadable."""
    path = Path(root, STATE_FILE)
    try:
        data = read_json_file(path, what="download state", max_bytes=MAX_STATE_BYTES)
    except ValueError:  # absent, not a regular file (a FIFO would block), too large or not JSON: start afresh
        return {"version": STATE_VERSION, "archives": {}}
    if not isinstance(data, dict) or not isinstance(data.get("archives"), dict):
        return {"version": STATE_VERSION, "archives": {}}
    return data


def _write_state(root: Path, state: dict) -> None:
    write_json_atomic(root / STATE_FILE, state, sort_keys=True)


# --- errors ------------------------------------------------------------------------------------------------------


def _is_disk_full(exc: OSError) -> bool:
    return exc.errno in (errno.ENOSPC, errno.EDQUOT)


def _disk_full(path: Path, exc: OSError | None = None, *, need: int | None = None, free: int | None = None):
    detail = f" ({exc.strerror})" if exc is not None and exc.strerror else ""
    sizes = f": {_mb(need)} needed, {_mb(free)} free" if need is not None and free is not None else ""
    return DownloadError(
        f"disk full writing {path}{detail}{sizes}; free some space (or choose another --root) and run the same "
        "command again: the partial download is kept and resumes"
    )


def _mb(n: int) -> str:
    return f"{n / 1e6:.1f} MB"


def _network_error(url: str, exc: BaseException) -> DownloadError:
    reason = getattr(exc, "reason", exc)
    return DownloadError(
        f"cannot reach {url} ({reason}); check the network connection, or pass --base-url URL for a mirror "
        "(a partial download is kept and resumes on the next run)"
    )


def _http_error(url: str, exc: urllib.error.HTTPError) -> DownloadError:
    hint = " (is --base-url right? the archive is not there)" if exc.code == 404 else ""
    return DownloadError(f"HTTP error {exc.code} {exc.reason} for {url}{hint}")


# --- one transfer ------------------------------------------------------------------------------------------------


class _Interrupted(Exception):
    """A transfer that ended before the announced size (the connection dropped or timed out)."""


@dataclass
class ArchiveResult:
    """What :func:`download` did for one archive."""

    part: str
    name: str
    action: str  # "skipped" (already unpacked), "downloaded", "resumed"
    sha256: str = ""
    bytes: int = 0
    pinned: bool = False
    files: int = 0  # files unpacked
    requests: int = 0


def _content_range_start(value: str | None) -> int | None:
    # "bytes 100-199/200"
    if not value or not value.startswith("bytes "):
        return None
    span = value[6:].split("/", 1)[0]
    if span == "*":
        return None
    try:
        return int(span.split("-", 1)[0])
    except ValueError:
        return None


def _total_from_content_range(value: str | None) -> int | None:
    if not value or "/" not in value:
        return None
    total = value.rsplit("/", 1)[1]
    return int(total) if total.isdigit() else None


def _transfer(url: str, part_file: Path, *, timeout: float, progress: bool, desc: str, result: ArchiveResult) -> None:
    """One HTTP request: append to ``part_file`` from its current size (Range) until the end; raise on problems."""
    have = part_file.stat().st_size if part_file.exists() else 0
    request = urllib.request.Request(url, headers={"User-Agent": "bimanual-bench"})
    if have:
        request.add_header("Range", f"bytes={have}-")
    result.requests += 1
    try:
        response = urllib.request.urlopen(request, timeout=timeout)
    except urllib.error.HTTPError as exc:
        if exc.code == 416 and have:
            total = _total_from_content_range(exc.headers.get("Content-Range"))
            if total == have:
                return  # the partial file is already complete
            part_file.unlink()  # the file on the server changed: start again
            raise _Interrupted("the server refused to resume; starting again") from None
        raise _http_error(url, exc) from None
    except urllib.error.URLError as exc:
        raise _network_error(url, exc) from None
    except (OSError, http.client.HTTPException) as exc:
        raise _network_error(url, exc) from None
    with response:
        status = response.status
        length = response.headers.get("Content-Length")
        length = int(length) if length and length.isdigit() else None
        if status == 206:
            start = _content_range_start(response.headers.get("Content-Range"))
            if start != have:
                raise DownloadError(f"{url}: the server resumed at byte {start}, expected {have}")
            mode = "ab"
            total = None if length is None else have + length
        else:  # 200: the whole file (the server ignored the Range header)
            have = 0
            mode = "wb"
            total = length
        if total is not None:
            free = shutil.disk_usage(part_file.parent).free
            if total - have > free:
                raise _disk_full(part_file, need=total - have, free=free)
        received = have
        with (
            open(part_file, mode) as out,
            tqdm(
                total=total,
                initial=have,
                desc=desc,
                unit="B",
                unit_scale=True,
                unit_divisor=1024,
                disable=not progress,
                leave=True,
            ) as bar,
        ):
            while True:
                try:
                    block = response.read(CHUNK)
                except (OSError, http.client.HTTPException) as exc:
                    if isinstance(exc, OSError) and _is_disk_full(exc):
                        raise
                    raise _Interrupted(f"connection lost after {received} bytes ({exc})") from None
                if not block:
                    break
                try:
                    out.write(block)
                except OSError as exc:
                    if _is_disk_full(exc):
                        raise _disk_full(part_file, exc) from None
                    raise
                received += len(block)
                bar.update(len(block))
        if total is not None and received < total:
            raise _Interrupted(f"transfer cut short after {received} of {total} bytes")


def _fetch(
    url: str,
    part_file: Path,
    *,
    retries: int,
    timeout: float,
    progress: bool,
    desc: str,
    result: ArchiveResult,
    sleep: Callable[[float], None],
) -> None:
    attempt = 0
    while True:
        try:
            _transfer(url, part_file, timeout=timeout, progress=progress, desc=desc, result=result)
            return
        except _Interrupted as exc:
            attempt += 1
            if attempt > retries:
                have = part_file.stat().st_size if part_file.exists() else 0
                raise DownloadError(
                    f"{url}: {exc}; {have} bytes kept in {part_file}: run the same command again to resume"
                ) from None
            if progress:
                tqdm.write(f"{desc}: {exc}; resuming (try {attempt} of {retries})")
            sleep(min(2.0**attempt, 30.0) if attempt > 1 else 0.0)


# --- unpacking ---------------------------------------------------------------------------------------------------


def _member_problem(info: zipfile.ZipInfo, store: str) -> str | None:
    """Why one member may not be unpacked (an unsafe path, or a name that would break the root), else None."""
    p = PurePosixPath(info.filename)
    if p.is_absolute() or ".." in p.parts or "\\" in info.filename:
        return f"unsafe member path {info.filename!r}"
    top = p.parts[0] if p.parts else ""
    if top in (STATE_FILE, DOWNLOAD_DIR):
        return f"member {info.filename!r} would replace the downloader's own {top}"
    if len(p.parts) == 1 and not info.is_dir() and _target_store(top, store).split("/")[0] in _STORES:
        return f"member {info.filename!r} is a file where the store folder {_target_store(top, store)}/ goes"
    return None


def _check_archive(path: Path, name: str, store: str, *, pinned: bool) -> list[zipfile.ZipInfo]:
    """Every member's path safe, its total size bounded, every CRC checked; raises :class:`ChecksumError` otherwise.

    Sizes come from the zip's central directory (what :mod:`zipfile` extracts is cut at each member's declared
    size), so they are checked before anything is decompressed: without a pinned SHA-256 the members may add up
    to at most :data:`MAX_UNPACK_RATIO` times the archive's size, and never to more than the free disk space.
    """
    try:
        with zipfile.ZipFile(path) as z:
            infos = z.infolist()
            for info in infos:
                problem = _member_problem(info, store)
                if problem:
                    raise ChecksumError(f"{name}: {problem}; refused, nothing unpacked")
            _check_unpacked_size(path, name, infos, pinned=pinned)
            bad = z.testzip()
    except (zipfile.BadZipFile, zipfile.LargeZipFile, EOFError, ValueError) as exc:
        raise ChecksumError(f"{name}: not a valid zip archive ({exc}); refused, nothing unpacked") from None
    except (
        OSError,
        RuntimeError,
        NotImplementedError,
        zlib.error,
    ) as exc:  # a corrupt stream can fail inside zlib or with a CRC message
        raise ChecksumError(f"{name}: damaged zip archive ({exc}); refused, nothing unpacked") from None
    if bad is not None:
        raise ChecksumError(f"{name}: member {bad} fails its CRC check (a damaged archive); refused, nothing unpacked")
    return infos


def _check_unpacked_size(path: Path, name: str, infos: list[zipfile.ZipInfo], *, pinned: bool) -> None:
    total = sum(i.file_size for i in infos)
    size = path.stat().st_size
    if not pinned and total > MAX_UNPACK_RATIO * max(size, 1):
        raise ChecksumError(
            f"{name}: its members unpack to {_mb(total)}, over {MAX_UNPACK_RATIO}x the archive's {_mb(size)} "
            "(archives of JSON files unpack to far less); refused as a likely zip bomb, nothing unpacked. "
            "If the archive is genuine, pin its SHA-256 with --sha256"
        )
    free = shutil.disk_usage(path.parent).free
    if total > free:
        raise _disk_full(path.parent, need=total, free=free)


def _blocking_file(root: Path, rel: str) -> Path | None:
    """The first path of ``root/rel`` and its parents below ``root`` that exists and is not a folder."""
    p = root
    for part in PurePosixPath(rel).parts:
        p = p / part
        if p.exists() and not p.is_dir():
            return p
        if not p.exists():
            return None
    return None


def _target_store(top: str, store: str) -> str:
    """The store folder an archive's top-level folder merges into."""
    if top in _STORES or top == CAM_NORM_FILE:
        return top
    for s in sorted(_STORES, key=len, reverse=True):
        if top.startswith(s):  # "bimacs_derived_data_3d_objects" -> "bimacs_derived_data"
            return s
    if top.startswith("subject_"):  # an archive of recordings without the store folder
        return store + "/" + top
    return top


def _in_the_way(name: str, path: Path, exc: OSError | None = None) -> DownloadError:
    if exc is not None and exc.errno not in (errno.EEXIST, errno.ENOTDIR, errno.EISDIR):
        return DownloadError(f"{name}: cannot unpack into {path} ({exc.strerror or exc})")
    return DownloadError(
        f"{name}: cannot unpack into {path}: a file stands where a folder goes (or the reverse); move it away and "
        "run the same command again (the archive is kept until it is unpacked)"
    )


def _unpack(path: Path, root: Path, store: str, name: str, *, pinned: bool = False) -> int:
    infos = _check_archive(path, name, store, pinned=pinned)
    for top in sorted({PurePosixPath(i.filename).parts[0] for i in infos if len(PurePosixPath(i.filename).parts) > 1}):
        blocking = _blocking_file(root, _target_store(top, store))
        if blocking is not None:
            raise _in_the_way(name, blocking)
    staging = Path(tempfile.mkdtemp(prefix=f".{name}.unpack-", dir=root))
    try:
        try:
            with zipfile.ZipFile(path) as z:
                z.extractall(staging, members=infos)
        except OSError as exc:
            if _is_disk_full(exc):
                raise _disk_full(staging, exc) from None
            raise
        moved = 0
        for top in sorted(os.listdir(staging)):
            target_top = root / _target_store(top, store)
            src_top = staging / top
            try:
                if src_top.is_file():
                    target_top.parent.mkdir(parents=True, exist_ok=True)
                    os.replace(src_top, target_top)
                    moved += 1
                    continue
                for dirpath, _, filenames in os.walk(src_top):
                    rel = Path(dirpath).relative_to(src_top)
                    dest = target_top / rel
                    dest.mkdir(parents=True, exist_ok=True)
                    for f in filenames:
                        os.replace(Path(dirpath, f), dest / f)
                        moved += 1
            except OSError as exc:
                if _is_disk_full(exc):
                    raise _disk_full(target_top, exc) from None
                raise _in_the_way(name, Path(exc.filename or target_top), exc) from None
        return moved
    finally:
        shutil.rmtree(staging, ignore_errors=True)


# --- the whole download ------------------------------------------------------------------------------------------


@dataclass
class DownloadReport:
    """What :func:`download` did: one :class:`ArchiveResult` per archive, in order."""

    root: Path
    archives: list[ArchiveResult] = field(default_factory=list)

    @property
    def downloaded(self) -> list[ArchiveResult]:
        return [a for a in self.archives if a.action != "skipped"]

    def summary(self) -> str:
        lines = []
        for a in self.archives:
            if a.action == "skipped":
                lines.append(f"{a.name}: already downloaded and unpacked (sha256 {a.sha256[:16]}…), nothing to do")
            else:
                check = "matches the pinned value" if a.pinned else "recorded (no pinned value configured)"
                lines.append(
                    f"{a.name}: {a.action}, {_mb(a.bytes)}, sha256 {a.sha256} {check}; {a.files} files unpacked"
                )
        lines.append(f"dataset root: {self.root} (state in {self.root / STATE_FILE})")
        return "\n".join(lines)


def _make_root(root: Path) -> None:
    """Create ``root`` and its download folder; a :class:`DownloadError` saying why not (a full disk named)."""
    try:
        root.mkdir(parents=True, exist_ok=True)
        (root / DOWNLOAD_DIR).mkdir(exist_ok=True)
    except OSError as exc:
        if _is_disk_full(exc):
            raise _disk_full(root, exc) from None
        raise DownloadError(f"cannot create the dataset root {root}: {exc.strerror or exc}") from None


def _checked_sha256(final: Path, name: str, pin: str | None, recorded: str | None) -> str:
    """The SHA-256 of a downloaded archive, checked against its pin (or the one an earlier download recorded): on a
    mismatch the file is deleted and :class:`ChecksumError` says what to do."""
    seen = sha256_file(final)
    expected = pin or recorded
    if expected and seen != expected:
        final.unlink()
        source = "pinned" if pin else f"recorded in {STATE_FILE} by an earlier download"
        raise ChecksumError(
            f"{name}: SHA-256 mismatch: got {seen}, expected {expected} ({source}); the file was deleted and "
            "nothing was unpacked. Run again to download it afresh; if the site's hash changed, pass the new "
            "one with --sha256"
        )
    return seen


def download(
    root: str | os.PathLike,
    parts: Iterable[str] | str | None = None,
    *,
    base_url: str = DEFAULT_BASE_URL,
    sha256: Mapping[str, str] | None = None,
    retries: int = 3,
    timeout: float = 60.0,
    progress: bool = True,
    keep_archives: bool = False,
    sleep: Callable[[float], None] = time.sleep,
) -> DownloadReport:
    """Download, verify and unpack the archives of ``parts`` (default :data:`DEFAULT_PARTS`) into ``root``.

    ``sha256`` maps an archive name (``bimacs_derived_data_3d_objects.zip``) or a part (``3d_objects``) to its pinned
    hex SHA-256. See the module docstring for the steps; raises :class:`DownloadError` (or its
    :class:`ChecksumError`) with a message saying what to do.
    """
    parts = parse_parts(parts)
    root = Path(root)
    _make_root(root)
    pins = {archive_name(k) if k in PARTS else k: str(v).strip().lower() for k, v in (sha256 or {}).items()}
    state = read_state(root)
    report = DownloadReport(root=root)
    for part in parts:
        name = archive_name(part)
        store = archive_store(part)
        url = _url(base_url, name)
        entry = state["archives"].get(name, {})
        pin = pins.get(name)
        result = ArchiveResult(part=part, name=name, action="downloaded", pinned=pin is not None)
        if entry.get("unpacked") and (root / store).is_dir() and (pin is None or entry.get("sha256") == pin):
            result.action, result.sha256, result.bytes = "skipped", entry.get("sha256", ""), entry.get("bytes", 0)
            report.archives.append(result)
            if progress:
                tqdm.write(f"{name}: already downloaded and unpacked, skipping")
            continue
        final = root / DOWNLOAD_DIR / name
        part_file = root / DOWNLOAD_DIR / (name + ".part")
        if not final.exists():
            if part_file.exists() and part_file.stat().st_size:
                result.action = "resumed"
            fetch = {"retries": retries, "timeout": timeout, "progress": progress, "sleep": sleep}
            _fetch(url, part_file, desc=name, result=result, **fetch)
            os.replace(part_file, final)
        seen = _checked_sha256(final, name, pin, entry.get("sha256"))
        try:
            files = _unpack(final, root, store, name, pinned=pin is not None)
        except ChecksumError:
            final.unlink(missing_ok=True)
            raise
        result.sha256, result.bytes, result.files = seen, final.stat().st_size, files
        state["archives"][name] = {
            "url": url,
            "bytes": result.bytes,
            "sha256": seen,
            "pinned": pin is not None,
            "unpacked": True,
            "files": files,
        }
        state["version"] = STATE_VERSION
        _write_state(root, state)
        if not keep_archives:
            final.unlink()
        report.archives.append(result)
    with contextlib.suppress(OSError):
        (root / DOWNLOAD_DIR).rmdir()  # only when empty
    return report


__all__ = [
    "DEFAULT_BASE_URL",
    "DEFAULT_PARTS",
    "PARTS",
    "STATE_FILE",
    "ArchiveResult",
    "ChecksumError",
    "DownloadError",
    "DownloadReport",
    "archive_name",
    "download",
    "parse_parts",
    "read_state",
    "sha256_file",
]
