"""A ``reproduce`` run folder: its layout, defined once, and the checked reads of its records.

Layout (what :mod:`baselines.reproduce` writes; :mod:`baselines.submission`, :mod:`baselines.robustness` and
:mod:`baselines.seeds` read it)::

    run.json                         the run's identity (dataset id + content hash, preset, seed, overrides)
    models/<model>/fold_<k>/         weights.pt, checkpoint.json, predictions.npz, result.json (written last)
    predictions/<model>.npz          the model's predictions for every test recording of the folds run
    reports/<model>.json             the official scorer's full report
    failures.json                    only after a run with failed pairs

A pair is *finished* when its ``result.json`` exists (it is written last); a pair folder with other files only is
*partial* (:func:`clear_partial` removes them before the pair is redone). Every JSON record is read with
the bounded reader (:func:`bimanual_bench.jsonread.read_json_file`) and checked for the fields its reader needs
(:meth:`RunFolder.read_run`, :meth:`RunFolder.read_result`); a problem is the caller's error type, naming the file
and every missing or mistyped field.
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path

from bimanual_bench.jsonread import read_json_file

from .early_stopping import stopped_by
from .graph_network.checkpoint import META, WEIGHTS, field_problems

RUN, RESULT, PREDICTIONS, FAILURES = "run.json", "result.json", "predictions.npz", "failures.json"
RUN_FORMAT = "bimanual-bench-baselines/reproduce"
RUN_FORMAT_VERSION = 1
MAX_RUN_BYTES = 16 << 20
"""Upper bound of a ``run.json`` read back (a few hundred bytes, plus the stopping record of every pair)."""
MAX_RESULT_BYTES = 64 * 1024 * 1024
"""Upper bound of a pair's ``result.json`` read back (its training history: well under a megabyte)."""
RUN_FIELDS = {
    "dataset": dict,
    "dataset.id": str,
    "dataset.content_hash": str,
    "preset": str,
    "seed": int,
    "overrides": dict,
}
"""The fields of ``run.json`` its readers need (dotted: nested), with their JSON types."""
RESULT_FIELDS = {"seed": int, "training": dict, "training.best_val_loss": (int, float)}
"""The fields of a pair's ``result.json`` its readers need."""
STOP_FIELDS = {"training": dict, "training.history": list}
"""The fields of a pair's ``result.json`` :meth:`RunFolder.stopping_record` reads."""


def clear_partial(pair: Path) -> None:
    """Remove a pair folder's files (and temporary files) so that the pair can be redone from nothing."""
    if not pair.exists():
        return
    for child in pair.iterdir():
        if child.name in (WEIGHTS, META, PREDICTIONS, RESULT) or child.name.endswith(".tmp"):
            child.unlink()


class RunFolder:
    """The files of one ``reproduce`` run folder (``path``); nothing is read or written until asked."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)

    def __repr__(self) -> str:
        return f"RunFolder({str(self.path)!r})"

    @property
    def run_json(self) -> Path:
        return self.path / RUN

    @property
    def failures(self) -> Path:
        return self.path / FAILURES

    def pair(self, model: str, fold: int) -> Path:
        """The folder of the (model, fold) pair."""
        return self.path / "models" / model / f"fold_{fold}"

    def predictions(self, model: str) -> Path:
        """A model's pooled test predictions."""
        return self.path / "predictions" / f"{model}.npz"

    def report(self, model: str) -> Path:
        return self.path / "reports" / f"{model}.json"

    def is_run(self) -> bool:
        """Whether the folder holds a ``run.json`` (a reproduce run, not a multi-seed folder of them)."""
        return self.run_json.is_file()

    def finished(self, model: str, fold: int) -> bool:
        """Whether the pair is finished (its ``result.json``, written last, exists)."""
        return (self.pair(model, fold) / RESULT).exists()

    def finished_models(self, folds: Iterable[int]) -> list[str]:
        """The models of the run that finished every fold of ``folds``, sorted by name."""
        folds = list(folds)
        return [
            d.name
            for d in sorted((self.path / "models").glob("*"))
            if all((d / f"fold_{f}" / RESULT).is_file() for f in folds)
        ]

    def read_record(self, path: Path, fields: dict, *, what: str, max_bytes: int, error: type[Exception]) -> dict:
        """A JSON object of the folder with the ``fields`` (dotted: nested) its reader needs; an ``error`` naming
        the file and every missing or mistyped field otherwise."""
        record = read_json_file(path, what=what, max_bytes=max_bytes, error=error)
        if not isinstance(record, dict):
            raise error(f"{path}: must be a JSON object, got {type(record).__name__}")
        problems = field_problems(record, fields)
        if problems:
            raise error(f"{path}: {'; '.join(problems)}")
        return record

    def read_run(self, error: type[Exception], fields: dict = RUN_FIELDS) -> dict:
        """``run.json``, checked (a folder without one is not a run folder: an ``error`` saying so)."""
        if not self.run_json.exists():
            raise error(f"{self.path}: not a reproduce run folder (no run.json)")
        return self.read_record(self.run_json, fields, what="run record", max_bytes=MAX_RUN_BYTES, error=error)

    def read_result(self, model: str, fold: int, error: type[Exception], fields: dict = RESULT_FIELDS) -> dict:
        """A finished pair's ``result.json``, checked."""
        path = self.pair(model, fold) / RESULT
        return self.read_record(path, fields, what="pair result", max_bytes=MAX_RESULT_BYTES, error=error)

    def stopping_record(self, pairs: Iterable[tuple[str, int]], error: type[Exception]) -> dict[str, dict[str, dict]]:
        """Why and when each finished pair stopped training, from its ``result.json``: ``{model: {fold:
        {"stopped_by": "rule" | "cap", "best_iteration", "iterations", "best_val_loss", "val_curve": [[iteration,
        val_loss], ...]}}}`` (a long-context pair's curve holds both stages, its second stage's iterations counted
        after the first's)."""
        record: dict[str, dict[str, dict]] = {}
        for model, fold in pairs:
            t = self.read_result(model, fold, error, STOP_FIELDS)["training"]
            curve, offset, stage = [], 0, None
            for h in t["history"]:
                if h.get("stage") != stage and curve and h.get("stage") is not None:
                    offset = curve[-1][0]  # a new stage restarts its iteration count
                stage = h.get("stage")
                curve.append([h["iteration"] + offset, h["val_loss"]])
            record.setdefault(model, {})[str(fold)] = {
                "stopped_by": stopped_by(t["stopped_early"]),
                "best_iteration": t["best_iteration"],
                "iterations": t["iterations"],
                "best_val_loss": t["best_val_loss"],
                "val_curve": curve,
            }
        return record
