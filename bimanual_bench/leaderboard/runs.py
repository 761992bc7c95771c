"""Entries of several training runs (seeds): their files, their ``scores.json``, and its backward compatibility.

An entry holds one predictions file per run: ``predictions.npz`` (the first run, the only one of a one-seed
entry) and ``predictions.<i>.npz`` for runs ``i = 2..S``, each an ordinary compact predictions file. Its
``scores.json``:

* **one run** — the official scorer's report as before (headline at the top), plus a ``bootstrap`` block (the 95 %
  interval of the top-1 macro F1 and its replicates, :mod:`bimanual_bench.scoring.bootstrap`). An entry stored
  before the block existed has none and verifies as it was stored; it shows no interval until it is re-submitted.
* **several runs** — every figure of the headline (``Report.summary``) is the mean over runs of that run's pooled
  figure, with ``<figure>_seed_std`` (sample std, ddof 1) beside the top-1 / top-3 macro F1 and F1@k; ``runs``
  counts them; ``bootstrap`` resamples recordings once and averages the runs' scores on each resample;
  ``seed_runs`` keeps each run's full report with its file name and hash. ``predictions_sha256`` is the first run's.
"""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from ..scoring.bootstrap import bootstrap_block, mean_std, recording_counts

PREDICTIONS = "predictions.npz"
_RUN_FILE = re.compile(r"predictions\.([1-9][0-9]*)\.npz")
SEED_STD_FIELDS = ("top1_macro_f1", "top3_macro_f1", "f1@10", "f1@25", "f1@50")
"""The figures whose std over runs a several-run entry stores as ``<figure>_seed_std``."""
MAX_RUNS = 20


def run_file(i: int) -> str:
    """The predictions file of run ``i`` (0-based) in an entry folder."""
    return PREDICTIONS if i == 0 else f"predictions.{i + 1}.npz"


def run_files(e_dir: Path, problems: list[str]) -> list[str]:
    """The predictions files of an entry folder, run by run; a gap or a stray ``predictions*.npz`` is a problem."""
    found = sorted(p.name for p in e_dir.glob("predictions*.npz"))
    numbered = {}
    for name in found:
        m = _RUN_FILE.fullmatch(name)
        if name == PREDICTIONS:
            continue
        if m is None or int(m.group(1)) < 2:
            problems.append(f"{e_dir / name}: not an entry file (runs are {PREDICTIONS}, predictions.2.npz, ...)")
        else:
            numbered[int(m.group(1))] = name
    if not numbered:
        return [PREDICTIONS]
    expected = list(range(2, max(numbered) + 1))
    gaps = [i for i in expected if i not in numbered]
    if gaps or PREDICTIONS not in found:
        missing = ([] if PREDICTIONS in found else [PREDICTIONS]) + [f"predictions.{i}.npz" for i in gaps]
        problems.append(f"{e_dir}: the runs' predictions files are not consecutive: missing {missing}")
    return [run_file(i) for i in range(max(numbered))]


def scores_for_runs(
    reports: Sequence,
    compacts: Sequence,
    shas: Sequence[str],
    dataset,
    single: Mapping,
    *,
    bootstrap: bool = True,
) -> dict:
    """An entry's ``scores.json`` from each run's report, compact predictions and file hash; ``single`` is the
    one-run document of the first run (``entries.scores_document``). ``bootstrap=False``: the legacy one-run
    document without the interval (entries stored before it)."""
    counts = [recording_counts(c, dataset) for c in compacts]
    subjects = counts[0][1]
    if len(reports) == 1:
        doc = dict(single)
        if bootstrap:
            doc["bootstrap"] = bootstrap_block(counts[0][0], subjects)
        return doc
    summaries = [r.summary() for r in reports]
    head = {}
    for k in summaries[0]:
        mean, std = mean_std([s[k] for s in summaries])
        head[k] = mean
        if k in SEED_STD_FIELDS:
            head[f"{k}_seed_std"] = std
    top = {k: v for k, v in single.items() if k not in reports[0].to_dict() or k in _SHARED}
    return {
        **head,
        "runs": len(reports),
        **top,
        "bootstrap": bootstrap_block(np.stack([c[0] for c in counts]), subjects),
        "seed_runs": [
            {"predictions": run_file(i), "predictions_sha256": sha, **r.to_dict()}
            for i, (r, sha) in enumerate(zip(reports, shas))
        ],
    }


_SHARED = ("macro_averaging", "classes_without_support", "dataset", "content_hash", "folds")
"""Report fields that are the same for every run (they depend on the labels only)."""


def runs_problems(doc: Mapping, *, where: str = "scores") -> list[str]:
    """Every problem of the fields the tables read for seeds and intervals (``runs``, ``top1_macro_f1_seed_std``,
    ``bootstrap``), one message per field; an entry without them (one run, stored before intervals) has none."""
    from .meta import _SHOWN, _number

    out = []
    runs = doc.get("runs", 1)
    if isinstance(runs, bool) or not isinstance(runs, int) or not 1 <= runs <= MAX_RUNS:
        out.append(f"{where}: field 'runs' must be an integer 1..{MAX_RUNS}, got {_SHOWN.repr(runs)}")
    elif runs > 1 and not _number(doc.get("top1_macro_f1_seed_std")):
        out.append(f"{where}: field 'top1_macro_f1_seed_std' must be a number for an entry of {runs} runs")
    if "bootstrap" not in doc:
        return out
    block = doc["bootstrap"]
    if not isinstance(block, dict):
        return [*out, f"{where}: field 'bootstrap' must be an object, got {_SHOWN.repr(block)}"]
    interval = block.get("interval")
    if not (isinstance(interval, list) and len(interval) == 2 and all(_number(x) for x in interval)):
        out.append(f"{where}: field 'bootstrap.interval' must be two numbers [low, high], got {_SHOWN.repr(interval)}")
    replicates = block.get("replicates")
    if not (isinstance(replicates, list) and replicates and all(_number(x) for x in replicates)):
        out.append(f"{where}: field 'bootstrap.replicates' must be a non-empty list of numbers")
    out += [
        f"{where}: field 'bootstrap.{k}' missing"
        for k in ("method", "metric", "recordings", "resamples", "seed")
        if k not in block
    ]
    return out


def n_runs(scores: Mapping) -> int:
    """How many runs (seeds) an entry's ``scores.json`` describes."""
    return int(scores.get("runs", 1))


def entry_bootstrap(e_dir: str | Path, dataset) -> dict:
    """The ``bootstrap`` block of a stored entry computed from its predictions files (what ``submit`` stores; for an
    entry stored before the block existed, the interval it would have)."""
    from ..predictions import read_predictions

    problems: list[str] = []
    names = run_files(Path(e_dir), problems)
    if problems:
        from .predictions import SubmissionError

        raise SubmissionError("; ".join(problems))
    counts = [recording_counts(read_predictions(Path(e_dir) / n, dataset), dataset) for n in names]
    return bootstrap_block(np.stack([c[0] for c in counts]) if len(counts) > 1 else counts[0][0], counts[0][1])


__all__ = [
    "MAX_RUNS",
    "PREDICTIONS",
    "SEED_STD_FIELDS",
    "entry_bootstrap",
    "n_runs",
    "runs_problems",
    "run_file",
    "run_files",
    "scores_for_runs",
]
