"""``reproduce``: the paper's Tables I and II — every model trained and tested on every fold, scored officially.

For each (model, fold) pair: train on the fold's training recordings with early stopping on its validation
recordings (:func:`baselines.graph_network.train`), then — only then — predict both hands of every frame of the
fold's test subject. The pooled predictions of each model are scored by :func:`bimanual_bench.scoring.score`.

Layout of ``--out`` (its records and paths: :class:`baselines.run_folder.RunFolder`; the tables and figures:
:mod:`baselines.run_tables`)::

    run.json                         dataset id + content hash, preset, seed, overrides (fixed for the folder);
                                     after the pairs, "training": per (model, fold) stopped by the rule or the
                                     cap, best iteration, validation-loss curve (also in reports/<model>.json)
    models/<model>/fold_<k>/         weights.pt, checkpoint.json, predictions.npz, result.json (written last)
    predictions/<model>.npz          the model's predictions for every test recording of the folds run
    reports/<model>.json             the official scorer's full report
    table_i.md, table_i.json         Table I (per class P/R/F1, top-1 | top-3) of the reference model
    table_ii.md, table_ii.json       Table II (macro F1 top-1 / top-3, per-fold spread, segmental F1@k)
    figures/confusion_<model>_top{1,3}.png, figures/timeline.png
    figures/val_loss_<model>.png     the validation-loss curves of every fold (dashed: stopped by the cap)
    failures.json                    only after a run with failed pairs: each pair's error (removed by a full run)

A warning names every pair that hit the iteration cap instead of its stopping rule.

With ``--seeds K`` (:func:`baselines.seeds.reproduce_seeds`) ``--out DIR`` holds one such folder per seed,
``DIR/seed_<s>/``, and Table II as mean ± std over the seeds (``DIR/seeds.json``, ``DIR/table_ii.md``).

Every file is written atomically (temporary file, then rename). A pair is finished when its ``result.json``
exists; re-running skips finished pairs after checking that they were made with the same configuration, dataset
hash and seed, and redoes a pair whose folder holds only partial files. A folder made with another dataset hash,
preset, seed or configuration is an error, never a silent mix.

Each pair to run is one task of an executor (:mod:`baselines.executors`): ``local`` (default) runs them here one
after another and stops at the first error; ``ray`` runs each as a Ray task (:func:`run_pair_job`, which loads the
dataset itself by id), retries a failed one once and lets the others finish. With failed pairs, everything that
does not need them is still written — the finished pairs' folders, and ``predictions/``, ``reports/`` and the
confusion figures of every model whose pairs all finished — but not Table I, Table II or the timeline (they need
every pair; earlier files of those names are left as they were), and :class:`PairsFailedError` is raised naming
the failed pairs; ``failures.json`` keeps their errors. Re-running the same command runs only the missing pairs.
"""

from __future__ import annotations

import contextlib
import os
import socket
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch

from bimanual_bench.atomic import write_json_atomic
from bimanual_bench.errors import BimanualBenchError
from bimanual_bench.jsonread import read_json_file
from bimanual_bench.predictions import load_predictions, save_predictions
from bimanual_bench.registry import DATASETS, SPECS
from bimanual_bench.scoring import Report
from bimanual_bench.splits import FOLDS, SplitError, parse_folds

from . import registry
from .devices import pick_device
from .executors import Executor, Task, make_executor
from .experiment import ConfigError, ExperimentConfig
from .graph_network.checkpoint import WEIGHTS, CheckpointError, read_meta, save_checkpoint, sha256_file
from .presets import PRESETS
from .registry import MODELS, experiment
from .run_folder import (
    MAX_RESULT_BYTES,
    MAX_RUN_BYTES,
    PREDICTIONS,
    RESULT,
    RUN_FORMAT,
    RUN_FORMAT_VERSION,
    RunFolder,
    clear_partial,
)
from .run_tables import failures_record, write_model, write_tables

FAIL_PAIRS_ENV = "BIMANUAL_BENCH_BASELINES_FAIL_PAIRS"
"""Test hook: ``model:fold[,model:fold...]`` pairs whose task raises at its start (read by :func:`reproduce`)."""


class ReproduceError(BimanualBenchError, ValueError):
    """Bad arguments or an output folder that holds results of another run."""


