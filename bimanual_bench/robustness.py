"""The robustness track's predictions file: the top-1 action of every frame and hand, per cell, in one ``.npz``.

Arrays of format ``bimanual-bench-robustness/1`` (``R`` recordings, ``F`` frames in all, ``C`` cells)::

    format       str     "bimanual-bench-robustness/1"
    dataset      str     the base dataset id, e.g. "bimacs-sim-v2"
    content_hash str     the base dataset's content hash
    keys         str     [R]  every recording of the base dataset, in its order
    num_frames   int64   [R]  their frame counts
    cells        str     [C]  cell names (:data:`bimanual_bench.scoring.robustness.ALL_CELLS`)
    cell_hashes  str     [C]  the content hash of each cell's dataset (the corrupted set; clean: the base's)
    top1         uint8   [C, F, 2]  top-1 action per frame of the recordings in order, right hand then left

The track's metrics depend on the top-1 action only (:mod:`bimanual_bench.scoring.robustness`), so that is all a
cell keeps: about 32 kB compressed per cell of ``bimacs-sim-v2``. A run writes one file per cell (resumable);
:func:`merge` makes the one file an entry stores. Files are read with bounded sizes and every field checked against
the base dataset; a problem names the file and the field.
"""

from __future__ import annotations

import io
import zipfile
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .atomic import write_bytes_atomic
from .errors import BimanualBenchError
from .jsonread import open_regular_file
from .registry import DatasetError
from .scoring.framewise import top1 as top1_of
from .scoring.robustness import ALL_CELLS, CLEAN, cell_name, cell_scores, parse_cell
from .vocab import NUM_ACTIONS

FORMAT = "bimanual-bench-robustness/1"
ARRAYS = ("format", "dataset", "content_hash", "keys", "num_frames", "cells", "cell_hashes", "top1")
MAX_FILE_BYTES = 64 * 1024 * 1024


class RobustnessError(BimanualBenchError, ValueError):
    """A robustness predictions file that cannot be used; the message names the file and the field."""


@dataclass(frozen=True, eq=False)
class RobustnessPredictions:
    """Top-1 actions ``[F, 2]`` per cell over every recording of a base dataset (see the module docstring)."""

    dataset: str
    content_hash: str
    keys: tuple[str, ...]
    num_frames: np.ndarray
    cells: dict[str, tuple[str, np.ndarray]]
    """cell name -> (that cell's dataset content hash, top-1 ``uint8 [F, 2]``)."""

    def top1(self, cell: str) -> dict[str, np.ndarray]:
        """Recording key -> top-1 actions ``[T, 2]`` of one cell."""
        actions = self.cells[cell][1]
        bounds = np.concatenate([[0], np.cumsum(self.num_frames)])
        return {k: actions[a:b] for k, a, b in zip(self.keys, bounds[:-1], bounds[1:])}

    def scores(self, dataset) -> dict[str, dict[str, float]]:
        """Every cell's figures (:func:`~bimanual_bench.scoring.robustness.cell_scores`) against ``dataset``'s
        labels, in :data:`ALL_CELLS` order."""
        check_base(self, dataset, where="robustness predictions")
        return {c: cell_scores(dataset, self.top1(c)) for c in _ordered(self.cells)}

    def arrays(self) -> dict[str, np.ndarray]:
        names = _ordered(self.cells)
        return {
            "format": np.array(FORMAT),
            "dataset": np.array(self.dataset),
            "content_hash": np.array(self.content_hash),
            "keys": np.array(self.keys),
            "num_frames": np.asarray(self.num_frames, dtype=np.int64),
            "cells": np.array(names),
            "cell_hashes": np.array([self.cells[c][0] for c in names]),
            "top1": np.stack([self.cells[c][1] for c in names]).astype(np.uint8),
        }

    def to_bytes(self) -> bytes:
        buf = io.BytesIO()
        np.savez_compressed(buf, **self.arrays())
        return buf.getvalue()


def _ordered(cells: Iterable[str]) -> list[str]:
    have = set(cells)
    return [c for c in ALL_CELLS if c in have]


def base_hash(dataset) -> str:
    """The content hash of the base (uncorrupted) dataset of ``dataset``: its own, or its id's pinned one."""
    if dataset.corruption is None:
        return dataset.content_hash
    if dataset.spec is None or dataset.spec.content_hash is None:
        raise DatasetError(f"{dataset.id}: corrupted, and its base content hash is not pinned in the registry")
    return dataset.spec.content_hash


