"""The predictions files, their errors and their bounded readers: the format every layer above shares.

Two files hold predictions (recording key -> scores ``[T, 2, 14]``, row 0 = right hand, row 1 = left hand):

- **full scores**, one float32 array per test recording in a compressed ``.npz``, as ``evaluate(...).save`` writes
  (:func:`save_predictions` / :func:`load_predictions`); :func:`check_predictions` checks that they cover a
  dataset's test recordings with finite scores (:class:`PredictionsError` otherwise);
- the **compact** file of a submission: top-3 action ids per labelled frame and hand (:class:`CompactPredictions`),
  what a leaderboard entry keeps (:class:`SubmissionError` for anything that cannot enter a leaderboard).

The scorer (:mod:`bimanual_bench.scoring`), the runner (:mod:`bimanual_bench.evaluation`), the leaderboard and the
baselines' run folders all read them here; this module imports nothing of the package but the errors, the splits,
the vocabulary, the bounded reader (:mod:`bimanual_bench.jsonread`) and atomic writes (:mod:`bimanual_bench.atomic`).

Arrays of the compact format ``bimanual-bench-submission/1`` (``N`` rows, one per labelled test frame)::

    format        str   "bimanual-bench-submission/1"
    dataset       str   dataset id, e.g. "bimacs-sim-v2"
    content_hash  str   the dataset's content hash
    keys          str   [R]  recording keys
    recording     uint16 [N]  index into ``keys``
    frame         uint32 [N]  frame number within that recording
    top3          uint8  [N, 2, 3]  action ids, best first; hand 0 = right, 1 = left
      or scores   float16 [N, 2, 14]  full scores (higher = more likely); stored entries keep the top 3 only

A frame is *labelled* when at least one hand has a label; both hands are stored (the id of an unlabelled hand is
ignored by the scorer). Rows may come in any order; rows for unlabelled frames of test recordings are accepted and
dropped. Every labelled frame of the dataset version must appear exactly once.

**Bounded reading.** Before any data is decompressed, each member's ``.npy`` header (shape, dtype) and the archive's
uncompressed sizes are checked against the dataset (:func:`load_arrays`): no array may hold more values than one
per frame of the dataset allows (twice that, for a precise error on repeated rows), so a small file that declares
or inflates to a huge array is refused, naming it.

**Re-scoring top-3 predictions.** The official metrics depend on the scores only through the top-1 class (the
arg-max, ties to the lower action id; segmental F1 uses the top-1 sequence) and, for the top-3 rule, through which
classes are in the first three under every ordering of tied scores (:mod:`bimanual_bench.scoring.framewise`). The
scorer is therefore fed the reconstructed scores ``3, 2, 1`` for the submitted first, second and third action and
``0`` for the other eleven. A second or third place may be :data:`NO_ACTION` (255): no action is safely there,
because the scores tied across the third and fourth place; it gets no score, so the top-3 rule gives it no credit
(``255`` only in places 2 and 3, and a place after a ``255`` is ``255`` too). Full scores (float16 or an
``evaluate`` result) are reduced to their top 3 by that rule before storing (:func:`top3_from_scores`), so the
stored entry scores exactly as the submitted scores did.
"""

from __future__ import annotations

import io
import math
import zipfile
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import BinaryIO

import numpy as np

from .atomic import atomic_write
from .errors import BimanualBenchError
from .jsonread import open_regular_file
from .splits import FOLDS, check_fold
from .top3 import NO_ACTION, TOP_K, scores_from_top3, top3_from_scores
from .vocab import NUM_ACTIONS

FORMAT = "bimanual-bench-submission/1"
"""A second or third place of ``top3`` that holds no action: its class tied with one below the top 3."""
REQUIRED_ARRAYS = ("format", "dataset", "content_hash", "keys", "recording", "frame")


class PredictionsError(BimanualBenchError, ValueError):
    """Predictions that do not fit their dataset: a missing or unknown recording, a wrong shape, NaN scores."""


