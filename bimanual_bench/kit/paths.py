"""Where things are in a KIT Bimanual Actions folder.

A dataset root merges the four published stores::

    <root>/bimacs_rgbd_data/<key>/{rgb,depth}/metadata.csv
    <root>/bimacs_rgbd_data/<key>/{rgb,depth}/chunk_<n // 100>/frame_<n>.png
    <root>/bimacs_rgbd_data_ground_truth/<subject>/<task>/take_<k>.json
    <root>/bimacs_derived_data/<key>/<modality>/frame_<n>.json
    <root>/bimacs_rgbd_data_cam_norm.json

where ``<key>`` is ``subject_<s>/<task>/take_<k>`` and frame numbers ``n`` start at 0, run to frameCount − 1 and are
**not** zero-padded (so they must be sorted numerically, never as strings).
"""

from __future__ import annotations

import os
import re
from pathlib import Path

from .. import vocab
from ..recording import parse_key
from .jsonfiles import KIND_BAD_VALUE, KIND_MISSING_FILE, kit_error

RGBD_DIR = "bimacs_rgbd_data"
GROUND_TRUTH_DIR = "bimacs_rgbd_data_ground_truth"
DERIVED_DIR = "bimacs_derived_data"
CAM_NORM_FILE = "bimacs_rgbd_data_cam_norm.json"
STORES: tuple[str, ...] = (RGBD_DIR, GROUND_TRUTH_DIR, DERIVED_DIR, CAM_NORM_FILE)
"""The four published stores, as they appear under a dataset root."""

MODALITIES: tuple[str, ...] = ("2d_objects", "3d_objects", "spatial_relations", "body_pose", "hand_pose")
"""The derived per-frame modalities (folder names under ``bimacs_derived_data/<key>/``)."""

STREAMS: tuple[str, ...] = ("rgb", "depth")
"""The two image streams of ``bimacs_rgbd_data/<key>/``."""

FRAMES_PER_CHUNK = 100
"""RGB-D frames per ``chunk_<i>`` folder (the ``framesPerChunk`` of ``metadata.csv``)."""

_FRAME_FILE = re.compile(r"^frame_(0|[1-9]\d*)\.json$")
_LOOSE_FRAME_FILE = re.compile(r"^frame_\d+\.json$")
_TAKE_FILE = re.compile(r"^(take_\d+)\.json$")


def check_key(key: str) -> tuple[int, str, int]:
    """:func:`~bimanual_bench.recording.parse_key`, raising :class:`KitFormatError` for a malformed key."""
    try:
        return parse_key(key)
    except ValueError as exc:
        raise kit_error(KIND_BAD_VALUE, str(exc)) from None


def _check_modality(modality: str) -> None:
    if modality not in MODALITIES:
        raise ValueError(f"unknown modality {modality!r}; expected one of {list(MODALITIES)}")


def _check_stream(stream: str) -> None:
    if stream not in STREAMS:
        raise ValueError(f"unknown stream {stream!r}; expected one of {list(STREAMS)}")


def derived_dir(root: str | os.PathLike, key: str, modality: str) -> Path:
    """``<root>/bimacs_derived_data/<key>/<modality>``."""
    check_key(key)
    _check_modality(modality)
    return Path(root, DERIVED_DIR, *key.split("/"), modality)


def frame_file_name(n: int) -> str:
    """``frame_<n>.json`` (unpadded)."""
    if not isinstance(n, int) or n < 0:
        raise ValueError(f"frame number must be a non-negative integer, got {n!r}")
    return f"frame_{n}.json"


def derived_frame_path(root: str | os.PathLike, key: str, modality: str, n: int) -> Path:
    """``<root>/bimacs_derived_data/<key>/<modality>/frame_<n>.json`` (unpadded frame number)."""
    return derived_dir(root, key, modality) / frame_file_name(n)


def rgbd_dir(root: str | os.PathLike, key: str, stream: str = "rgb") -> Path:
    """``<root>/bimacs_rgbd_data/<key>/<stream>`` for ``stream`` ``"rgb"`` or ``"depth"``."""
    check_key(key)
    _check_stream(stream)
    return Path(root, RGBD_DIR, *key.split("/"), stream)


def rgbd_frame_path(
    root: str | os.PathLike, key: str, stream: str, n: int, *, frames_per_chunk: int = FRAMES_PER_CHUNK
) -> Path:
    """``<root>/bimacs_rgbd_data/<key>/<stream>/chunk_<n // 100>/frame_<n>.png`` (frame numbers are global)."""
    if not isinstance(n, int) or n < 0:
        raise ValueError(f"frame number must be a non-negative integer, got {n!r}")
    return rgbd_dir(root, key, stream) / f"chunk_{n // frames_per_chunk}" / f"frame_{n}.png"


