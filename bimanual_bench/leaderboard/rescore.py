"""``bimanual-bench leaderboard rescore``: rewrite every entry's ``scores.json`` from its stored predictions.

For a change of the official scorer (a rule, a new field): each entry is re-scored exactly as ``verify`` does, the
entries whose stored scores differ get the fresh ``scores.json`` (under the leaderboard's lock, atomically), the
tables are re-rendered, and every number that moved is listed (entry, field, old, new). ``--dry-run`` lists without
writing. Entries with a problem ``verify`` would report are left alone and reported.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

from ..atomic import folder_lock, write_text_atomic
from ..errors import BimanualBenchError
from ..scoring import score
from ..splits import FOLDS
from .entries import (
    DEFAULT_LEADERBOARD,
    PREDICTIONS,
    SCORES,
    _json_text,
    _load,
    _read_entry,
    _render,
    _sha256,
    _visible_dirs,
    scores_document,
)
from .runs import run_files, scores_for_runs
from .verify import _stored_predictions


@dataclass
class RescoreReport:
    """What ``rescore`` changed: one ``(entry, field, old, new)`` per moved number, and the problems it skipped."""

    entries: list[str] = field(default_factory=list)
    changed: list[tuple[str, str, object, object]] = field(default_factory=list)
    problems: list[str] = field(default_factory=list)

    def text(self) -> str:
        lines = [f"leaderboard rescore: {len(self.entries)} entries re-scored"]
        if not self.changed:
            lines.append("no stored number moved")
        else:
            moved = sorted({c[0] for c in self.changed})
            lines.append(f"{len(self.changed)} stored value(s) moved in {len(moved)} entries:")
            lines += [f"  {e}  {f}: {old!r} -> {new!r}" for e, f, old, new in self.changed]
        lines += [f"  problem: {p}" for p in self.problems]
        return "\n".join(lines)


def _moved(stored, fresh, path: str = "") -> list[tuple[str, object, object]]:
    """``(field, old, new)`` of every leaf where the documents differ (floats within 1e-9 are equal)."""
    if isinstance(fresh, dict) and isinstance(stored, dict):
        out = [m for k in fresh for m in _moved(stored.get(k), fresh[k], f"{path}{k}.")]
        return out + [(f"{path}{k}", stored[k], None) for k in stored if k not in fresh]
    if isinstance(fresh, list) and isinstance(stored, list) and len(fresh) == len(stored):
        return [m for i, (a, b) in enumerate(zip(stored, fresh)) for m in _moved(a, b, f"{path}{i}.")]
    name = path.rstrip(".")
    if isinstance(fresh, float) and isinstance(stored, int | float) and not isinstance(stored, bool):
        return [] if math.isclose(stored, fresh, rel_tol=0.0, abs_tol=1e-9) else [(name, stored, fresh)]
    return [] if stored == fresh and type(stored) is type(fresh) else [(name, stored, fresh)]


def rescore(
    leaderboard: str | Path = DEFAULT_LEADERBOARD,
    *,
    root: str | Path | None = None,
    dry_run: bool = False,
    progress: bool = False,
) -> RescoreReport:
    """Re-score every entry of ``leaderboard`` and rewrite the ``scores.json`` that differ (not with ``dry_run``)."""
    leaderboard = Path(leaderboard)
    if not leaderboard.is_dir():
        raise BimanualBenchError(f"{leaderboard}: not a leaderboard folder (--leaderboard)")
    out = RescoreReport()
    updates: dict[Path, dict] = {}
    for ds_dir in _visible_dirs(leaderboard):
        e_dirs = _visible_dirs(ds_dir)
        if not e_dirs:
            continue
        dataset = _load(ds_dir.name, root, progress)
        for e_dir in e_dirs:
            name = f"{ds_dir.name}/{e_dir.name}"
            problems: list[str] = []
            meta, stored = _read_entry(e_dir, problems, dataset=dataset)
            names = run_files(e_dir, problems) if (e_dir / PREDICTIONS).is_file() else []
            runs = [_stored_predictions(e_dir / n, dataset, problems) for n in names]
            if problems or not runs:
                out.problems += problems or [f"{e_dir}: no {PREDICTIONS}"]
                continue
            out.entries.append(name)
            compacts = [r[2] for r in runs]
            reports = [score(c.scores(dataset), dataset, FOLDS) for c in compacts]
            shas = [_sha256(r[0]) for r in runs]
            single = scores_document(reports[0], meta, entry=e_dir.name, predictions_sha256=shas[0])
            legacy = len(runs) == 1 and "bootstrap" not in stored  # stored before intervals: keeps none
            fresh = scores_for_runs(reports, compacts, shas, dataset, single, bootstrap=not legacy)
            moved = _moved(stored, fresh)
            if moved:
                out.changed += [(name, f, old, new) for f, old, new in moved]
                updates[e_dir / SCORES] = fresh
    if updates and not dry_run:
        with folder_lock(leaderboard):
            for path, doc in updates.items():
                write_text_atomic(path, _json_text(doc))
            _render(leaderboard)
    return out


def headline_changes(report: RescoreReport) -> list[tuple[str, str, object, object]]:
    """The moved numbers without the bootstrap replicates and confusion cells (the table a change is reported by)."""
    return [c for c in report.changed if not c[1].startswith(("bootstrap.replicates", "confusion"))]


__all__ = ["RescoreReport", "headline_changes", "rescore"]