def check_predictions(predictions: Mapping[str, np.ndarray], dataset, folds: Iterable[int]) -> list[str]:
    """The test keys of ``folds``, after checking that ``predictions`` covers exactly them with valid scores."""
    folds = tuple(check_fold(f) for f in folds)
    if not folds:
        raise PredictionsError("no folds given")
    keys = [k for f in folds for k in dataset.fold(f).test]
    wanted = set(keys)
    for key in predictions:
        if key not in dataset:
            raise PredictionsError(f"predictions for {key!r}, which is not a recording of {dataset.id}")
        if key not in wanted:
            raise PredictionsError(f"predictions for {key!r}, which is not a test recording of folds {list(folds)}")
    missing = [k for k in keys if k not in predictions]
    if missing:
        covered = [f for f in folds if all(k in predictions for k in dataset.fold(f).test)]
        hint = (
            f"; the predictions cover fold(s) {covered} only: score those (--folds {','.join(map(str, covered))}, "
            f"or folds={covered})"
            if covered
            else ""
        )
        fold = next(f for f in folds if missing[0] in dataset.fold(f).test)
        raise PredictionsError(
            f"no predictions for recording {missing[0]} (test subject of fold {fold}; {len(missing)} test "
            f"recording(s) of folds {list(folds)} missing){hint}"
        )
    for key in keys:
        scores = np.asarray(predictions[key])
        n = dataset[key].num_frames
        if scores.shape != (n, 2, NUM_ACTIONS):
            raise PredictionsError(f"{key}: scores have shape {scores.shape}, expected ({n}, 2, {NUM_ACTIONS})")
        if not np.issubdtype(scores.dtype, np.floating):
            raise PredictionsError(f"{key}: scores must be floating point, got {scores.dtype}")
        bad = ~np.isfinite(scores).all(axis=(1, 2))
        if bad.any():
            raise PredictionsError(f"{key}: NaN or infinite scores at frame {int(np.argmax(bad))}")
        if dataset[key].labels is None:
            raise PredictionsError(f"{key}: the dataset has no labels for this recording")
    return keys


def save_predictions(path: str | Path, predictions: dict[str, np.ndarray]) -> Path:
    """Write predictions (key → scores ``[T, 2, 14]``) to a compressed ``.npz``, atomically (a reader never sees a
    partial file; :mod:`bimanual_bench.atomic`; its folder is created); float32 is kept as is."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_write(path) as fh:
        np.savez_compressed(fh, **{k: np.asarray(v, dtype=np.float32) for k, v in predictions.items()})
    return path


def load_predictions(path: str | Path) -> dict[str, np.ndarray]:
    """Read predictions written by :func:`save_predictions`; a damaged file raises :class:`PredictionsError`."""
    path = Path(path)
    try:
        with (
            open_regular_file(path, what="predictions .npz", error=PredictionsError) as fh,
            np.load(fh, allow_pickle=False) as z,
        ):
            names = z.zip.namelist()
            if len(set(names)) != len(names):  # np.load keeps the last of them: submit's rule, refuse
                dup = next(n for n in names if names.count(n) > 1)
                raise PredictionsError(f"{path}: member {dup!r} appears more than once in the archive")
            return {k: z[k] for k in z.files}
    except PredictionsError:
        raise
    except Exception as exc:
        raise PredictionsError(f"{path}: not a readable predictions .npz ({type(exc).__name__}: {exc})") from None


class SubmissionError(BimanualBenchError, ValueError):
    """A submission that cannot enter a leaderboard; the message names the file, the recording or field, and why."""


@dataclass(frozen=True, eq=False)
class CompactPredictions:
    """Validated top-3 predictions of every labelled frame, in canonical order (dataset order, then frame)."""

    dataset_id: str
    content_hash: str
    keys: tuple[str, ...]
    recording: np.ndarray  # uint16 [N]
    frame: np.ndarray  # uint32 [N]
    top3: np.ndarray  # uint8 [N, 2, 3]

    def __len__(self) -> int:
        return len(self.frame)

    def arrays(self) -> dict[str, np.ndarray]:
        return {
            "format": np.array(FORMAT),
            "dataset": np.array(self.dataset_id),
            "content_hash": np.array(self.content_hash),
            "keys": np.array(self.keys),
            "recording": self.recording,
            "frame": self.frame,
            "top3": self.top3,
        }

    def save(self, path: str | Path) -> Path:
        """Write the compressed ``.npz`` (directly: callers that need atomicity write to a temporary path)."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        with open(path, "wb") as fh:
            np.savez_compressed(fh, **self.arrays())
        return path

    def scores(self, dataset) -> dict[str, np.ndarray]:
        """Reconstructed scores ``[T, 2, 14]`` of every recording for :func:`bimanual_bench.scoring.score`.

        Submitted actions get 3, 2, 1 (best first), every other action 0; frames without a label get zeros (the
        scorer skips them).
        """
        out = {k: np.zeros((dataset[k].num_frames, 2, NUM_ACTIONS), dtype=np.float32) for k in dataset.keys}
        full = scores_from_top3(self.top3)
        for r, rows in _groups(self.recording):
            out[self.keys[r]][self.frame[rows]] = full[rows]
        return out


