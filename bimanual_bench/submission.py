"""Per-fold training to a leaderboard submission, the documented path (docs/classifier.md):

.. code-block:: python

    from bimanual_bench.submission import check_meta, run_folds

    check_meta(meta, "bimacs-sim-v2")  # before any training: every field you must give, checked now
    run = run_folds(train, "bimacs-sim-v2", meta=meta, out="runs/my-method")  # train(dataset, fold) -> agent
    sub = run.submission(meta, "runs/my-method/submission.npz")  # then: bimanual-bench submit ... (sub.command)

:func:`run_folds` trains one agent per fold (your ``train(dataset, fold)``, which may use that fold's training and
validation recordings only), predicts the fold's test recordings, scores its validation recordings
(:func:`~bimanual_bench.scoring.recording_scores`) and measures its online latency (one ``act`` call per frame on
the first test recording), and writes each fold to ``out`` as soon as it is done (``fold_<k>.npz``: the test
predictions; ``fold_<k>.json``: validation scores and latencies), so a crash loses at most the fold in progress and
a second call with the same ``out`` resumes after the folds already there. :meth:`FoldRun.submission` merges the
folds and fills in what the metadata needs from the run (``validation``, ``latency_ms_median``/``_p95``).
"""

from __future__ import annotations

import json
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import __version__
from .agents import Agent
from .atomic import write_text_atomic
from .data import Dataset, load_dataset
from .errors import BimanualBenchError
from .evaluation import evaluate
from .leaderboard.entries import Submission, _load, default_hardware, make_submission
from .leaderboard.meta import MetadataError, validate_meta
from .predictions import load_predictions, save_predictions
from .scoring import recording_scores
from .splits import FOLDS

FILLED_IN: tuple[str, ...] = (
    "validation",
    "latency_ms_median",
    "latency_ms_p95",
    "latency_batched",
    "hardware",
    "package_version",
    "dataset",
    "content_hash",
)
"""Metadata fields the run and :func:`~bimanual_bench.leaderboard.make_submission` fill in (given ones are kept)."""
VALIDATION_METRICS: tuple[str, ...] = ("top1_macro_f1", "top3_macro_f1")
"""The validation scores recorded per fold."""


def _dataset(dataset: str | Dataset) -> Dataset:
    return dataset if isinstance(dataset, Dataset) else _load(dataset, None, progress=False)


def check_meta(meta: Mapping, dataset: str | Dataset, *, where: str = "meta") -> dict:
    """Check ``meta`` before the expensive run: every field except those the run fills in (:data:`FILLED_IN`).

    Raises :class:`~bimanual_bench.leaderboard.MetadataError` naming every missing, unknown or malformed field, or
    a dataset without a leaderboard; returns a copy of ``meta``.
    """
    if not isinstance(meta, Mapping):
        raise MetadataError(f"{where}: metadata must be a mapping (a dict), got {type(meta).__name__}")
    dataset = _dataset(dataset)
    probe = {
        "validation": {str(f): {"top1_macro_f1": 0.0} for f in FOLDS},
        "latency_ms_median": 1.0,
        "latency_ms_p95": 1.0,
        "hardware": default_hardware(),
        "package_version": __version__,
        "dataset": dataset.id,
        "content_hash": dataset.content_hash,
        "paper": None,
        **dict(meta),
    }
    validate_meta(probe, dataset=dataset, where=where)
    return dict(meta)


@dataclass
class FoldRun:
    """The merged result of :func:`run_folds`: test predictions of every fold run, validation scores, latency."""

    dataset: Dataset
    predictions: dict[str, np.ndarray]
    validation: dict[str, dict[str, float]]
    latencies_ms: np.ndarray
    folds: tuple[int, ...] = field(default=())

    @property
    def latency_ms_median(self) -> float:
        return float(np.median(self.latencies_ms))

    @property
    def latency_ms_p95(self) -> float:
        return float(np.percentile(self.latencies_ms, 95))

    def meta(self, meta: Mapping) -> dict:
        """``meta`` with this run's validation scores and online latency filled in (fields given are kept)."""
        return {
            "validation": self.validation,
            "latency_ms_median": self.latency_ms_median,
            "latency_ms_p95": self.latency_ms_p95,
            "latency_batched": False,
            **dict(meta),
        }

    def submission(self, meta: Mapping, path: str | Path) -> Submission:
        """Write the submission files (``path``, ``<stem>.meta.json``); needs all 6 folds."""
        missing = [f for f in FOLDS if f not in self.folds]
        if missing:
            raise BimanualBenchError(f"a submission needs all 6 folds; this run lacks fold(s) {missing}")
        return make_submission(self.predictions, self.meta(meta), path, dataset=self.dataset)


