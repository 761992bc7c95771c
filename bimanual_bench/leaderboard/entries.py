"""Leaderboard entries: submit (validate, re-score, write atomically), load, verify, and ``make_submission``.

Layout::

    <leaderboard>/README.md                      rules, how to submit, index (rendered)
    <leaderboard>/<dataset-id>/README.md         the ranked table (rendered)
    <leaderboard>/<dataset-id>/<entry>/meta.json         validated metadata
    <leaderboard>/<dataset-id>/<entry>/predictions.npz   compact top-3 predictions (canonical order)
    <leaderboard>/<dataset-id>/<entry>/predictions.<i>.npz  runs 2..S of an entry of several seeds (runs.py)
    <leaderboard>/<dataset-id>/<entry>/scores.json       the official scorer's full report, headline at the top

``submit`` checks everything (metadata, predictions, size) in memory before it touches the leaderboard folder, then
takes the leaderboard's lock (``<leaderboard>/.lock``), checks the entry does not exist (unless ``overwrite``),
writes it into a hidden temporary folder beside its final place and renames it there
(:func:`bimanual_bench.atomic.install_folder`), so of concurrent submissions of one entry exactly one is added, and
a failed submission leaves the leaderboard as it was. A kill while an entry is replaced can leave the old entry in a
hidden ``.old-*`` folder: the next ``submit`` or ``render`` puts it back, and ``verify`` reports it until then.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import platform
import re
import shutil
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .. import __version__
from ..atomic import (
    folder_lock,
    install_folder,
    leftovers,
    new_temp_folder,
    recover_folders,
    write_bytes_atomic,
    write_text_atomic,
)
from ..data import Dataset, load_dataset
from ..errors import BimanualBenchError
from ..jsonread import read_json_file
from ..predictions import (
    CompactPredictions,
    SubmissionError,
    compact_from_scores,
    read_predictions,
)
from ..registry import DEFAULT_DATASET, LEADERBOARD_DATASETS, SPECS
from ..scoring import score
from ..splits import FOLDS
from .figures import FIGURES, FIGURES_DIR, made_with
from .meta import _SHOWN, MetadataError, _number, meta_problems, read_meta, validate_meta
from .render import render_files
from .robustness import (
    ROBUSTNESS_JSON,
    RobustnessError,
    check_augmentation,
    prepare_robustness,
)
from .runs import MAX_RUNS, run_file, runs_problems, scores_for_runs

META, PREDICTIONS, SCORES, README = "meta.json", "predictions.npz", "scores.json", "README.md"
ENTRY_FILES: tuple[str, ...] = (META, PREDICTIONS, SCORES)
MAX_ENTRY_BYTES = 5 * 1024 * 1024
"""Upper bound of an entry's three files together (a full ``bimacs-sim-v2`` entry is about 1 MB)."""

DEFAULT_LEADERBOARD = Path("leaderboards")
HEADLINE = ("top1_macro_f1", "top3_macro_f1", "f1@10", "f1@25", "f1@50", "latency_ms_median")
_ENTRY_NAME = re.compile(r"[a-z0-9][a-z0-9._-]{0,63}")  # the whole name (fullmatch: no trailing newline)
_ABS_TOL = 1e-9
_ABS_TOL_ROUNDED = 2e-6  # the confusion matrices are stored rounded to 6 decimals


class VerifyError(BimanualBenchError):
    """A leaderboard whose stored files do not match what the official scorer says."""


@dataclass(frozen=True)
class Entry:
    """One leaderboard entry as stored: its folder, metadata and scores."""

    dataset_id: str
    name: str
    path: Path
    meta: dict = field(repr=False)
    scores: dict = field(repr=False)


@dataclass(frozen=True)
class Submission:
    """The files ``make_submission`` wrote: ``bimanual-bench submit PREDICTIONS [MORE ...] --meta META``."""

    predictions: Path
    meta: Path
    more: tuple[Path, ...] = ()  # the predictions of runs 2..S (seeds) of a several-run submission

    @property
    def runs(self) -> tuple[Path, ...]:
        """Every run's predictions file, first run first."""
        return (self.predictions, *self.more)

    @property
    def command(self) -> str:
        return f"bimanual-bench submit {' '.join(map(str, self.runs))} --meta {self.meta}"