@dataclass(frozen=True)
class PairFailure:
    """A (model, fold) pair whose task failed on every attempt."""

    model: str
    fold: int
    error: str
    attempts: int
    traceback: str | None = None

    def __str__(self) -> str:
        return f"{self.model} fold {self.fold} ({self.error}; {self.attempts} attempt{'s' * (self.attempts > 1)})"


class PairsFailedError(BimanualBenchError):
    """Some pairs failed; everything that did not need them was written (``result`` says what ran)."""

    def __init__(self, result: ReproduceResult) -> None:
        self.result = result
        self.failures = list(result.failed)
        total = len(result.ran) + len(result.skipped) + len(self.failures)
        written = ", ".join(result.complete_models) or "none"
        super().__init__(
            f"{len(self.failures)} of {total} pairs failed:\n"
            + "".join(f"  {f}\n" for f in self.failures)
            + f"Finished pairs are kept in {result.out}/models; predictions and reports written for: {written}; "
            "Tables I and II not written (they need every pair). Errors with tracebacks: "
            f"{RunFolder(result.out).failures}. "
            "Re-run the same command to run only the missing pairs."
        )


# -- arguments --------------------------------------------------------------------------------------------------------
def parse_models(text: str | Sequence[str]) -> tuple[str, ...]:
    """Models from ``"reference,contact"`` (or a sequence of names), in the given order, de-duplicated."""
    names = [m.strip() for m in text.split(",")] if isinstance(text, str) else list(text)
    known = registry.reproducible()
    out = []
    for name in names:
        if name not in known:
            raise ReproduceError(f"unknown model {name!r}; expected one of {list(known)}")
        if name not in out:
            out.append(name)
    if not out:
        raise ReproduceError("no models given")
    return tuple(out)


def pair_seed(seed: int, fold: int) -> int:
    """The seed of one (model, fold) pair, ``100 * seed + fold``: every model of a fold gets the same one (paired
    comparison); also the per-frame baselines' seed of fold ``fold`` (:mod:`baselines.submission`, ``template``)."""
    return seed * 100 + fold


def check_arguments(preset, models, folds, device=None, overrides=None, *, executor: Executor | None = None):
    """Validate the arguments of :func:`reproduce`: ``(models, folds, device, configs)`` or a ReproduceError.

    The device is checked by the ``executor`` (default local: against this machine's torch).
    """
    if preset not in PRESETS:
        raise ReproduceError(f"unknown preset {preset!r}; expected one of {list(PRESETS)}")
    models = parse_models(models)
    try:
        folds = parse_folds(folds)
    except SplitError as exc:
        raise ReproduceError(str(exc)) from None
    device = pick_device(device) if executor is None else executor.resolve_device(device)
    try:
        configs = {m: experiment(m, preset, **dict(overrides or {})) for m in models}
    except ConfigError as exc:
        raise ReproduceError(str(exc)) from None
    return models, folds, device, configs


def _check_folds_exist(dataset, folds) -> None:
    for f in folds:
        split = dataset.fold(f)
        for name in ("train", "validation", "test"):
            if not split.split(name):
                raise ReproduceError(
                    f"{dataset.id}: fold {f} has no {name} recordings"
                    + (f" (no recordings of subject {f})" if name == "test" else "")
                )


# -- results ----------------------------------------------------------------------------------------------------------
@dataclass
class ReproduceResult:
    reports: dict[str, Report]
    out: Path
    folds: tuple[int, ...]
    ran: list[tuple[str, int]] = field(default_factory=list)
    skipped: list[tuple[str, int]] = field(default_factory=list)
    wall_seconds: float = 0.0
    files: list[Path] = field(default_factory=list)
    failed: list[PairFailure] = field(default_factory=list)
    complete_models: list[str] = field(default_factory=list)  # models whose pairs all finished (reports written)
    started: float = field(default_factory=time.perf_counter)  # perf_counter() at the start of the call


def _run_record(dataset, preset: str, seed: int, overrides: dict) -> dict:
    return {
        "format": RUN_FORMAT,
        "format_version": RUN_FORMAT_VERSION,
        "dataset": {"id": dataset.id, "content_hash": dataset.content_hash},
        "preset": preset,
        "seed": seed,
        "overrides": overrides,
    }


