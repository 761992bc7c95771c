"""The array cache: many recordings as one flat ``.npz`` file, written atomically, checked on every load.

A dataset's recordings are packed into a few concatenated arrays (no per-recording files, no pickles) plus a JSON
header that holds the keys, instance names, raw label key frames and metadata. The header records the cache format
version and a SHA-256 *content hash* of every array and of the header's content; a load recomputes it, so a
truncated, corrupted, stale or foreign file is detected (and the caller rebuilds it) instead of being used. A write
also removes the temporary files that earlier writes of the same file left when killed (:mod:`.atomic`; those of a
build still running are kept, so concurrent builds stay correct).

The cache folder is ``$BIMANUAL_BENCH_CACHE`` if set, else ``~/.cache/bimanual-bench``.
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from .atomic import atomic_write
from .errors import BimanualBenchError
from .jsonread import open_regular_file
from .recording import ARRAY_FIELDS, Recording, SkippedFrame

FORMAT_VERSION = 1
CACHE_ENV = "BIMANUAL_BENCH_CACHE"

_ARRAYS = ("fps", "num_frames", "frame_counts", *ARRAY_FIELDS[1:])  # frame_offsets stored as frame_counts


class CacheError(BimanualBenchError):
    """A cache file that cannot be used (truncated, corrupted, stale or built for something else)."""


class CacheMismatchError(CacheError):
    """A valid cache file built for something else: its header's ``extra[field]`` is ``found``, not ``expected``."""

    def __init__(self, path: Path, field: str, found, expected) -> None:
        self.path, self.field, self.found, self.expected = Path(path), field, found, expected
        super().__init__(f"{path}: built for {field}={found!r}, expected {expected!r}")


def cache_dir() -> Path:
    """The cache folder (created on demand by writers, not here)."""
    env = os.environ.get(CACHE_ENV)
    return Path(env).expanduser() if env else Path.home() / ".cache" / "bimanual-bench"


def check_location(path: Path) -> None:
    """Refuse, before minutes of building, a cache file ``path`` that cannot be written: its folder
    (``$BIMANUAL_BENCH_CACHE``) a file, or the file's own place taken by a folder."""
    for folder in (path.parent, *path.parent.parents):
        if os.path.lexists(folder):
            if not folder.is_dir():
                raise CacheError(f"{folder}: not a folder; the dataset cache goes there (set {CACHE_ENV} to a folder)")
            break
    if path.is_dir():
        raise CacheError(f"{path}: a folder where the dataset cache file goes; remove it or set {CACHE_ENV}")


def _keyframes_json(kf: tuple | None):
    return None if kf is None else [list(kf[0]), list(kf[1])]


def pack(recordings: Sequence[Recording]) -> tuple[dict[str, np.ndarray], dict]:
    """Concatenate recordings into flat arrays and a JSON-able header (without its hash)."""
    arrays = {
        "fps": np.array([r.fps for r in recordings], dtype=np.float64),
        "num_frames": np.array([r.num_frames for r in recordings], dtype=np.int64),
        "frame_counts": np.concatenate([r.counts for r in recordings]).astype(np.int32),
        "class_ids": np.concatenate([r.class_ids for r in recordings]).astype(np.int8),
        "instance_ids": np.concatenate([r.instance_ids for r in recordings]).astype(np.int32),
        "boxes": np.concatenate([r.boxes for r in recordings]).astype(np.float64),
        "past_boxes": np.concatenate([r.past_boxes for r in recordings]).astype(np.float64),
        "certainties": np.concatenate([r.certainties for r in recordings]).astype(np.float64),
        "detector_class": np.concatenate([r.detector_class for r in recordings]).astype(np.int16),
        "colours": np.concatenate([r.colours for r in recordings]).astype(np.uint8),
        "relations": np.concatenate([r.relations for r in recordings]).astype(np.uint16),
        "labels": np.concatenate(
            [r.labels if r.labels is not None else np.full((2, r.num_frames), -1, np.int16) for r in recordings],
            axis=1,
        ).astype(np.int16),
    }
    header = {
        "format_version": FORMAT_VERSION,
        "recordings": [
            {
                "key": r.key,
                "instance_names": list(r.instance_names),
                "has_labels": r.labels is not None,
                "label_keyframes": _keyframes_json(r.label_keyframes),
                "metadata": r.metadata,
                "skipped": [[s.frame, s.file, s.reason] for s in r.skipped],
            }
            for r in recordings
        ],
    }
    return arrays, header


def content_hash(arrays: dict[str, np.ndarray], header: dict) -> str:
    """SHA-256 over every array (name, dtype, shape, bytes) and the header's recordings, hex."""
    h = hashlib.sha256()
    for name in _ARRAYS:
        a = np.ascontiguousarray(arrays[name])
        h.update(f"{name}:{a.dtype.str}:{a.shape};".encode())
        h.update(memoryview(a).cast("B"))
    h.update(json.dumps(header["recordings"], sort_keys=True, separators=(",", ":")).encode())
    return h.hexdigest()