def entry_name(text: str) -> str:
    """A folder-safe entry name from a method name: lower case, runs of other characters as ``-``."""
    slug = re.sub(r"[^a-z0-9._]+", "-", text.lower()).strip("-.")[:64]
    return slug or "entry"


_RESERVED_NAMES = frozenset(
    ("readme.md", "con", "prn", "aux", "nul", *(f"{d}{i}" for d in ("com", "lpt") for i in range(1, 10)))
)
"""Names an entry folder cannot take: the dataset's README.md on a case-insensitive file system, and the device
names Windows reserves (with any extension: ``con.txt`` too)."""


def check_entry_name(name: str) -> str:
    """``name`` if it is a valid entry folder name (see the message), else :class:`SubmissionError`."""
    if not isinstance(name, str) or not _ENTRY_NAME.fullmatch(name):
        raise SubmissionError(
            f"entry name {name!r} is not valid: 1-64 characters of a-z, 0-9, '.', '_' and '-', starting with a "
            "letter or digit"
        )
    if name in _RESERVED_NAMES or name.split(".", 1)[0] in _RESERVED_NAMES:
        raise SubmissionError(
            f"entry name {name!r} is reserved (README.md, or a device name on Windows: con, prn, aux, nul, com1-9, "
            "lpt1-9); choose another --entry"
        )
    return name