def _check_run(out: Path, record: dict) -> None:
    """Refuse an ``out`` this run must not write into: a file, a folder of other files (they would be overwritten:
    ``table_i.md``, ``figures/``), or the folder of another run."""
    path = RunFolder(out).run_json
    if os.path.lexists(out) and not out.is_dir():
        raise ReproduceError(f"{out}: exists and is not a folder; --out must be a new or empty folder or a run folder")
    if not os.path.lexists(path):
        if out.is_dir() and any(out.iterdir()):
            raise ReproduceError(
                f"{out}: not empty and holds no run.json, so not a reproduce run folder (its files would be "
                "overwritten); use a new or empty --out"
            )
        return
    old = read_json_file(path, what="run record", max_bytes=MAX_RUN_BYTES, error=ReproduceError)
    if not isinstance(old, dict) or old.get("format") != RUN_FORMAT:  # [1], "x": not a run record either
        raise ReproduceError(f"{path}: not a reproduce run folder; use another --out")
    for key, label in (("dataset", "dataset"), ("preset", "preset"), ("seed", "seed"), ("overrides", "overrides")):
        if old.get(key) != record[key]:
            raise ReproduceError(
                f"{out} holds results of another run ({label} {old.get(key)!r}, this run {record[key]!r}); "
                "use a fresh --out or delete that folder — results of different runs are never mixed"
            )


def _finished(pair: Path, config: ExperimentConfig, dataset, seed: int) -> bool:
    """True if the pair is done and consistent; False if it has to be (re)done; an error if it is stale."""
    result_path = pair / RESULT
    if not result_path.exists():
        return False
    result = read_json_file(result_path, what="pair result", max_bytes=MAX_RESULT_BYTES, error=ReproduceError)
    if not isinstance(result, dict):
        raise ReproduceError(
            f"{result_path}: a JSON {type(result).__name__}, expected an object; delete {pair} to redo it"
        )
    where = str(pair)
    if result.get("dataset") != {"id": dataset.id, "content_hash": dataset.content_hash}:
        raise ReproduceError(f"{where}: made from another dataset ({result.get('dataset')}); use a fresh --out")
    if result.get("config") != config.to_dict():
        raise ReproduceError(f"{where}: made with another configuration; use a fresh --out")
    if result.get("seed") != seed:
        raise ReproduceError(f"{where}: made with seed {result.get('seed')}, this run uses {seed}")
    try:
        meta = read_meta(pair)
    except CheckpointError as exc:
        raise ReproduceError(str(exc)) from None
    for name, digest in ((PREDICTIONS, result.get("predictions_sha256")), (WEIGHTS, meta.get("weights_sha256"))):
        path = pair / name
        if not path.exists() or sha256_file(path) != digest:
            raise ReproduceError(f"{path}: missing or changed since {RESULT} was written; delete {pair} to redo it")
    return True


def _run_pair(dataset, fold: int, config: ExperimentConfig, seed: int, pair: Path, device: str, progress: bool):
    """Train, predict and save one pair into ``pair``: ``(predictions, summary line)``."""
    split = dataset.fold(fold)
    label = f"{config.model_name} fold {fold}"
    impl = registry.family(config.model_name)
    result = impl.train(dataset, split, config, seed=seed, device=device, progress=progress, desc=f"train {label}")
    t0 = time.perf_counter()
    preds = impl.predict(
        result.model, dataset, split.test, config, device=device, progress=progress, desc=f"test {label}"
    )
    predict_seconds = time.perf_counter() - t0
    meta = {
        "config": config.to_dict(),
        "dataset": {"id": dataset.id, "content_hash": dataset.content_hash},
        "fold": fold,
        "seed": seed,
        "training": {k: v for k, v in result.summary().items() if k != "history"},
    }
    save_checkpoint(pair, result.model, meta)
    save_predictions(pair / PREDICTIONS, preds)
    record = {
        **meta,
        "model": config.model_name,
        "training": result.summary(),
        "predict_seconds": round(predict_seconds, 2),
        "device": device,
        "torch_threads": torch.get_num_threads(),
        "predictions_sha256": sha256_file(pair / PREDICTIONS),
    }
    write_json_atomic(pair / RESULT, record)
    message = (
        f"{label}: {result.iterations} iterations ({result.samples_seen} samples) in {result.seconds:.1f} s, "
        f"best val loss {result.best_val_loss:.4f} at iteration {result.best_iteration}; "
        f"test predicted in {predict_seconds:.1f} s"
    )
    return preds, message