def _groups(ids: np.ndarray):
    """``(id, rows)`` for every distinct value of ``ids``, ascending, with the rows holding it in their order: one
    stable sort, not one full scan per value."""
    order = np.argsort(ids, kind="stable")
    ordered = ids[order]
    bounds = np.flatnonzero(ordered[1:] != ordered[:-1]) + 1
    for rows in np.split(order, bounds) if len(order) else ():
        yield int(ids[rows[0]]), rows


def labelled_mask(dataset, key: str) -> np.ndarray:
    """Frames of ``key`` where at least one hand has a label."""
    labels = dataset[key].labels
    if labels is None:
        raise SubmissionError(f"{dataset.id}: recording {key} has no labels; it cannot be scored")
    return (np.asarray(labels) >= 0).any(axis=0)


def _canonical(dataset, per_key: dict[str, tuple[np.ndarray, np.ndarray]]) -> CompactPredictions:
    """Compact predictions from ``key -> (frames, top3)`` (frames sorted), in dataset order."""
    keys = tuple(k for k in dataset.keys if k in per_key)
    if len(keys) > np.iinfo(np.uint16).max:
        raise SubmissionError(f"{dataset.id}: {len(keys)} recordings do not fit the uint16 recording index")
    recording = np.concatenate(
        [np.full(len(per_key[k][0]), i, dtype=np.uint16) for i, k in enumerate(keys)] or [np.zeros(0, np.uint16)]
    )
    frame = np.concatenate([per_key[k][0] for k in keys] or [np.zeros(0, np.uint32)]).astype(np.uint32)
    top3 = np.concatenate([per_key[k][1] for k in keys] or [np.zeros((0, 2, TOP_K), np.uint8)]).astype(np.uint8)
    return CompactPredictions(dataset.id, dataset.content_hash, keys, recording, frame, top3)


def compact_from_scores(predictions: Mapping[str, np.ndarray], dataset) -> CompactPredictions:
    """Compact form of full predictions (recording key -> scores ``[T, 2, 14]``, e.g. ``evaluate(...).predictions``).

    The predictions must cover every test recording of all six folds (checked by the official scorer's
    :func:`~bimanual_bench.scoring.check_predictions`).
    """
    check_predictions(predictions, dataset, FOLDS)
    per_key = {}
    for key in dataset.keys:
        mask = labelled_mask(dataset, key)
        frames = np.flatnonzero(mask).astype(np.uint32)
        per_key[key] = (frames, top3_from_scores(np.asarray(predictions[key])[mask]))
    return _canonical(dataset, per_key)


MAX_STRING_CHARS = 256
"""Longest string an array of a submission may hold (dataset ids, hashes and recording keys are far shorter)."""
MAX_ITEM_BYTES = 8
"""Widest number a submission may hold (float64 scores)."""
_ZIP_SLACK = 1 << 20


def max_submission_bytes(dataset) -> int:
    """The largest a valid predictions file of ``dataset`` can be: float64 scores of every frame, plus the zip's
    overhead (any file of a larger size is refused before it is opened)."""
    return int(np.sum(dataset.num_frames)) * 2 * NUM_ACTIONS * MAX_ITEM_BYTES + _ZIP_SLACK