def check_base(rp: RobustnessPredictions, dataset, *, where: str) -> None:
    """That ``rp`` covers exactly the base dataset of ``dataset`` (id, content hash, keys, frame counts)."""
    if rp.dataset != dataset.id:
        raise RobustnessError(f"{where}: dataset {rp.dataset!r}, expected {dataset.id!r}")
    if rp.content_hash != base_hash(dataset):
        raise RobustnessError(f"{where}: content_hash {rp.content_hash[:16]}… is not {dataset.id}'s")
    if tuple(rp.keys) != tuple(dataset.keys):
        raise RobustnessError(f"{where}: keys are not the {len(dataset)} recordings of {dataset.id} in order")
    if not np.array_equal(rp.num_frames, dataset.num_frames):
        bad = int(np.flatnonzero(np.asarray(rp.num_frames) != dataset.num_frames)[0])
        raise RobustnessError(
            f"{where}: num_frames of {rp.keys[bad]} is {rp.num_frames[bad]}, expected {dataset.num_frames[bad]}"
        )


def from_predictions(predictions: Mapping[str, np.ndarray], dataset) -> RobustnessPredictions:
    """The one-cell file of scores ``[T, 2, 14]`` (or top-1 ids ``[T, 2]``) for every recording of ``dataset``: a
    corrupted dataset's cell, or the clean one (ties of the scores go to the lower action id)."""
    cell = CLEAN if dataset.corruption is None else cell_name(*dataset.corruption)
    parts = []
    for key in dataset.keys:
        if key not in predictions:
            raise RobustnessError(f"cell {cell}: no predictions for recording {key!r}")
        p = np.asarray(predictions[key])
        n = dataset[key].num_frames
        if p.shape == (n, 2, NUM_ACTIONS):
            if not np.isfinite(p).all():
                raise RobustnessError(f"cell {cell}: {key}: NaN or infinite scores")
            p = top1_of(p.reshape(-1, NUM_ACTIONS)).reshape(n, 2)
        elif p.shape != (n, 2) or not np.issubdtype(p.dtype, np.integer):
            raise RobustnessError(f"cell {cell}: {key}: shape {p.shape}, expected ({n}, 2, {NUM_ACTIONS}) or ({n}, 2)")
        if p.min(initial=0) < 0 or p.max(initial=0) >= NUM_ACTIONS:
            raise RobustnessError(f"cell {cell}: {key}: action ids outside 0..{NUM_ACTIONS - 1}")
        parts.append(p.astype(np.uint8))
    actions = np.concatenate(parts) if parts else np.zeros((0, 2), np.uint8)
    return RobustnessPredictions(
        dataset.id, base_hash(dataset), tuple(dataset.keys), dataset.num_frames, {cell: (dataset.content_hash, actions)}
    )


def merge(parts: Sequence[RobustnessPredictions]) -> RobustnessPredictions:
    """One file of the cells of ``parts`` (same base dataset; a cell twice is an error)."""
    if not parts:
        raise RobustnessError("no robustness predictions to merge")
    first, cells = parts[0], {}
    for p in parts:
        if (p.dataset, p.content_hash, tuple(p.keys)) != (first.dataset, first.content_hash, tuple(first.keys)):
            raise RobustnessError(f"robustness predictions of different datasets: {p.dataset} and {first.dataset}")
        for c, v in p.cells.items():
            if c in cells:
                raise RobustnessError(f"cell {c} given twice")
            cells[c] = v
    return RobustnessPredictions(first.dataset, first.content_hash, first.keys, first.num_frames, cells)


def save(path: str | Path, rp: RobustnessPredictions) -> Path:
    """Write ``rp`` to ``path`` atomically."""
    path = Path(path)
    write_bytes_atomic(path, rp.to_bytes())
    return path


def _text(arrays, name: str, where: str) -> str:
    v = arrays[name]
    if v.shape != () or v.dtype.kind != "U":
        raise RobustnessError(f"{where}: '{name}' must be one string, got {v.dtype} {v.shape}")
    return str(v)


def load(path: str | Path, *, max_bytes: int = MAX_FILE_BYTES) -> RobustnessPredictions:
    """Read a robustness predictions file, checking every field's type and shape (not yet against a dataset:
    :func:`check_base`)."""
    return parse(read_bytes(path, max_bytes=max_bytes), where=str(path), max_bytes=max_bytes)