def unpack(arrays: dict[str, np.ndarray], header: dict) -> list[Recording]:
    """Recordings (views into the flat arrays) from :func:`pack`'s output."""
    frames = arrays["num_frames"]
    frame_starts = np.r_[0, np.cumsum(frames)]
    counts = arrays["frame_counts"].astype(np.int64)
    node_starts = np.r_[0, np.cumsum(counts)]
    pair_starts = np.r_[0, np.cumsum(counts**2)]
    out = []
    for r, entry in enumerate(header["recordings"]):
        f0, f1 = int(frame_starts[r]), int(frame_starts[r + 1])
        m0, m1 = int(node_starts[f0]), int(node_starts[f1])
        p0, p1 = int(pair_starts[f0]), int(pair_starts[f1])
        kf = entry["label_keyframes"]
        out.append(
            Recording(
                key=entry["key"],
                fps=float(arrays["fps"][r]),
                frame_offsets=node_starts[f0 : f1 + 1] - m0,
                class_ids=arrays["class_ids"][m0:m1],
                instance_ids=arrays["instance_ids"][m0:m1],
                instance_names=tuple(entry["instance_names"]),
                boxes=arrays["boxes"][m0:m1],
                past_boxes=arrays["past_boxes"][m0:m1],
                certainties=arrays["certainties"][m0:m1],
                detector_class=arrays["detector_class"][m0:m1],
                colours=arrays["colours"][m0:m1],
                relations=arrays["relations"][p0:p1],
                labels=arrays["labels"][:, f0:f1] if entry["has_labels"] else None,
                label_keyframes=None if kf is None else (tuple(kf[0]), tuple(kf[1])),
                metadata=entry["metadata"],
                skipped=tuple(SkippedFrame(*s) for s in entry["skipped"]),
            )
        )
    return out


class PinMismatchError(CacheError):
    """Recordings that do not hash to the content hash they must have (:func:`write`'s ``pin``)."""

    def __init__(self, digest: str, pin: str):
        super().__init__(f"content hash {digest}, expected {pin}")
        self.digest, self.pin = digest, pin


def write(path: Path, recordings: Sequence[Recording], *, extra: dict | None = None, pin: str | None = None) -> str:
    """Write recordings to ``path`` atomically (temporary file, then rename); returns the content hash.

    ``pin``: the content hash the recordings must have; any other raises :class:`PinMismatchError`, nothing written.
    """
    arrays, header = pack(recordings)
    header["extra"] = extra or {}
    header["content_hash"] = content_hash(arrays, header)
    if pin is not None and header["content_hash"] != pin:
        raise PinMismatchError(header["content_hash"], pin)
    header_bytes = np.frombuffer(json.dumps(header).encode(), dtype=np.uint8)
    try:
        with atomic_write(path, clean_stale=True) as fh:  # also removes the temporary files of killed writers
            np.savez(fh, header=header_bytes, **arrays)
    except OSError as exc:  # a read-only or immutable folder, a full disk, a folder in the file's place
        raise CacheError(
            f"{path}: cannot write the dataset cache ({exc.strerror or exc}); set {CACHE_ENV} to a writable folder"
        ) from None
    return header["content_hash"]


def read(path: Path, *, expect: dict | None = None) -> tuple[list[Recording], str, dict]:
    """Load and verify a cache file: ``(recordings, content_hash, extra)``.

    ``expect`` holds ``extra`` header values that must match (e.g. the dataset id and generator version): a
    mismatch raises :class:`CacheMismatchError`; a header that is not a JSON object of the expected fields, a wrong
    format version, a missing array or a content hash that does not match raise :class:`CacheError`.
    """
    path = Path(path)
    if not os.path.lexists(path):
        raise FileNotFoundError(path)
    try:
        with (
            open_regular_file(path, what="cache", error=CacheError) as fh,
            np.load(fh, allow_pickle=False) as z,
        ):
            header = json.loads(z["header"].tobytes().decode())
            arrays = {name: z[name] for name in _ARRAYS}
    except (FileNotFoundError, CacheError):
        raise
    except Exception as exc:  # a truncated or foreign file fails in many ways
        raise CacheError(f"{path}: unreadable cache file ({type(exc).__name__}: {exc})") from exc
    if not isinstance(header, dict):
        raise CacheError(f"{path}: cache header is a JSON {type(header).__name__}, expected an object")
    if header.get("format_version") != FORMAT_VERSION:
        raise CacheError(f"{path}: cache format {header.get('format_version')!r}, expected {FORMAT_VERSION}")
    extra = header.get("extra", {})
    if not isinstance(extra, dict) or not isinstance(header.get("recordings"), list):
        raise CacheError(f"{path}: cache header without an 'extra' object and a 'recordings' list")
    for name, value in (expect or {}).items():
        if extra.get(name) != value:
            raise CacheMismatchError(path, name, extra.get(name), value)
    digest = content_hash(arrays, header)
    if digest != header.get("content_hash"):
        raise CacheError(f"{path}: content hash mismatch (file corrupted or modified)")
    try:
        recordings = unpack(arrays, header)
    except Exception as exc:  # a consistent hash over a header this module did not write
        raise CacheError(f"{path}: unreadable cache header ({type(exc).__name__}: {exc})") from exc
    return recordings, digest, extra