def _compact_limits(dataset) -> dict[str, int]:
    """The most values each array of a compact submission may declare: two rows per frame of the dataset (a valid
    file has at most one; the margin leaves a few repeated rows to the coverage check, which names the frame)."""
    frames = 2 * int(np.sum(dataset.num_frames))
    return {
        "format": 1,
        "dataset": 1,
        "content_hash": 1,
        "keys": len(dataset),
        "recording": frames,
        "frame": frames,
        "top3": frames * 2 * TOP_K,
        "scores": frames * 2 * NUM_ACTIONS,
    }


def _npy_header(fh) -> tuple[tuple[int, ...], np.dtype, int]:
    """Shape, dtype and header length of the ``.npy`` stream ``fh``, read without touching its data."""
    version = np.lib.format.read_magic(fh)
    if version == (1, 0):
        shape, _, dtype = np.lib.format.read_array_header_1_0(fh)
    elif version == (2, 0):
        shape, _, dtype = np.lib.format.read_array_header_2_0(fh)
    else:
        raise ValueError(f".npy format version {version[0]}.{version[1]} (expected 1.0 or 2.0)")
    return tuple(int(n) for n in shape), dtype, fh.tell()


def _check_members(zf: zipfile.ZipFile, dataset, where: str) -> None:
    """Refuse, from the archive's directory and each member's ``.npy`` header alone, any array that no valid
    submission of ``dataset`` holds: unknown names, other shapes or more values than the dataset has frames, object
    or over-wide dtypes, or more bytes than the header declares. Nothing is decompressed beyond the headers."""
    infos = zf.infolist()
    names = [info.filename for info in infos]
    for name in names:
        if not name.endswith(".npy"):
            raise SubmissionError(f"{where}: member {name!r} is not a .npy array (an .npz holds arrays only)")
    if len(set(names)) != len(names):
        dup = next(n for n in names if names.count(n) > 1)
        raise SubmissionError(f"{where}: member {dup!r} appears more than once in the archive")
    arrays = [n[: -len(".npy")] for n in names]
    compact = "format" in arrays
    limits = _compact_limits(dataset)
    if compact:
        unknown = sorted(set(arrays) - set(limits))
        if unknown:
            raise SubmissionError(f"{where}: unknown array(s) {unknown}")
    for info, name in zip(infos, arrays):
        if not compact and name not in dataset:
            raise SubmissionError(
                f"{where}: array {name!r} is neither a recording of {dataset.id} nor part of the compact format "
                f"(which starts with a 'format' array)"
            )
        try:
            with zf.open(info) as fh:
                shape, dtype, header_bytes = _npy_header(fh)
        except Exception as exc:  # a bad magic string or header (ValueError), a damaged member (zlib, zip errors)
            raise SubmissionError(
                f"{where}: member {info.filename!r} has no readable .npy header ({type(exc).__name__}: {exc})"
            ) from None
        if dtype.hasobject:
            raise SubmissionError(f"{where}: array {name!r} holds Python objects (dtype {dtype}); they are refused")
        count = math.prod(shape)
        if compact:
            if count > limits[name]:
                raise SubmissionError(
                    f"{where}: array {name!r} declares shape {shape} ({count:,} values), more than any submission "
                    f"for {dataset.id} ({int(np.sum(dataset.num_frames)):,} frames) holds: at most {limits[name]:,}"
                )
        else:
            expected = (dataset[name].num_frames, 2, NUM_ACTIONS)
            if shape != expected:
                raise SubmissionError(f"{where}: {name}: scores have shape {shape}, expected {expected}")
            if not np.issubdtype(dtype, np.floating):
                raise SubmissionError(f"{where}: {name}: scores must be floating point, got dtype {dtype}")
        widest = 4 * MAX_STRING_CHARS if dtype.kind == "U" else MAX_ITEM_BYTES
        if dtype.itemsize > widest:
            raise SubmissionError(
                f"{where}: array {name!r} has dtype {dtype} of {dtype.itemsize}-byte items; at most {widest} bytes"
            )
        if info.file_size > header_bytes + count * dtype.itemsize:
            raise SubmissionError(
                f"{where}: member {info.filename!r} holds {info.file_size:,} bytes, more than its header declares "
                f"(shape {shape}, dtype {dtype})"
            )