def _sha256(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def _json_text(obj) -> str:
    return json.dumps(obj, indent=2, allow_nan=False) + "\n"


def scores_document(report, meta: Mapping, *, entry: str, predictions_sha256: str) -> dict:
    """``scores.json``: the headline numbers and latency at the top level, then the full report."""
    full = report.to_dict()
    summary = report.summary()
    return {
        **summary,
        "latency_ms_median": meta["latency_ms_median"],
        "latency_ms_p95": meta["latency_ms_p95"],
        "entry": entry,
        "scorer": f"bimanual-bench {__version__}",
        "predictions_sha256": predictions_sha256,
        **{k: v for k, v in full.items() if k not in summary},
    }


def _npz_bytes(compact: CompactPredictions) -> bytes:
    buf = io.BytesIO()
    np.savez_compressed(buf, **compact.arrays())
    return buf.getvalue()


def _load(dataset_id: str, root, progress: bool):
    if dataset_id not in LEADERBOARD_DATASETS:
        what = f"{dataset_id!r} has no leaderboard" if dataset_id in SPECS else f"unknown dataset {dataset_id!r}"
        raise MetadataError(f"{what}; leaderboards exist for {list(LEADERBOARD_DATASETS)}")
    if SPECS[dataset_id].needs_root and root is None:
        raise SubmissionError(f"{dataset_id} is read from a KIT folder: pass --root <folder>")
    return load_dataset(dataset_id, root=root, progress=progress)


def _meta_from(meta: str | Path | Mapping, where: str | None = None) -> tuple[dict, str]:
    if isinstance(meta, Mapping):
        return dict(meta), where or "meta"
    return read_meta(meta), where or str(meta)


def _paths(predictions) -> list:
    """One predictions file, or several (one per run / seed), as a list."""
    paths = [predictions] if isinstance(predictions, str | Path) else list(predictions)
    if not 1 <= len(paths) <= MAX_RUNS:
        raise SubmissionError(f"a submission holds 1 to {MAX_RUNS} predictions files (one per run), got {len(paths)}")
    return paths


def prepare_entry(
    predictions: str | Path | Sequence[str | Path],
    meta: str | Path | Mapping,
    *,
    entry: str | None = None,
    root: str | Path | None = None,
    progress: bool = False,
    where: str | None = None,
) -> tuple[str, str, dict[str, bytes]]:
    """Validate and score a submission in memory: ``(dataset id, entry name, {file name: bytes})``.

    ``predictions`` is one file or a sequence of files, one per training run (seed) of the same method.
    """
    paths = _paths(predictions)
    meta, where = _meta_from(meta, where)
    meta = validate_meta(meta, where=where)
    name = check_entry_name(entry if entry is not None else entry_name(meta["method"]))
    dataset = _load(meta["dataset"], root, progress)
    meta = validate_meta(meta, dataset=dataset, where=where)
    compacts = [read_predictions(p, dataset) for p in paths]
    npzs = [_npz_bytes(c) for c in compacts]
    reports = [score(c.scores(dataset), dataset, FOLDS) for c in compacts]
    shas = [_sha256(b) for b in npzs]
    single = scores_document(reports[0], meta, entry=name, predictions_sha256=shas[0])
    doc = scores_for_runs(reports, compacts, shas, dataset, single)
    files = {META: _json_text(meta).encode(), **{run_file(i): b for i, b in enumerate(npzs)}}
    files[SCORES] = _json_text(doc).encode()
    size = sum(len(b) for b in files.values())
    if size > MAX_ENTRY_BYTES:
        raise SubmissionError(f"entry {name}: {size / 1e6:.2f} MB exceeds the {MAX_ENTRY_BYTES / 1e6:.2f} MB limit")
    return dataset.id, name, files


def submit(
    predictions: str | Path | Sequence[str | Path],
    meta: str | Path | Mapping,
    *,
    leaderboard: str | Path = DEFAULT_LEADERBOARD,
    entry: str | None = None,
    overwrite: bool = False,
    root: str | Path | None = None,
    render: bool = True,
    progress: bool = False,
    robustness: str | Path | None = None,
    augmentation: str | None = None,
) -> Entry:
    """Validate, re-score and add a submission as ``<leaderboard>/<dataset-id>/<entry>/``; re-render the tables.

    ``robustness``: the robustness track's predictions (a file, or a folder of one file per cell) stored with the
    entry (:func:`.robustness.prepare_robustness`); it then declares in ``meta.json`` its ``augmentation``, what of
    the simulator's noise model it trained with (``augmentation=`` sets it).

    ``predictions``: one file, or one per training run (seed); the entry's score is then the mean over runs
    (:mod:`.runs`). ``entry`` defaults to a slug of the method name. An existing entry is replaced only with
    ``overwrite=True``.
    Any problem raises :class:`SubmissionError` (or the scorer's ``PredictionsError``) before anything is written.
    """
    leaderboard = Path(leaderboard)
    if entry is not None:
        check_entry_name(entry)
    meta_dict, where = _meta_from(meta)
    probe = validate_meta(meta_dict, where=where)
    name = check_entry_name(entry if entry is not None else entry_name(probe["method"]))
    if probe["dataset"] not in LEADERBOARD_DATASETS:  # before it becomes a path ('/etc' would be one)
        _load(probe["dataset"], root, progress)  # raises the one-line MetadataError naming the known ids
    target = leaderboard / probe["dataset"] / name
    if os.path.lexists(target) and not overwrite:  # fails fast; checked again under the lock before writing
        raise SubmissionError(f"entry {target} exists; pass --overwrite (overwrite=True) to replace it")
    dataset_id, name, files = prepare_entry(
        predictions, meta_dict, entry=name, root=root, progress=progress, where=where
    )
    if robustness is not None:
        meta_doc = json.loads(files[META])
        meta_doc["augmentation"] = check_augmentation(augmentation if augmentation else meta_doc.get("augmentation"))
        files[META] = _json_text(meta_doc).encode()
        dataset = _load(dataset_id, root, progress)
        files.update(prepare_robustness(robustness, dataset, board=leaderboard / dataset_id, entry=name))
    with folder_lock(leaderboard):  # every writer of the leaderboard takes it: the check and the rename are one step
        _recover(leaderboard)
        if os.path.lexists(target) and not overwrite:  # another submit of this entry got here first
            raise SubmissionError(f"entry {target} exists; pass --overwrite (overwrite=True) to replace it")
        tmp = new_temp_folder(target.parent, name)
        try:
            for fname, data in files.items():
                write_bytes_atomic(tmp / fname, data)  # fsync-ed: the renamed folder holds whole files after a crash
            install_folder(tmp, target, overwrite=overwrite)
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            raise
        if render:
            _render(leaderboard)
    return Entry(dataset_id, name, target, json.loads(files[META]), json.loads(files[SCORES]))


def add_robustness(
    entry_dir: str | Path, predictions: str | Path, *, augmentation: str, dataset, render: bool = True
) -> dict:
    """Add the robustness track to an existing entry (:func:`prepare_robustness`, then both files and the
    ``augmentation`` declared in its ``meta.json`` written under the leaderboard's lock, and the tables
    re-rendered); returns the ``robustness.json`` document."""
    entry_dir = Path(entry_dir)
    meta = read_meta(entry_dir / META)
    if meta["dataset"] != dataset.id or meta["content_hash"] != dataset.content_hash:
        raise RobustnessError(f"{entry_dir}: an entry of {meta['dataset']}, not of {dataset.id} as loaded")
    meta["augmentation"] = check_augmentation(augmentation)
    files = prepare_robustness(predictions, dataset, board=entry_dir.parent, entry=entry_dir.name)
    files[META] = _json_text(meta).encode()
    with folder_lock(entry_dir.parent.parent):
        for name, data in files.items():
            write_bytes_atomic(entry_dir / name, data)
        if render:
            _render(entry_dir.parent.parent)
    return json.loads(files[ROBUSTNESS_JSON])


def _visible_dirs(path: Path) -> list[Path]:
    return sorted(p for p in path.iterdir() if p.is_dir() and not p.name.startswith((".", "_")))


SCORE_FIELDS: tuple[str, ...] = (
    *HEADLINE,
    "top1_macro_f1_fold_mean",
    "top1_macro_f1_fold_std",
    "top3_macro_f1_fold_mean",
    "top3_macro_f1_fold_std",
)
"""The figures of ``scores.json`` the tables show: each must be a finite number."""


def scores_problems(doc, *, where: str = "scores") -> list[str]:
    """Every problem that keeps ``doc`` (a parsed ``scores.json``) out of the tables, one message per field."""
    if not isinstance(doc, dict):
        return [f"{where}: must be a JSON object, got {type(doc).__name__}"]
    out = []
    for k in SCORE_FIELDS:
        if k not in doc:
            out.append(f"{where}: field {k!r} missing")
        elif not _number(doc[k]):
            out.append(f"{where}: field {k!r} must be a number, got {_SHOWN.repr(doc[k])}")
    return out + runs_problems(doc, where=where)


def _read_scores(path: Path):
    return read_json_file(path, what="scores.json", max_bytes=MAX_ENTRY_BYTES, error=VerifyError)


def _read_entry(e_dir: Path, problems: list[str], *, dataset=None, missing_ok: bool = False) -> tuple[object, object]:
    """``(meta, scores)`` of an entry folder as parsed JSON (None where unreadable), adding to ``problems`` every
    problem of its name, its ``meta.json`` (the schema ``submit`` applies) and its ``scores.json`` (a missing one
    too, unless ``missing_ok``)."""
    try:
        check_entry_name(e_dir.name)  # the rule submit applies
    except SubmissionError as exc:
        problems.append(f"{e_dir}: {exc}")
    docs = []
    for fname, read in ((META, read_meta), (SCORES, _read_scores)):
        path = e_dir / fname
        if not os.path.lexists(path):  # anything else there (a FIFO, a folder) is read, and refused, below
            if not missing_ok:
                problems.append(f"{path}: missing (every entry holds {list(ENTRY_FILES)})")
            docs.append(None)
            continue
        try:
            docs.append(read(path))
        except BimanualBenchError as exc:
            problems.append(str(exc))
            docs.append(None)
            continue
        if fname == META:
            problems += meta_problems(docs[-1], dataset=dataset, where=str(path))
        else:
            problems += scores_problems(docs[-1], where=str(path))
    return docs[0], docs[1]


def load_entries(leaderboard: str | Path = DEFAULT_LEADERBOARD) -> dict[str, list[Entry]]:
    """Every entry (dataset id -> entries) with its ``meta.json`` and ``scores.json``; an absent folder has none.

    A missing, unreadable or malformed file, or a folder name ``submit`` would refuse, raises :class:`VerifyError`
    listing every such problem of every entry.
    """
    leaderboard = Path(leaderboard)
    boards: dict[str, list[Entry]] = {}
    if not leaderboard.is_dir():
        return boards
    problems: list[str] = []
    for ds_dir in _visible_dirs(leaderboard):
        entries = []
        for e_dir in _visible_dirs(ds_dir):
            before = len(problems)
            meta, scores = _read_entry(e_dir, problems)
            if len(problems) == before:
                entries.append(Entry(ds_dir.name, e_dir.name, e_dir, meta, scores))
        boards[ds_dir.name] = entries
    if problems:
        lines = "\n".join(f"  - {p}" for p in problems)
        raise VerifyError(f"{len(problems)} problem(s) in the entries' files:\n{lines}")
    return boards


def _leftovers(leaderboard: Path) -> list[Path]:
    """What an interrupted ``submit`` or ``render`` left (hidden ``.tmp-*``/``.old-*`` entry folders, README and
    figure temporary files); call it under the leaderboard's lock."""
    found = leftovers(leaderboard, temp_files_of=(README,))
    for ds_dir in _visible_dirs(leaderboard):
        found += leftovers(ds_dir, temp_files_of=(README,))
        found += leftovers(ds_dir / FIGURES_DIR, temp_files_of=tuple(FIGURES))
    return found


def _recover(leaderboard: Path) -> list[str]:
    """Put back every entry an interrupted ``submit --overwrite`` left hidden, remove every other leftover."""
    actions = recover_folders(leaderboard, temp_files_of=(README,)) if leaderboard.is_dir() else []
    if leaderboard.is_dir():
        for ds_dir in _visible_dirs(leaderboard):
            actions += recover_folders(ds_dir, temp_files_of=(README,))
            if (ds_dir / FIGURES_DIR).is_dir():
                actions += recover_folders(ds_dir / FIGURES_DIR, temp_files_of=tuple(FIGURES))
    return actions


def render_leaderboard(leaderboard: str | Path = DEFAULT_LEADERBOARD) -> list[Path]:
    """Regenerate ``<leaderboard>/README.md`` and every ``<dataset-id>/README.md`` with entries; returns them.

    First puts back an entry an interrupted ``submit --overwrite`` left hidden and removes what interrupted writes
    left (under the leaderboard's lock, which ``submit`` holds while it writes).
    """
    leaderboard = Path(leaderboard)
    with folder_lock(leaderboard):
        _recover(leaderboard)
        return _render(leaderboard)


def _render(leaderboard: Path) -> list[Path]:
    files = render_files(leaderboard, load_entries(leaderboard))
    written = []
    for path, text in files.items():
        path.parent.mkdir(parents=True, exist_ok=True)
        if not path.exists() or path.read_text(encoding="utf-8") != text:
            write_text_atomic(path, text)
        written.append(path)
    for path in _stale_figures(leaderboard, files):
        path.unlink()
    return written


def _stale_figures(leaderboard: Path, files: Mapping[Path, str]) -> list[Path]:
    """The files in a dataset's ``_figures/`` that ``render`` does not make (a figure no longer drawn); a dataset
    whose figures it makes no more (no entry left, or all hidden by an interrupted write) is left as it is, as its
    README is."""
    out = []
    for ds_dir in _visible_dirs(leaderboard):
        folder = ds_dir / FIGURES_DIR
        if folder.is_dir() and any(p.parent == folder for p in files):
            out += [p for p in sorted(folder.iterdir()) if p not in files and not p.name.startswith(".")]
    return out


def _stale_file(path: Path, text: str) -> str | None:
    """Why a rendered file on disk is not ``text`` (missing, out of date, or a figure of another matplotlib), or
    None when it is."""
    if not path.is_file():
        return f"{path}: missing; run 'bimanual-bench leaderboard render'"
    stored = path.read_bytes()
    if stored == text.encode("utf-8"):
        return None
    if path.suffix == ".svg" and made_with(stored) != made_with(text):
        return (
            f"{path}: made with Matplotlib {made_with(stored)}, this machine has {made_with(text)}: the SVG bytes "
            "differ between versions; run 'bimanual-bench leaderboard render' with the one the figures are "
            "committed with, or commit the re-rendered figures"
        )
    return f"{path}: out of date; run 'bimanual-bench leaderboard render'"


def default_hardware() -> str:
    """A description of this machine's CPU (override ``hardware`` when the agent ran on a GPU)."""
    model = ""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    model = model or platform.processor() or platform.machine() or "unknown CPU"
    return f"{model}, {os.cpu_count()} logical CPUs, {platform.system()}"


def make_submission(
    result,
    meta: Mapping,
    path: str | Path,
    *,
    dataset=DEFAULT_DATASET,
    root: str | Path | None = None,
) -> Submission:
    """Write ``path`` (compact predictions) and ``<stem>.meta.json`` from an ``evaluate`` result and metadata.

    ``result`` is an :class:`~bimanual_bench.evaluation.EvaluationResult` of all 6 folds (or a mapping recording key
    -> scores ``[T, 2, 14]``), or a list of them, one per training run (seed): run ``i`` (from 2) is written to
    ``<stem>.<i>.npz`` beside ``path``, and the latency is the first run's. The latency (median, p95 of the
    package's runner), ``latency_batched``, the package
    version and the dataset id and content hash are filled in; ``hardware`` defaults to this machine's CPU. The
    metadata and predictions are validated as ``submit`` will; the files are ready for ``bimanual-bench submit``.
    """
    if not isinstance(dataset, Dataset):
        dataset = _load(dataset, root, progress=False)
    results = list(result) if isinstance(result, list | tuple) else [result]
    if not 1 <= len(results) <= MAX_RUNS:
        raise SubmissionError(f"make_submission needs 1 to {MAX_RUNS} results (one per run), got {len(results)}")
    runs = [getattr(r, "predictions", r) for r in results]
    if not all(isinstance(p, Mapping) for p in runs):
        raise SubmissionError(
            "make_submission needs an EvaluationResult or a mapping key -> scores [T, 2, 14] (or a list of them)"
        )
    result = results[0]
    meta = dict(meta)
    if hasattr(result, "latencies_ms"):
        if not len(result.latencies_ms):
            raise SubmissionError("the evaluation result has no latency measurements")
        meta["latency_ms_median"] = result.latency_ms_median
        meta["latency_ms_p95"] = result.latency_ms_p95
        meta["latency_batched"] = bool(result.batched)
    meta.setdefault("hardware", default_hardware())
    meta.setdefault("paper", None)
    meta["package_version"] = __version__
    meta["dataset"] = dataset.id
    meta["content_hash"] = dataset.content_hash
    meta = validate_meta(meta, dataset=dataset)
    compacts = [compact_from_scores(p, dataset) for p in runs]
    path = Path(path)
    if path.suffix != ".npz":
        raise SubmissionError(f"{path}: the predictions file must end in .npz")
    meta_path = path.with_suffix(".meta.json")
    paths = [path] + [path.with_suffix(f".{i + 1}.npz") for i in range(1, len(compacts))]
    for p, compact in zip(paths, compacts):
        compact.save(p)
    meta_path.write_text(_json_text(meta), encoding="utf-8")
    return Submission(path, meta_path, tuple(paths[1:]))


__all__ = [
    "DEFAULT_LEADERBOARD",
    "ENTRY_FILES",
    "HEADLINE",
    "MAX_ENTRY_BYTES",
    "SCORE_FIELDS",
    "Entry",
    "Submission",
    "VerifyError",
    "check_entry_name",
    "default_hardware",
    "entry_name",
    "load_entries",
    "make_submission",
    "prepare_entry",
    "render_leaderboard",
    "scores_document",
    "scores_problems",
    "submit",
]
