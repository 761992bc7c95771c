"""``reproduce``: the paper's Tables I and II — every model trained and tested on every fold, scored officially.

For each (model, fold) pair: train on the fold's training recordings with early stopping on its validation
recordings (:func:`baselines.graph_network.train`), then — only then — predict both hands of every frame of the
fold's test subject. The pooled predictions of each model are scored by :func:`bimanual_bench.scoring.score`.

Layout of ``--out``::

    run.json                         dataset id + content hash, preset, seed, overrides (fixed for the folder)
    models/<model>/fold_<k>/         weights.pt, checkpoint.json, predictions.npz, result.json (written last)
    predictions/<model>.npz          the model's predictions for every test recording of the folds run
    reports/<model>.json             the official scorer's full report
    table_i.md, table_i.json         Table I (per class P/R/F1, top-1 | top-3) of the reference model
    table_ii.md, table_ii.json       Table II (macro F1 top-1 / top-3, per-fold spread, segmental F1@k)
    figures/confusion_<model>_top{1,3}.png, figures/timeline.png

Every file is written atomically (temporary file, then rename). A pair is finished when its ``result.json``
exists; re-running skips finished pairs after checking that they were made with the same configuration, dataset
hash and seed, and redoes a pair whose folder holds only partial files. A folder made with another dataset hash,
preset, seed or configuration is an error, never a silent mix.
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch

from bimanual_bench.errors import BimanualBenchError
from bimanual_bench.evaluation import load_predictions, save_predictions
from bimanual_bench.scoring import Report, plot_confusion, plot_timeline, score, table_ii
from bimanual_bench.splits import FOLDS

from .graph_network.checkpoint import (
    META,
    WEIGHTS,
    CheckpointError,
    atomic_write_bytes,
    atomic_write_json,
    read_meta,
    save_checkpoint,
    sha256_file,
)
from .graph_network.config import MODELS, PRESETS, ConfigError, ExperimentConfig, experiment
from .graph_network.training import predict, train

RUN_FORMAT = "bimanual-bench-baselines/reproduce"
RUN_FORMAT_VERSION = 1
RESULT, PREDICTIONS = "result.json", "predictions.npz"


class ReproduceError(BimanualBenchError, ValueError):
    """Bad arguments or an output folder that holds results of another run."""


# -- arguments --------------------------------------------------------------------------------------------------------
def parse_folds(text: str | Iterable[int]) -> tuple[int, ...]:
    """Folds from ``"1-6"``, ``"1,3"``, ``"2"``, ``"1-3,5"`` (or an iterable of ints), sorted and de-duplicated."""
    if not isinstance(text, str):
        folds = [int(f) for f in text]
    else:
        folds = []
        for part in text.replace(" ", "").split(","):
            if not part:
                raise ReproduceError(f"bad fold list {text!r}: empty item (use e.g. 1-6, 1,3 or 2)")
            lo, sep, hi = part.partition("-")
            try:
                a, b = int(lo), int(hi) if sep else int(lo)
            except ValueError:
                raise ReproduceError(f"bad fold list {text!r}: {part!r} is not a fold or a range a-b") from None
            if b < a:
                raise ReproduceError(f"bad fold range {part!r}: {b} < {a}")
            folds.extend(range(a, b + 1))
    bad = [f for f in folds if f not in FOLDS]
    if bad:
        raise ReproduceError(f"unknown fold {bad[0]}; folds are {FOLDS[0]}..{FOLDS[-1]} (the test subject's number)")
    if not folds:
        raise ReproduceError("no folds given")
    return tuple(sorted(set(folds)))


def parse_models(text: str | Sequence[str]) -> tuple[str, ...]:
    """Models from ``"reference,contact"`` (or a sequence of names), in the given order, de-duplicated."""
    names = [m.strip() for m in text.split(",")] if isinstance(text, str) else list(text)
    out = []
    for name in names:
        if name not in MODELS:
            raise ReproduceError(f"unknown model {name!r}; expected one of {list(MODELS)}")
        if name not in out:
            out.append(name)
    if not out:
        raise ReproduceError("no models given")
    return tuple(out)


def pick_device(device: str | None) -> str:
    if device is None:
        return "cuda" if torch.cuda.is_available() else "cpu"
    if device not in ("cpu", "cuda"):
        raise ReproduceError(f"unknown device {device!r}; expected cpu or cuda")
    if device == "cuda" and not torch.cuda.is_available():
        raise ReproduceError("--device cuda, but torch sees no CUDA device")
    return device


def pair_seed(seed: int, fold: int) -> int:
    """The seed of one (model, fold) pair: every model of a fold gets the same one (paired comparison)."""
    return seed * 100 + fold


def check_arguments(preset, models, folds, device=None, overrides=None):
    """Validate the arguments of :func:`reproduce`: ``(models, folds, device, configs)`` or a ReproduceError."""
    if preset not in PRESETS:
        raise ReproduceError(f"unknown preset {preset!r}; expected one of {list(PRESETS)}")
    models = parse_models(models)
    folds = parse_folds(folds)
    device = pick_device(device)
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
    path = out / "run.json"
    if not path.exists():
        return
    try:
        old = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise ReproduceError(f"{path}: unreadable ({exc}); remove it or use another --out") from None
    if old.get("format") != RUN_FORMAT:
        raise ReproduceError(f"{path}: not a reproduce run folder; use another --out")
    for key, label in (("dataset", "dataset"), ("preset", "preset"), ("seed", "seed"), ("overrides", "overrides")):
        if old.get(key) != record[key]:
            raise ReproduceError(
                f"{out} holds results of another run ({label} {old.get(key)!r}, this run {record[key]!r}); "
                "use a fresh --out or delete that folder — results of different runs are never mixed"
            )


def _pair_dir(out: Path, model: str, fold: int) -> Path:
    return out / "models" / model / f"fold_{fold}"


def _finished(pair: Path, config: ExperimentConfig, dataset, seed: int) -> bool:
    """True if the pair is done and consistent; False if it has to be (re)done; an error if it is stale."""
    result_path = pair / RESULT
    if not result_path.exists():
        return False
    try:
        result = json.loads(result_path.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise ReproduceError(f"{result_path}: unreadable ({exc}); delete the folder {pair} to redo it") from None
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


def _clear_partial(pair: Path) -> None:
    if not pair.exists():
        return
    for child in pair.iterdir():
        if child.name in (WEIGHTS, META, PREDICTIONS, RESULT) or child.name.endswith(".tmp"):
            child.unlink()


def _write_npz(path: Path, predictions: dict[str, np.ndarray]) -> Path:
    tmp = path.with_name(f".{path.name}.tmp")
    save_predictions(tmp, predictions)
    os.replace(tmp, path)
    return path


def _run_pair(dataset, fold: int, config: ExperimentConfig, seed: int, pair: Path, device: str, progress: bool, log):
    split = dataset.fold(fold)
    label = f"{config.model_name} fold {fold}"
    result = train(dataset, split, config, seed=seed, device=device, progress=progress, desc=f"train {label}")
    t0 = time.perf_counter()
    preds = predict(result.model, dataset, split.test, config, device=device, progress=progress, desc=f"test {label}")
    predict_seconds = time.perf_counter() - t0
    meta = {
        "config": config.to_dict(),
        "dataset": {"id": dataset.id, "content_hash": dataset.content_hash},
        "fold": fold,
        "seed": seed,
        "training": {k: v for k, v in result.summary().items() if k != "history"},
    }
    save_checkpoint(pair, result.model, meta)
    _write_npz(pair / PREDICTIONS, preds)
    record = {
        **meta,
        "model": config.model_name,
        "training": result.summary(),
        "predict_seconds": round(predict_seconds, 2),
        "device": device,
        "torch_threads": torch.get_num_threads(),
        "predictions_sha256": sha256_file(pair / PREDICTIONS),
    }
    atomic_write_json(pair / RESULT, record)
    log(
        f"{label}: {result.iterations} iterations ({result.samples_seen} samples) in {result.seconds:.1f} s, "
        f"best val loss {result.best_val_loss:.4f} at iteration {result.best_iteration}; "
        f"test predicted in {predict_seconds:.1f} s"
    )
    return preds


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
) -> ReproduceResult:
    """Train, predict and score every model on every fold; write tables, figures and predictions to ``out``.

    ``dataset`` is a loaded :class:`bimanual_bench.Dataset` (any dataset with the fixed folds; injectable for
    tests). ``overrides`` change configuration fields of every model (recorded in ``run.json``).
    """
    t_start = time.perf_counter()
    models, folds, device, configs = check_arguments(preset, models, folds, device, overrides)
    overrides = dict(overrides or {})
    _check_folds_exist(dataset, folds)
    out = Path(out)
    record = _run_record(dataset, preset, seed, overrides)
    _check_run(out, record)
    out.mkdir(parents=True, exist_ok=True)
    if not (out / "run.json").exists():
        atomic_write_json(out / "run.json", record)

    result = ReproduceResult({}, out, folds)
    predictions: dict[str, dict[str, np.ndarray]] = {m: {} for m in models}
    for model in models:
        for fold in folds:
            pair = _pair_dir(out, model, fold)
            s = pair_seed(seed, fold)
            if _finished(pair, configs[model], dataset, s):
                predictions[model].update(load_predictions(pair / PREDICTIONS))
                result.skipped.append((model, fold))
                log(f"{model} fold {fold}: finished earlier, reusing {pair}")
                continue
            _clear_partial(pair)
            predictions[model].update(_run_pair(dataset, fold, configs[model], s, pair, device, progress, log))
            result.ran.append((model, fold))

    files: list[Path] = []
    figures = out / "figures"
    for model in models:
        files.append(_write_npz(_mkparent(out / "predictions" / f"{model}.npz"), predictions[model]))
        report = score(predictions[model], dataset, folds)
        result.reports[model] = report
        files.append(atomic_write_json(out / "reports" / f"{model}.json", report.to_dict()))
        for k, matrix in ((1, report.confusion_top1), (3, report.confusion_top3)):
            files.append(
                _atomic_figure(
                    figures / f"confusion_{model}_top{k}.png",
                    lambda p, m=matrix, k=k, model=model: plot_confusion(
                        m, p, title=f"{model}, top-{k} ({dataset.id}, folds {_folds_text(folds)})"
                    ),
                )
            )
    main_model = "reference" if "reference" in models else models[0]
    timeline_key = dataset.fold(folds[0]).test[0]
    files.append(
        _atomic_figure(
            figures / "timeline.png",
            lambda p: plot_timeline(dataset, predictions[main_model], timeline_key, p),
        )
    )
    header = f"{dataset.id} ({dataset.content_hash[:12]}), preset {preset}, seed {seed}, folds {_folds_text(folds)}"
    t1 = result.reports[main_model].table_i()
    files.append(_atomic_text(out / "table_i.md", f"# Table I: {main_model}\n\n{header}\n\n{t1}\n"))
    files.append(
        atomic_write_json(
            out / "table_i.json", {"model": main_model, **_meta(dataset, preset, seed, folds), **_table_i(result)}
        )
    )
    t2 = table_ii(result.reports)
    files.append(_atomic_text(out / "table_ii.md", f"# Table II\n\n{header}\n\n{t2}\n"))
    result.wall_seconds = time.perf_counter() - t_start
    pair_seconds = _pair_seconds(out, models, folds)
    files.append(
        atomic_write_json(
            out / "table_ii.json",
            {
                **_meta(dataset, preset, seed, folds),
                "models": {m: r.summary() for m, r in result.reports.items()},
                "timing": {
                    "seconds_this_invocation": round(result.wall_seconds, 1),
                    "pairs_run": [list(p) for p in result.ran],
                    "pairs_reused": [list(p) for p in result.skipped],
                    "train_and_predict_seconds": pair_seconds,
                },
            },
        )
    )
    result.files = files
    return result


def _folds_text(folds) -> str:
    folds = list(folds)
    if folds == list(range(folds[0], folds[-1] + 1)) and len(folds) > 1:
        return f"{folds[0]}-{folds[-1]}"
    return ",".join(map(str, folds))


def _meta(dataset, preset, seed, folds) -> dict:
    return {
        "dataset": dataset.id,
        "content_hash": dataset.content_hash,
        "preset": preset,
        "seed": seed,
        "folds": list(folds),
        "command": (
            f"bimanual-bench-baselines reproduce --dataset {dataset.id} --preset {preset} "
            f"--folds {_folds_text(folds)} --seed {seed}"
        ),
    }


def _table_i(result: ReproduceResult) -> dict:
    main = "reference" if "reference" in result.reports else next(iter(result.reports))
    r = result.reports[main]
    return {"top1": r.top1, "top3": r.top3}


def _pair_seconds(out: Path, models, folds) -> dict:
    times = {}
    for m in models:
        for f in folds:
            rec = json.loads((_pair_dir(out, m, f) / RESULT).read_text())
            times[f"{m}/fold_{f}"] = round(rec["training"]["seconds"] + rec["predict_seconds"], 1)
    return times


def _mkparent(path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    return path


def _atomic_text(path: Path, text: str) -> Path:
    return atomic_write_bytes(path, text.encode())


def _atomic_figure(path: Path, draw) -> Path:
    _mkparent(path)
    tmp = path.with_name(f".{path.stem}.tmp.png")
    draw(tmp)
    os.replace(tmp, path)
    return path