def load_arrays(source: str | Path | BinaryIO, dataset, *, where: str | None = None) -> dict[str, np.ndarray]:
    """The arrays of an ``.npz`` predictions file (a path or an open binary file), each member's header checked
    against ``dataset`` before its data is read (:func:`max_submission_bytes` bounds the file): a small file that
    declares or decompresses to a huge array is refused without allocating it."""
    if isinstance(source, str | Path):
        path = Path(source)
        where = where or str(path)
        try:
            with open_regular_file(
                path, what="predictions .npz", error=lambda m: SubmissionError(m.replace(str(path), where, 1))
            ) as fh:
                return load_arrays(fh, dataset, where=where)
        except OSError as exc:
            raise SubmissionError(f"{where}: cannot read the predictions ({exc.strerror or exc})") from None
    where = where or "predictions"
    magic = source.read(6)
    source.seek(0, io.SEEK_END)
    size = source.tell()
    source.seek(0)
    if magic == b"\x93NUMPY":
        raise SubmissionError(f"{where}: a single .npy array, not an .npz archive of predictions")
    if not magic.startswith(b"PK"):
        raise SubmissionError(f"{where}: not an .npz file (no zip header; expected np.savez_compressed output)")
    if size > max_submission_bytes(dataset):
        raise SubmissionError(
            f"{where}: {size / 1e6:.1f} MB, larger than any predictions file of {dataset.id} can be "
            f"({max_submission_bytes(dataset) / 1e6:.1f} MB: float64 scores of every frame)"
        )
    try:
        with zipfile.ZipFile(source) as zf:
            _check_members(zf, dataset, where)
            out = {}
            for info in zf.infolist():
                with zf.open(info) as fh:
                    out[info.filename[: -len(".npy")]] = np.lib.format.read_array(fh, allow_pickle=False)
            return out
    except SubmissionError:
        raise
    except (zipfile.BadZipFile, EOFError, OSError, ValueError) as exc:
        raise SubmissionError(
            f"{where}: not a readable .npz file (truncated or damaged: {type(exc).__name__}: {exc})"
        ) from None
    except Exception as exc:  # zlib.error and the like from a damaged member
        raise SubmissionError(f"{where}: not a readable .npz file ({type(exc).__name__}: {exc})") from None


def _string(arrays, name: str, where: str) -> str:
    a = arrays[name]
    if a.ndim != 0 or a.dtype.kind != "U":
        raise SubmissionError(f"{where}: array {name!r} must be a single string, got dtype {a.dtype} shape {a.shape}")
    return str(a)


def _check_dtype(a: np.ndarray, name: str, dtype, shape_text: str, where: str) -> None:
    if a.dtype != np.dtype(dtype):
        raise SubmissionError(f"{where}: array {name!r} has dtype {a.dtype}, expected {np.dtype(dtype)} {shape_text}")


def _compact_keys(arrays: Mapping[str, np.ndarray], dataset, where: str) -> tuple[str, ...]:
    """The recording keys of a compact submission, after checking its arrays' names, format, dataset and hash."""
    missing = [n for n in REQUIRED_ARRAYS if n not in arrays]
    if missing:
        raise SubmissionError(f"{where}: missing array(s) {missing}; a submission holds {list(REQUIRED_ARRAYS)}")
    has_top3, has_scores = "top3" in arrays, "scores" in arrays
    if has_top3 == has_scores:
        raise SubmissionError(f"{where}: needs exactly one of the arrays 'top3' (uint8) or 'scores' (float16)")
    unknown = sorted(set(arrays) - set(REQUIRED_ARRAYS) - {"top3", "scores"})
    if unknown:
        raise SubmissionError(f"{where}: unknown array(s) {unknown}")
    fmt = _string(arrays, "format", where)
    if fmt != FORMAT:
        raise SubmissionError(f"{where}: format {fmt!r} is not supported; expected {FORMAT!r}")
    ds = _string(arrays, "dataset", where)
    if ds != dataset.id:
        raise SubmissionError(f"{where}: predictions are for dataset {ds!r}, not {dataset.id!r}")
    digest = _string(arrays, "content_hash", where)
    if digest != dataset.content_hash:
        raise SubmissionError(
            f"{where}: foreign dataset hash {digest[:16]}…: {dataset.id} has content hash "
            f"{dataset.content_hash[:16]}… (predictions made on another version of the data)"
        )
    keys = arrays["keys"]
    if keys.ndim != 1 or keys.dtype.kind != "U":
        raise SubmissionError(f"{where}: array 'keys' must be 1-D strings, got dtype {keys.dtype} shape {keys.shape}")
    keys = tuple(str(k) for k in keys)
    if len(set(keys)) != len(keys):
        dup = next(k for k in keys if keys.count(k) > 1)
        raise SubmissionError(f"{where}: recording {dup} is listed twice in 'keys'")
    for k in keys:
        if k not in dataset:
            raise SubmissionError(f"{where}: recording {k!r} is not a recording of {dataset.id}")
    return keys


