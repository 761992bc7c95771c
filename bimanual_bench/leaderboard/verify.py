"""``bimanual-bench leaderboard verify``: every entry re-scored from its stored predictions and compared with its stored
scores, and the rendered tables and figures compared with what ``render`` makes now."""

from __future__ import annotations

import io
import math
import os
import stat
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import BimanualBenchError
from ..predictions import (
    CompactPredictions,
    SubmissionError,
    load_arrays,
    parse_compact,
)
from ..registry import LEADERBOARD_DATASETS
from ..scoring import score
from ..splits import FOLDS
from .entries import (
    _ABS_TOL,
    _ABS_TOL_ROUNDED,
    DEFAULT_LEADERBOARD,
    ENTRY_FILES,
    MAX_ENTRY_BYTES,
    PREDICTIONS,
    SCORES,
    VerifyError,
    _leftovers,
    _load,
    _read_entry,
    _sha256,
    _stale_figures,
    _stale_file,
    _visible_dirs,
    load_entries,
    scores_document,
)
from .render import render_files
from .robustness import (
    ROBUSTNESS_FILES,
    verify_robustness,
)
from .runs import MAX_RUNS, run_file, run_files, scores_for_runs


def _differences(stored, fresh, path: str = "") -> list[str]:
    """Where two JSON documents differ (floats within tolerance are equal)."""
    if isinstance(fresh, dict):
        if not isinstance(stored, dict):
            return [f"{path or 'scores'}: stored {type(stored).__name__}, expected an object"]
        out = []
        for k in fresh:
            if k not in stored:
                out.append(f"{path}{k}: missing")
            else:
                out += _differences(stored[k], fresh[k], f"{path}{k}.")
        out += [f"{path}{k}: not produced by the scorer" for k in stored if k not in fresh]
        return out
    if isinstance(fresh, list):
        if not isinstance(stored, list) or len(stored) != len(fresh):
            return [f"{path.rstrip('.')}: stored list differs in length"]
        out = []
        for i, (a, b) in enumerate(zip(stored, fresh)):
            out += _differences(a, b, f"{path}{i}.")
        return out
    name = path.rstrip(".")
    if isinstance(fresh, float) and not isinstance(stored, bool) and isinstance(stored, int | float):
        tol = _ABS_TOL_ROUNDED if name.startswith("confusion") else _ABS_TOL
        if not math.isclose(stored, fresh, rel_tol=0.0, abs_tol=tol):
            return [f"{name}: stored {stored!r}, re-scored {fresh!r}"]
        return []
    if stored != fresh or type(stored) is not type(fresh):
        return [f"{name}: stored {stored!r}, re-scored {fresh!r}"]
    return []


@dataclass
class VerifyReport:
    """What ``verify`` checked and what it found."""

    entries: list[str] = field(default_factory=list)
    problems: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return not self.problems

    def text(self) -> str:
        if self.problems:
            head = f"leaderboard verify: {len(self.problems)} problem(s) in {_entries(len(self.entries))}:"
            return "\n".join([head, *(f"  - {p}" for p in self.problems)])
        if not self.entries:
            return "leaderboard verify: no entries, nothing to verify"
        n = _entries(len(self.entries))
        return f"leaderboard verify: {n} re-scored, all stored scores, tables and figures match"


def _entries(n: int) -> str:
    return f"{n} entry" if n == 1 else f"{n} entries"


def _read_bounded(path: Path, limit: int) -> bytes:
    with open(path, "rb") as fh:
        data = fh.read(limit + 1)
    if len(data) > limit:
        raise VerifyError(f"{path}: larger than the {limit / 1e6:.2f} MB an entry may hold")
    return data


def _stored_predictions(path: Path, dataset, problems: list[str]):
    """``(raw bytes, arrays, compact)`` of an entry's ``predictions.npz``, or None after adding its problem."""
    try:
        raw = _read_bounded(path, MAX_ENTRY_BYTES)
        arrays = load_arrays(io.BytesIO(raw), dataset, where=str(path))
        if "top3" not in arrays:
            raise SubmissionError(f"{path}: a stored entry keeps top-3 ids ('top3'), not full scores")
        return raw, arrays, parse_compact(arrays, dataset, where=str(path))
    except OSError as exc:
        problems.append(f"{path}: cannot read it ({exc.strerror or exc})")
    except BimanualBenchError as exc:
        problems.append(str(exc))
    except Exception as exc:  # a check that did not anticipate some odd array: still one problem, not a traceback
        problems.append(f"{path}: not a valid predictions file ({type(exc).__name__}: {exc})")
    return None