_LOADED: dict = {}  # (dataset id, root) -> Dataset, per worker process


def _load_cached(dataset_id: str, root: str | None):
    key = (dataset_id, root)
    if key not in _LOADED:
        import bimanual_bench

        _LOADED.clear()  # one dataset per worker process at a time
        _LOADED[key] = bimanual_bench.load_dataset(dataset_id, root=root, progress=False)
    return _LOADED[key]


def run_pair_job(
    dataset_id: str,
    root: str | None,
    fold: int,
    config: dict,
    seed: int,
    pair_dir: str,
    device: str | None,
    *,
    content_hash: str | None = None,
    threads: int | None = None,
    dataset=None,
    progress: bool = False,
    log: Callable[[str], None] | None = None,
    return_predictions: bool = False,
    inject_failure: bool = False,
) -> dict:
    """Train and test one (model, fold) pair into ``pair_dir``: the unit of work an executor runs.

    Picklable (a top-level function of ids, a config dict and paths): a remote worker loads the dataset itself with
    :func:`bimanual_bench.load_dataset` (from its cache, once per worker process) and refuses one whose content hash
    differs from ``content_hash``. An in-process run passes the loaded ``dataset``. ``threads`` sets torch's thread
    count first (deterministic results across workers). Returns ``{"message", "node", "predictions"}`` (predictions
    only with ``return_predictions``; otherwise they are in ``pair_dir``). ``inject_failure`` is the test hook of
    :data:`FAIL_PAIRS_ENV`.
    """
    node = socket.gethostname()
    cfg = ExperimentConfig.from_dict(config)
    if inject_failure:
        raise RuntimeError(f"injected failure of {cfg.model_name} fold {fold} on {node} (test hook {FAIL_PAIRS_ENV})")
    if threads is not None:
        torch.set_num_threads(threads)
    device = pick_device(device)
    if dataset is None:
        dataset = _load_cached(dataset_id, root)
    if content_hash is not None and dataset.content_hash != content_hash:
        raise ReproduceError(
            f"{dataset_id} on {node} has content hash {dataset.content_hash[:12]}, the driver's is {content_hash[:12]}:"
            " every node must load the same version of the dataset"
        )
    pair = Path(pair_dir)
    clear_partial(pair)
    preds, message = _run_pair(dataset, fold, cfg, seed, pair, device, progress)
    if log is not None:
        log(message)
    return {"message": message, "node": node, "predictions": preds if return_predictions else None}


def _injected_failures() -> set[tuple[str, int]]:
    out = set()
    for item in os.environ.get(FAIL_PAIRS_ENV, "").split(","):
        model, sep, fold = item.strip().partition(":")
        if sep and fold.strip().isdigit():
            out.add((model.strip(), int(fold)))
    return out


def _dataset_root(dataset, root) -> str | None:
    """The KIT folder a remote worker loads ``dataset`` from: ``root`` if given, else the dataset's own."""
    root = root if root is not None else getattr(dataset, "root", None)
    return None if root is None else str(root)


def _check_loadable(dataset, root) -> None:
    """A remote worker loads the dataset by id: it has to be a registered one, with its root if it needs one."""
    if dataset.id not in SPECS:
        raise ReproduceError(
            f"dataset {dataset.id!r} is not a registered dataset ({list(DATASETS)}): remote workers load the dataset "
            "by id, so use the local executor for an in-memory dataset"
        )
    if SPECS[dataset.id].needs_root and _dataset_root(dataset, root) is None:
        raise ReproduceError(f"{dataset.id}: pass root=<KIT folder> (--root), a path every node can read")