def _compact_top3(arrays: Mapping[str, np.ndarray], dataset, keys: tuple[str, ...], where: str) -> np.ndarray:
    """The rows' top-3 action ids (``top3`` as given, or reduced from ``scores``), after checking every array's dtype
    and shape and every row's recording, frame and actions."""
    recording, frame = arrays["recording"], arrays["frame"]
    has_top3 = "top3" in arrays
    _check_dtype(recording, "recording", np.uint16, "[N]", where)
    _check_dtype(frame, "frame", np.uint32, "[N]", where)
    if frame.ndim != 1 or recording.shape != frame.shape:
        raise SubmissionError(f"{where}: 'recording' {recording.shape} and 'frame' {frame.shape} must be equal 1-D")
    n = len(frame)
    if has_top3:
        top3 = arrays["top3"]
        _check_dtype(top3, "top3", np.uint8, f"[N, 2, {TOP_K}]", where)
        if top3.shape != (n, 2, TOP_K):
            raise SubmissionError(f"{where}: 'top3' has shape {top3.shape}, expected ({n}, 2, {TOP_K})")
    else:
        scores = arrays["scores"]
        _check_dtype(scores, "scores", np.float16, f"[N, 2, {NUM_ACTIONS}]", where)
        if scores.shape != (n, 2, NUM_ACTIONS):
            raise SubmissionError(f"{where}: 'scores' has shape {scores.shape}, expected ({n}, 2, {NUM_ACTIONS})")

    def row_name(i: int) -> str:
        return f"frame {int(frame[i])} of {keys[int(recording[i])]}"

    bad = np.flatnonzero(recording >= len(keys))
    if len(bad):
        raise SubmissionError(f"{where}: row {bad[0]}: recording index {recording[bad[0]]} ≥ {len(keys)} keys")
    lengths = np.array([dataset[k].num_frames for k in keys], dtype=np.int64)
    bad = np.flatnonzero(frame >= lengths[recording]) if n else []
    if len(bad):
        i = bad[0]
        raise SubmissionError(
            f"{where}: row {i}: {row_name(i)} is out of range (the recording has {lengths[recording[i]]} frames)"
        )
    if has_top3:
        empty = top3 == NO_ACTION
        wrong = (top3 >= NUM_ACTIONS) & ~empty
        wrong[..., 0] |= empty[..., 0]
        bad = np.flatnonzero(wrong.any(axis=(1, 2)))
        if len(bad):
            i = bad[0]
            raise SubmissionError(
                f"{where}: out-of-range action id {int(top3[i][wrong[i]].max())} at {row_name(i)} "
                f"({len(bad)} rows); action ids are 0..{NUM_ACTIONS - 1} ({NO_ACTION}: none, in places 2-3 only)"
            )
        bad = np.flatnonzero((empty[..., 1] & ~empty[..., 2]).any(axis=1))
        if len(bad):
            raise SubmissionError(
                f"{where}: the top-3 action ids of {row_name(bad[0])} have an action after an empty place "
                f"({NO_ACTION}); an empty second place needs an empty third"
            )
        t = np.where(empty, -np.arange(1, TOP_K + 1), top3.astype(np.int16))  # empty places never repeat
        repeated = (t[..., 0] == t[..., 1]) | (t[..., 0] == t[..., 2]) | (t[..., 1] == t[..., 2])
        bad = np.flatnonzero(repeated.any(axis=1))
        if len(bad):
            raise SubmissionError(f"{where}: the top-3 action ids of {row_name(bad[0])} repeat an action")
    else:
        bad = np.flatnonzero(~np.isfinite(scores).all(axis=(1, 2)))
        if len(bad):
            raise SubmissionError(f"{where}: NaN or infinite scores at {row_name(bad[0])} ({len(bad)} rows)")
        top3 = top3_from_scores(scores)
    return top3