def _fold_files(out: Path, fold: int) -> tuple[Path, Path]:
    return out / f"fold_{fold}.npz", out / f"fold_{fold}.json"


def run_fold(
    train: Callable[[Dataset, int], Agent], dataset: Dataset, fold: int, *, progress: bool = False
) -> tuple[dict[str, np.ndarray], dict[str, float], np.ndarray]:
    """Train fold ``fold``'s agent and return its test predictions, validation scores and online latencies (ms)."""
    agent = train(dataset, fold)
    batched = callable(getattr(agent, "act_batch", None))
    test = evaluate(agent, dataset, folds=[fold], batched=batched, progress=progress)
    val = evaluate(agent, dataset, folds=[fold], split="validation", batched=batched, progress=False)
    scores = recording_scores(val.predictions, dataset, dataset.fold(fold).validation)
    first = dataset.fold(fold).test[:1]
    online = evaluate(agent, dataset, folds=[fold], recordings=first, progress=False)  # one act call per frame
    return test.predictions, {k: float(scores[k]) for k in VALIDATION_METRICS}, online.latencies_ms


def run_folds(
    train: Callable[[Dataset, int], Agent],
    dataset: str | Dataset,
    *,
    meta: Mapping | None = None,
    folds: Iterable[int] = FOLDS,
    out: str | Path | None = None,
    progress: bool = True,
) -> FoldRun:
    """Train and predict fold by fold (``train(dataset, fold) -> agent``), saving each fold to ``out`` when done.

    ``meta`` is checked first (:func:`check_meta`), before any training. With ``out``, a fold whose files are
    already there is read back instead of trained again (delete them to retrain).
    """
    if not isinstance(dataset, Dataset):
        dataset = load_dataset(dataset, progress=progress)
    if meta is not None:
        check_meta(meta, dataset)
    folds = tuple(folds)
    out = None if out is None else Path(out)
    predictions: dict[str, np.ndarray] = {}
    validation: dict[str, dict[str, float]] = {}
    latencies = []
    for fold in folds:
        files = None if out is None else _fold_files(out, fold)
        if files is not None and files[0].is_file() and files[1].is_file():
            preds = load_predictions(files[0])
            info = json.loads(files[1].read_text(encoding="utf-8"))
            if info.get("dataset") != dataset.id or info.get("content_hash") != dataset.content_hash:
                raise BimanualBenchError(
                    f"{files[1]}: fold {fold} was run on {info.get('dataset')!r} (hash "
                    f"{str(info.get('content_hash'))[:12]}), not {dataset.id} ({dataset.content_hash[:12]}); "
                    "use another out folder"
                )
            val, lat = info["validation"], np.asarray(info["latencies_ms"], dtype=np.float64)
            if progress:
                print(f"fold {fold}: read back from {files[0]}")
        else:
            preds, val, lat = run_fold(train, dataset, fold, progress=progress)
            if files is not None:
                files[0].parent.mkdir(parents=True, exist_ok=True)
                save_predictions(files[0], preds)
                info = {
                    "dataset": dataset.id,
                    "content_hash": dataset.content_hash,
                    "validation": val,
                    "latencies_ms": [float(x) for x in lat],
                }
                write_text_atomic(files[1], json.dumps(info) + "\n")
            if progress:
                shown = ", ".join(f"{k} {v:.3f}" for k, v in val.items())
                print(f"fold {fold}: validation {shown}; online latency {np.median(lat):.3g} ms median")
        predictions |= preds
        validation[str(fold)] = val
        latencies.append(lat)
    return FoldRun(dataset, predictions, validation, np.concatenate(latencies), folds)


__all__ = ["FILLED_IN", "VALIDATION_METRICS", "FoldRun", "check_meta", "run_fold", "run_folds"]