def _collect(outcome, out: Path, config: ExperimentConfig, dataset, seed: int) -> dict[str, np.ndarray]:
    """A finished task's predictions: as returned in process, else read back from ``out`` after checking the pair."""
    value = outcome.value
    if value.get("predictions") is not None:
        return value["predictions"]
    pair = RunFolder(out).pair(*outcome.task.key)
    if not _finished(pair, config, dataset, seed):
        raise ReproduceError(
            f"the task ran on {value.get('node')}, but {pair / RESULT} is not here: --out must be a folder that every "
            "node of the cluster reaches at the same path (a shared file system)"
        )
    return load_predictions(pair / PREDICTIONS)


@dataclass
class RunPlan:
    """What a :func:`reproduce` call will do, checked before anything runs (:func:`plan_run`)."""

    dataset: Any
    out: Path
    preset: str
    seed: int
    models: tuple[str, ...]
    folds: tuple[int, ...]
    configs: dict[str, ExperimentConfig]
    record: dict  # run.json's identity
    executor: Executor
    order: list[tuple[str, int]]  # every (model, fold) pair, in the order of the tables
    tasks: list[Task]  # the pairs to run
    reused: dict[tuple[str, int], dict[str, np.ndarray]]  # the predictions of the pairs finished earlier


def plan_run(
    dataset,
    *,
    preset: str,
    models: Sequence[str],
    folds: Iterable[int] | str,
    out: str | Path,
    device: str | None,
    seed: int,
    overrides: dict | None,
    progress: bool,
    log: Callable[[str], None],
    executor: str | Executor,
    root: str | Path | None,
) -> RunPlan:
    """Check the arguments and the output folder, write ``run.json`` for a new folder, reuse the pairs finished
    earlier and make one task per pair still to run (:func:`reproduce`'s arguments; nothing is trained here)."""
    executor = make_executor(executor) if isinstance(executor, str) else executor
    models, folds, device, configs = check_arguments(preset, models, folds, device, overrides, executor=executor)
    overrides = dict(overrides or {})
    _check_folds_exist(dataset, folds)
    if executor.remote:
        _check_loadable(dataset, root)
    out = Path(out)
    record = _run_record(dataset, preset, seed, overrides)
    _check_run(out, record)
    out.mkdir(parents=True, exist_ok=True)
    folder = RunFolder(out)
    if not folder.run_json.exists():
        write_json_atomic(folder.run_json, record)

    order = [(m, f) for m in models for f in folds]
    plan = RunPlan(dataset, out, preset, seed, models, folds, configs, record, executor, order, [], {})
    inject = _injected_failures()
    for model, fold in order:
        pair = folder.pair(model, fold)
        s = pair_seed(seed, fold)
        if _finished(pair, configs[model], dataset, s):
            plan.reused[(model, fold)] = load_predictions(pair / PREDICTIONS)
            log(f"{model} fold {fold}: finished earlier, reusing {pair}")
            continue
        kwargs = {
            "dataset_id": dataset.id,
            "root": _dataset_root(dataset, root),
            "fold": fold,
            "config": configs[model].to_dict(),
            "seed": s,
            "pair_dir": str(pair),
            "device": device,
            "content_hash": dataset.content_hash,
            "threads": executor.threads,
        }
        if (model, fold) in inject:
            kwargs["inject_failure"] = True
        local = {"dataset": dataset, "progress": progress, "log": log, "return_predictions": True}
        plan.tasks.append(Task((model, fold), f"{model} fold {fold}", run_pair_job, kwargs, local))
    return plan


def run_pairs(plan: RunPlan, result: ReproduceResult, log: Callable[[str], None]) -> dict:
    """Run the plan's tasks on its executor: the predictions of every finished pair (reused ones included), keyed by
    (model, fold); ``result.ran``, ``result.skipped`` and ``result.failed`` say which pairs did what."""
    predictions = dict(plan.reused)
    result.skipped.extend(p for p in plan.order if p in plan.reused)
    with contextlib.closing(plan.executor.run(plan.tasks, log=log)) as outcomes:  # closed (pending cancelled) on errors
        for outcome in outcomes:
            model, fold = key = outcome.task.key
            if outcome.ok:
                try:
                    seed = pair_seed(plan.seed, fold)
                    predictions[key] = _collect(outcome, plan.out, plan.configs[model], plan.dataset, seed)
                    result.ran.append(key)
                    if plan.executor.remote:  # an in-process task logged its line itself
                        retried = f", attempt {outcome.attempts}" if outcome.attempts > 1 else ""
                        log(f"{outcome.value['message']} [{outcome.value['node']}{retried}]")
                    continue
                except ReproduceError as exc:
                    outcome.error, outcome.traceback = str(exc), None
            result.failed.append(PairFailure(model, fold, outcome.error, outcome.attempts, outcome.traceback))
            log(f"{model} fold {fold}: FAILED after {outcome.attempts} attempt(s): {outcome.error}")
    result.ran.sort(key=plan.order.index)
    result.failed.sort(key=lambda f: plan.order.index((f.model, f.fold)))
    return predictions