def parse_compact(arrays: Mapping[str, np.ndarray], dataset, *, where: str = "predictions") -> CompactPredictions:
    """Validate the arrays of a compact submission against ``dataset`` and return them in canonical order: the
    header (:func:`_compact_keys`), the rows (:func:`_compact_top3`), then every labelled frame exactly once."""
    keys = _compact_keys(arrays, dataset, where)
    top3 = _compact_top3(arrays, dataset, keys, where)
    recording, frame = arrays["recording"], arrays["frame"]
    n = len(frame)

    def row_name(i: int) -> str:
        return f"frame {int(frame[i])} of {keys[int(recording[i])]}"

    # exactly-once coverage of the labelled frames, by global frame number (dataset order)
    offsets = np.zeros(len(dataset) + 1, dtype=np.int64)
    np.cumsum(dataset.num_frames, out=offsets[1:])
    key_index = np.array([dataset.index(k) for k in keys], dtype=np.int64)
    glob = offsets[key_index[recording.astype(np.int64)]] + frame.astype(np.int64) if n else np.zeros(0, np.int64)
    order = np.argsort(glob, kind="stable")
    sorted_glob = glob[order]
    dup = np.flatnonzero(sorted_glob[1:] == sorted_glob[:-1])
    if len(dup):
        i = order[dup[0] + 1]
        raise SubmissionError(f"{where}: duplicated frame: {row_name(i)} appears more than once ({len(dup)} repeats)")
    covered = np.zeros(int(offsets[-1]), dtype=bool)
    covered[glob] = True
    for key in dataset.keys:
        mask = labelled_mask(dataset, key)
        a = dataset.index(key)
        here = covered[offsets[a] : offsets[a + 1]]
        lacking = mask & ~here
        if lacking.any():
            if not here.any():
                raise SubmissionError(
                    f"{where}: missing recording {key}: no predictions for its {int(mask.sum())} labelled frames"
                )
            first = int(np.argmax(lacking))
            raise SubmissionError(
                f"{where}: {key}: {int(lacking.sum())} labelled frame(s) have no predictions (first: frame {first})"
            )
    # canonical order, labelled frames only
    labelled = np.concatenate([labelled_mask(dataset, k) for k in dataset.keys])
    keep = labelled[sorted_glob]
    rows, rec_of = order[keep], np.searchsorted(offsets, sorted_glob[keep], side="right") - 1
    per_key = {}
    for a, at in _groups(rec_of):
        sel = rows[at]
        per_key[dataset.keys[a]] = (frame[sel].astype(np.uint32), top3[sel])
    return _canonical(dataset, per_key)


def read_predictions(path: str | Path, dataset) -> CompactPredictions:
    """Read and validate a predictions file: the compact format, or full scores as ``evaluate(...).save`` writes.

    Every problem raises :class:`SubmissionError` (or the scorer's
    :class:`~bimanual_bench.scoring.PredictionsError` for full scores) naming the file and what is wrong.
    """
    path = Path(path)
    arrays = load_arrays(path, dataset)
    if "format" in arrays:
        return parse_compact(arrays, dataset, where=str(path))
    if not arrays:
        raise SubmissionError(f"{path}: the .npz holds no arrays")
    try:  # load_arrays checked every name, shape and dtype against the dataset
        return compact_from_scores(arrays, dataset)
    except PredictionsError as exc:
        raise SubmissionError(f"{path}: {exc}") from None


__all__ = [
    "FORMAT",
    "CompactPredictions",
    "PredictionsError",
    "SubmissionError",
    "check_predictions",
    "compact_from_scores",
    "labelled_mask",
    "load_arrays",
    "load_predictions",
    "max_submission_bytes",
    "parse_compact",
    "read_predictions",
    "save_predictions",
    "NO_ACTION",
    "scores_from_top3",
    "top3_from_scores",
]