def _verify_entry(e_dir: Path, dataset, problems: list[str], known_cells: dict | None = None) -> None:
    """Check every file of an entry, reporting each problem by file and field; re-score it when all are sound
    (its robustness files too, :func:`.robustness.verify_robustness`, with the board's cell hashes ``known_cells``)."""
    found: list[str] = []
    missing = [f for f in ENTRY_FILES if not os.path.lexists(e_dir / f)]
    if missing:
        found.append(f"{e_dir}: missing file(s) {missing}")
    runs_allowed = {run_file(i) for i in range(MAX_RUNS)}
    for path in sorted(e_dir.iterdir()):
        if path.name not in ENTRY_FILES and path.name not in runs_allowed and path.name not in ROBUSTNESS_FILES:
            found.append(
                f"{path}: not an entry file; an entry folder holds exactly {list(ENTRY_FILES)} and, for an entry "
                f"of several runs, predictions.2.npz ... predictions.{MAX_RUNS}.npz, and on the robustness track "
                f"{list(ROBUSTNESS_FILES)}"
            )
        elif not stat.S_ISREG(path.lstat().st_mode):
            problems += [*found, f"{path}: not a regular file (a link, folder or FIFO); expected the entry's own file"]
            return  # not read: a FIFO blocks, a link reads outside the leaderboard
    meta, stored = _read_entry(e_dir, found, dataset=dataset, missing_ok=True)
    names = run_files(e_dir, found) if PREDICTIONS not in missing else []
    runs = [_stored_predictions(e_dir / n, dataset, found) for n in names if (e_dir / n).is_file()]
    if found:
        problems += found
        return
    for name, (_, arrays, compact) in zip(names, runs):
        if not _same_arrays(compact, arrays):
            problems.append(f"{e_dir / name}: rows are not in canonical order (re-submit the entry)")
    compacts = [r[2] for r in runs]
    reports = [score(c.scores(dataset), dataset, FOLDS) for c in compacts]
    shas = [_sha256(r[0]) for r in runs]
    single = scores_document(reports[0], meta, entry=e_dir.name, predictions_sha256=shas[0])
    legacy = len(runs) == 1 and isinstance(stored, dict) and "bootstrap" not in stored  # stored before intervals
    fresh = scores_for_runs(reports, compacts, shas, dataset, single, bootstrap=not legacy)
    problems += [f"{e_dir / SCORES}: {d}" for d in _differences(stored, fresh)]
    verify_robustness(e_dir, dataset, problems, {} if known_cells is None else known_cells, meta, _differences)


def _same_arrays(compact: CompactPredictions, arrays: Mapping[str, np.ndarray]) -> bool:
    mine = compact.arrays()
    return set(mine) == set(arrays) and all(
        mine[k].dtype == arrays[k].dtype and np.array_equal(mine[k], arrays[k]) for k in mine
    )


def verify(
    leaderboard: str | Path = DEFAULT_LEADERBOARD, *, root: str | Path | None = None, progress: bool = False
) -> VerifyReport:
    """Re-score every entry from its predictions; report missing files, changed scores and stale tables.

    An empty leaderboard folder verifies with nothing to check; an absent path or a file is a problem. An entry
    folder holds exactly its three regular files (no other file, folder, link or FIFO). The rendered READMEs are
    compared with what ``render`` would write whenever there is an entry or an index README, and so are the figures
    (``<dataset-id>/_figures/*.svg``, byte for byte).
    """
    leaderboard = Path(leaderboard)
    out = VerifyReport()
    if not leaderboard.is_dir():  # a mistyped path must not pass
        what = "is not a folder" if os.path.lexists(leaderboard) else "does not exist"
        out.problems.append(f"{leaderboard}: {what}; expected a leaderboard folder (--leaderboard)")
        return out
    for path in _leftovers(leaderboard):  # read only, without the lock: a submit running now may show here too
        hidden = path.name.startswith(".old-") and not any(
            p.name == path.name[5:].rsplit("-", 1)[0] for p in path.parent.iterdir()
        )
        what = "holds an entry an interrupted 'submit --overwrite' hid" if hidden else "left by an interrupted write"
        out.problems.append(
            f"{path}: {what}; run 'bimanual-bench leaderboard render' to put the entry back and remove leftovers"
        )
    any_entries = False
    for ds_dir in _visible_dirs(leaderboard):
        e_dirs = _visible_dirs(ds_dir)
        if not e_dirs:
            continue
        any_entries = True
        if ds_dir.name not in LEADERBOARD_DATASETS:
            out.problems.append(
                f"{ds_dir}: {ds_dir.name!r} is not the id of a dataset with a leaderboard; expected one of "
                f"{list(LEADERBOARD_DATASETS)}"
            )
            continue
        dataset, known_cells = None, {}
        for e_dir in e_dirs:
            out.entries.append(f"{ds_dir.name}/{e_dir.name}")
            if dataset is None:
                try:
                    dataset = _load(ds_dir.name, root, progress)
                except BimanualBenchError as exc:
                    out.problems.append(f"{ds_dir}: cannot load the dataset to re-score: {exc}")
                    break
            _verify_entry(e_dir, dataset, out.problems, known_cells)
    if any_entries or (leaderboard / "README.md").exists():
        try:
            files = render_files(leaderboard, load_entries(leaderboard))
        except VerifyError:
            files = {}  # an entry's file is missing, unreadable or malformed: already reported above
        for path, text in files.items():
            problem = _stale_file(path, text)
            if problem:
                out.problems.append(problem)
        if files:
            out.problems += [
                f"{p}: not made by 'bimanual-bench leaderboard render' (a figure it no longer draws); run it to "
                "remove the file"
                for p in _stale_figures(leaderboard, files)
            ]
    return out


__all__ = ["VerifyError", "VerifyReport", "verify"]