def write_results(plan: RunPlan, result: ReproduceResult, pair_predictions: dict, log: Callable[[str], None]) -> None:
    """Write what the finished pairs allow: ``run.json``'s stopping record; each complete model's predictions,
    report and figures; then, with every pair finished, the timeline and Tables I and II — else ``failures.json``
    and :class:`PairsFailedError`. ``result`` gets the reports and the files written."""
    out, dataset = plan.out, plan.dataset
    folder = RunFolder(out)
    stops = folder.stopping_record([p for p in plan.order if p in pair_predictions], ReproduceError)
    result.files.append(write_json_atomic(folder.run_json, {**plan.record, "training": stops}))
    capped = [f"{m} fold {f}" for m, per_fold in stops.items() for f, s in per_fold.items() if s["stopped_by"] == "cap"]
    if capped:
        log(
            f"WARNING: {len(capped)} pair(s) hit the iteration cap before the stopping rule ended training "
            f"(their best state may not be the validation minimum): {', '.join(capped)}"
        )
    predictions: dict[str, dict[str, np.ndarray]] = {}
    for model in plan.models:
        if any((model, f) not in pair_predictions for f in plan.folds):
            continue
        predictions[model] = {k: v for f in plan.folds for k, v in pair_predictions[(model, f)].items()}
        result.complete_models.append(model)
        write_model(plan, result, model, predictions[model], stops[model])
    if result.failed:
        record = failures_record(result, dataset, plan.preset, plan.seed, plan.executor, plan.models)
        result.files.append(write_json_atomic(folder.failures, record))
        raise PairsFailedError(result)
    folder.failures.unlink(missing_ok=True)
    write_tables(plan, result, predictions)


def reproduce(
    dataset,
    *,
    preset: str = "quick",
    models: Sequence[str] = MODELS,
    folds: Iterable[int] | str = FOLDS,
    out: str | Path = "baselines-results",
    device: str | None = None,
    seed: int = 0,
    overrides: dict | None = None,
    progress: bool = True,
    log: Callable[[str], None] = print,
    executor: str | Executor = "local",
    root: str | Path | None = None,
) -> ReproduceResult:
    """Train, predict and score every model on every fold; write tables, figures and predictions to ``out``.

    ``dataset`` is a loaded :class:`bimanual_bench.Dataset` (any dataset with the fixed folds; injectable for
    tests). ``overrides`` change configuration fields of every model (recorded in ``run.json``). ``executor``
    runs the pairs: ``"local"`` (here, in order), ``"ray"`` (a local Ray instance) or an
    :class:`~baselines.executors.Executor`; a remote one loads the dataset by id (and ``root``, for the real
    dataset) on its workers and needs ``out`` to be a folder every node can reach. If pairs fail (remote executors
    only; the local one stops at the first error), the rest is written and :class:`PairsFailedError` raised.

    Three steps: :func:`plan_run` (check, reuse finished pairs, make the tasks), :func:`run_pairs` (run them),
    :func:`write_results` (the files).
    """
    started = time.perf_counter()
    plan = plan_run(
        dataset,
        preset=preset,
        models=models,
        folds=folds,
        out=out,
        device=device,
        seed=seed,
        overrides=overrides,
        progress=progress,
        log=log,
        executor=executor,
        root=root,
    )
    result = ReproduceResult({}, plan.out, plan.folds, started=started)
    pair_predictions = run_pairs(plan, result, log)
    try:
        write_results(plan, result, pair_predictions, log)
    finally:
        result.wall_seconds = time.perf_counter() - started
    return result