def read_bytes(path: str | Path, *, max_bytes: int = MAX_FILE_BYTES) -> bytes:
    """A robustness file's bytes, refused when it is not a regular file or larger than ``max_bytes``."""
    with open_regular_file(path, what="robustness predictions", error=RobustnessError) as fh:
        raw = fh.read(max_bytes + 1)
    if len(raw) > max_bytes:
        raise RobustnessError(f"{path}: larger than {max_bytes / 1e6:.0f} MB")
    return raw


def parse(raw: bytes, *, where: str, max_bytes: int = MAX_FILE_BYTES) -> RobustnessPredictions:
    """A robustness file from its bytes (:func:`load`; ``where`` names it in errors)."""
    try:
        with zipfile.ZipFile(io.BytesIO(raw)) as zf:
            if sum(i.file_size for i in zf.infolist()) > 16 * max_bytes:
                raise RobustnessError(f"{where}: inflates to more than {16 * max_bytes / 1e6:.0f} MB")
        with np.load(io.BytesIO(raw), allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
    except RobustnessError:
        raise
    except Exception as exc:
        raise RobustnessError(f"{where}: not a robustness predictions .npz ({type(exc).__name__}: {exc})") from None
    missing = [a for a in ARRAYS if a not in arrays]
    extra = [a for a in arrays if a not in ARRAYS]
    if missing or extra:
        raise RobustnessError(f"{where}: arrays missing {missing}, unexpected {extra}; expected {list(ARRAYS)}")
    if _text(arrays, "format", where) != FORMAT:
        raise RobustnessError(f"{where}: format {str(arrays['format'])!r}, expected {FORMAT!r}")
    keys, frames, cells, hashes, top1 = (arrays[a] for a in ("keys", "num_frames", "cells", "cell_hashes", "top1"))
    for name, v in (("keys", keys), ("cells", cells), ("cell_hashes", hashes)):
        if v.ndim != 1 or (v.size and v.dtype.kind != "U"):
            raise RobustnessError(f"{where}: '{name}' must be a 1-D array of strings, got {v.dtype} {v.shape}")
    if frames.shape != keys.shape or frames.dtype.kind not in "iu" or (frames.size and frames.min() < 1):
        raise RobustnessError(f"{where}: 'num_frames' must be one positive int per key")
    total = int(frames.sum())
    if top1.dtype != np.uint8 or top1.shape != (len(cells), total, 2):
        raise RobustnessError(
            f"{where}: 'top1' is {top1.dtype} {top1.shape}, expected uint8 ({len(cells)}, {total}, 2)"
        )
    if top1.size and top1.max() >= NUM_ACTIONS:
        raise RobustnessError(f"{where}: 'top1' holds action ids above {NUM_ACTIONS - 1}")
    if hashes.shape != cells.shape:
        raise RobustnessError(f"{where}: 'cell_hashes' must have one hash per cell")
    names = [str(c) for c in cells]
    for c in names:
        try:
            parse_cell(c)
        except BimanualBenchError as exc:
            raise RobustnessError(f"{where}: {exc}") from None
    if len(set(names)) != len(names):
        raise RobustnessError(f"{where}: a cell appears twice in 'cells'")
    return RobustnessPredictions(
        _text(arrays, "dataset", where),
        _text(arrays, "content_hash", where),
        tuple(str(k) for k in keys),
        frames.astype(np.int64),
        {c: (str(h), top1[i]) for i, (c, h) in enumerate(zip(names, hashes))},
    )


def load_folder(folder: str | Path) -> RobustnessPredictions:
    """Every ``*.npz`` of a folder (a run's one file per cell), merged."""
    folder = Path(folder)
    if not folder.is_dir():
        raise RobustnessError(f"{folder}: not a folder of robustness predictions")
    paths = sorted(folder.glob("*.npz"))
    if not paths:
        raise RobustnessError(f"{folder}: no robustness predictions (*.npz) in it")
    return merge([load(p) for p in paths])


def cell_file(folder: str | Path, cell: str) -> Path:
    """Where a run keeps one cell's file: ``<folder>/<corruption>_s<k>.npz`` (``clean.npz``)."""
    parse_cell(cell)
    return Path(folder) / (cell.replace("/", "_") + ".npz")


__all__ = [
    "FORMAT",
    "RobustnessError",
    "RobustnessPredictions",
    "base_hash",
    "cell_file",
    "check_base",
    "from_predictions",
    "load",
    "load_folder",
    "merge",
    "parse",
    "read_bytes",
    "save",
]