def rgb_frame_path(root: str | os.PathLike, key: str, n: int, *, frames_per_chunk: int = FRAMES_PER_CHUNK) -> Path:
    """The RGB PNG of frame ``n``."""
    return rgbd_frame_path(root, key, "rgb", n, frames_per_chunk=frames_per_chunk)


def depth_frame_path(root: str | os.PathLike, key: str, n: int, *, frames_per_chunk: int = FRAMES_PER_CHUNK) -> Path:
    """The depth PNG of frame ``n``."""
    return rgbd_frame_path(root, key, "depth", n, frames_per_chunk=frames_per_chunk)


def metadata_path(root: str | os.PathLike, key: str, stream: str = "rgb") -> Path:
    """``<root>/bimacs_rgbd_data/<key>/<stream>/metadata.csv``."""
    return rgbd_dir(root, key, stream) / "metadata.csv"


def ground_truth_path(root: str | os.PathLike, key: str) -> Path:
    """``<root>/bimacs_rgbd_data_ground_truth/<subject>/<task>/take_<k>.json``."""
    check_key(key)
    subject, task, take = key.split("/")
    return Path(root, GROUND_TRUTH_DIR, subject, task, f"{take}.json")


def cam_norm_path(root: str | os.PathLike) -> Path:
    """``<root>/bimacs_rgbd_data_cam_norm.json``."""
    return Path(root, CAM_NORM_FILE)


def _sort_key(key: str) -> tuple[int, int, int]:
    subject, task, take = parse_key(key)
    return subject, vocab.TASK_ID[task], take


def _subdirs(path: Path) -> list[str]:
    try:
        with os.scandir(path) as it:
            return [e.name for e in it if e.is_dir()]
    except (FileNotFoundError, NotADirectoryError):
        return []


def _is_key(key: str) -> bool:
    try:
        parse_key(key)
    except ValueError:
        return False
    return True


def list_recordings(root: str | os.PathLike, *, modality: str | None = None) -> list[str]:
    """Keys of the recordings present under ``root``, sorted by (subject, task id, take).

    Without ``modality``: every recording found in any store (derived data, ground truth or RGB-D). With a derived
    ``modality`` (e.g. ``"3d_objects"``): only recordings that have that modality's folder. Folders whose names are
    not recording keys are ignored.
    """
    root = Path(root)
    if modality is not None:
        _check_modality(modality)
    keys: set[str] = set()
    stores = (DERIVED_DIR,) if modality is not None else (DERIVED_DIR, RGBD_DIR)
    for store in stores:
        for subject in _subdirs(root / store):
            for task in _subdirs(root / store / subject):
                for take in _subdirs(root / store / subject / task):
                    key = f"{subject}/{task}/{take}"
                    if not _is_key(key):
                        continue
                    if modality is None or (root / store / subject / task / take / modality).is_dir():
                        keys.add(key)
    if modality is None:
        gt = root / GROUND_TRUTH_DIR
        for subject in _subdirs(gt):
            for task in _subdirs(gt / subject):
                try:
                    names = os.listdir(gt / subject / task)
                except (FileNotFoundError, NotADirectoryError):
                    continue
                for name in names:
                    m = _TAKE_FILE.match(name)
                    if m and _is_key(f"{subject}/{task}/{m.group(1)}"):
                        keys.add(f"{subject}/{task}/{m.group(1)}")
    return sorted(keys, key=_sort_key)


def list_frames(root: str | os.PathLike, key: str, modality: str) -> list[int]:
    """Frame numbers of a recording's derived ``modality``, sorted numerically.

    Raises :class:`KitFormatError` when the folder is missing or holds a zero-padded frame file name (the dataset
    never pads, so ``frame_007.json`` would silently shadow frame 7). Other files are ignored.
    """
    folder = derived_dir(root, key, modality)
    try:
        with os.scandir(folder) as it:
            names = [e.name for e in it]
    except (FileNotFoundError, NotADirectoryError):
        raise kit_error(KIND_MISSING_FILE, f"missing {modality} folder", file=folder) from None
    frames = []
    for name in names:
        m = _FRAME_FILE.match(name)
        if m:
            frames.append(int(m.group(1)))
        elif _LOOSE_FRAME_FILE.match(name):
            raise kit_error(
                KIND_BAD_VALUE,
                f"zero-padded frame file name {name!r}; expected 'frame_<n>.json' with an unpadded n",
                file=folder / name,
            )
    frames.sort()
    return frames
