"""Leaderboard entries for the baselines, from a ``reproduce`` run's folder (and the template, trained here).

A submission needs more than the predictions: the parameter count, the seeds, the scores on each fold's
validation take, and the online latency of the package's runner (:func:`bimanual_bench.evaluation.evaluate`).
For a reproduce run these come from its folder: the checkpoints (parameter count, validation scores: each fold's
best-validation model re-run on that fold's validation take) and ``models/<model>/fold_<k>/result.json`` (seeds).
The latency is measured online, frame by frame through the environment, with fold 1's model on the first
``latency_recordings`` test recordings of fold 1 (the runner's per-frame median and p95 over their frames); the
predictions themselves are the run's, scored by the leaderboard's own re-scoring.

A multi-seed folder (``reproduce --seeds K``: ``seed_<s>/`` run folders, :mod:`baselines.seeds`) becomes one entry
of ``K`` runs: every seed's predictions, the seeds of every run in ``seeds``, each fold's validation scores averaged
over the seeds, and the latency of the first seed's fold-1 model. Everything goes through
``bimanual_bench``'s public API (``make_submission`` then ``submit``), as a new user's submission would.
"""

from __future__ import annotations

import json
import tempfile
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np
import torch

from bimanual_bench.errors import BimanualBenchError
from bimanual_bench.evaluation import evaluate
from bimanual_bench.graphs import MIRRORING
from bimanual_bench.leaderboard import make_submission, submit
from bimanual_bench.predictions import load_predictions
from bimanual_bench.scoring import recording_scores
from bimanual_bench.splits import FOLDS

from . import registry
from .experiment import ExperimentConfig
from .graph_network.model import count_parameters
from .reproduce import pair_seed
from .run_folder import RunFolder
from .seeds import SeedsError, run_folders

PAPER = "https://bimanual-actions.humanoids.kit.edu"
"""The KIT Bimanual Actions page (the paper and the dataset), as the paper itself gives it."""


class SubmissionRunError(BimanualBenchError):
    """A reproduce run folder that cannot be submitted (incomplete, or for another dataset)."""


def _meta_base(name: str) -> dict:
    spec = registry.get(name)
    return {
        "method": spec.method,
        "description": spec.description,
        "code": spec.code_path,
        "paper": PAPER,
        "inputs": {**spec.inputs, "external_pretrained": False},
        "mirroring": MIRRORING,  # the left hand's view by bimanual_bench's default rule (#33)
    }


def validation_scores(dataset, keys: Sequence[str], predictions: dict[str, np.ndarray]) -> dict[str, float]:
    """Top-1 / top-3 macro F1 of ``predictions`` over the labelled frames of ``keys`` (both hands), rounded for the
    entry's metadata (:func:`bimanual_bench.scoring.recording_scores`)."""
    scores = recording_scores(predictions, dataset, keys)
    return {k: round(scores[k], 6) for k in ("top1_macro_f1", "top3_macro_f1")}


def latency_keys(dataset, fold: int, n: int) -> list[str]:
    """The test recordings the online latency is measured on: the first ``n`` of ``fold``'s test subject."""
    if n < 1:
        raise SubmissionRunError(f"latency needs at least one recording, got {n}")
    return list(dataset.fold(fold).test)[:n]


def _read_run(folder: RunFolder, dataset) -> dict:
    """The run's checked ``run.json``, refused when made from another version of ``dataset``."""
    record = folder.read_run(SubmissionRunError)
    path = folder.run_json
    if record["dataset"]["content_hash"] != dataset.content_hash:
        raise SubmissionRunError(
            f"{path}: the run is for {record['dataset']['id']} with content hash "
            f"{record['dataset']['content_hash'][:16]}…, not {dataset.id} {dataset.content_hash[:16]}…"
        )
    return record


def _one_run(run: Path, model: str, dataset, device: str, log: Callable[[str], None]) -> dict:
    """What a submission takes from one run folder: its record, the model's pair seeds, per-fold validation scores,
    test predictions, and fold 1's network and configuration (for the latency)."""
    folder = RunFolder(run)
    record = _read_run(folder, dataset)
    preds_path = folder.predictions(model)
    missing = [f for f in FOLDS if not folder.finished(model, f)]
    if missing or not preds_path.exists():
        raise SubmissionRunError(
            f"{run}: {model} is not finished on every fold (missing folds {missing or 'none'}; "
            f"{preds_path.name} {'present' if preds_path.exists() else 'missing'}): re-run reproduce first"
        )
    seeds, validation, agent_model, config = [], {}, None, None
    family = registry.family(model)
    for fold in FOLDS:
        pair = folder.pair(model, fold)
        result = folder.read_result(model, fold, SubmissionRunError)
        net, meta = registry.load_checkpoint(pair, dataset=dataset, model_name=model, fold=fold, map_location=device)
        cfg = ExperimentConfig.from_dict(meta["config"])
        val_keys = dataset.fold(fold).validation
        val_preds = family.predict(net, dataset, val_keys, cfg, device=device, progress=False)
        validation[str(fold)] = {
            "val_loss": round(float(result["training"]["best_val_loss"]), 6),
            **validation_scores(dataset, val_keys, val_preds),
        }
        seeds.append(int(result["seed"]))
        if fold == FOLDS[0]:
            agent_model, config = net, cfg
        log(f"{model} fold {fold}: validation {validation[str(fold)]}")
    return {
        "record": record,
        "seeds": seeds,
        "validation": validation,
        "predictions": load_predictions(preds_path),
        "model": agent_model,
        "config": config,
    }


def _mean_validation(runs: Sequence[dict]) -> dict:
    """Each fold's validation figures, averaged over the runs (one run: its own figures), rounded for the meta."""
    out = {}
    for fold in runs[0]["validation"]:
        out[fold] = {
            k: round(float(np.mean([r["validation"][fold][k] for r in runs])), 6) for k in runs[0]["validation"][fold]
        }
    return out


def run_submission(
    run: str | Path,
    model: str,
    dataset,
    path: str | Path,
    *,
    latency_recordings: int = 3,
    device: str = "cpu",
    log: Callable[[str], None] = print,
):
    """Write ``path`` (+ ``.meta.json``, + ``<stem>.<i>.npz`` per further seed) for ``model`` of the reproduce run in
    ``run`` — an ordinary run folder, or a multi-seed one (``seed_<s>/`` folders): ready for ``submit``."""
    try:
        folders = run_folders(run)
    except SeedsError as exc:
        raise SubmissionRunError(str(exc)) from None
    runs = []
    for s, folder in folders:
        part = _one_run(folder, model, dataset, device, log)
        if s is not None and part["record"]["seed"] != s:
            raise SubmissionRunError(
                f"{folder / 'run.json'}: seed {part['record']['seed']}, but its folder is seed_{s}"
            )
        for k in ("preset", "overrides"):
            if runs and part["record"][k] != runs[0]["record"][k]:
                raise SubmissionRunError(
                    f"{folder / 'run.json'}: {k} {part['record'][k]!r}, but {folders[0][1]} has "
                    f"{runs[0]['record'][k]!r}: seeds of different runs are not one entry"
                )
        runs.append(part)
    record, agent_model, config = runs[0]["record"], runs[0]["model"], runs[0]["config"]
    agent = registry.family(config.model_name).agent(agent_model, config, device)
    timing = evaluate(
        agent, dataset, folds=[FOLDS[0]], recordings=latency_keys(dataset, FOLDS[0], latency_recordings), progress=False
    )
    log(f"{model}: online latency median {timing.latency_ms_median:.2f} ms, p95 {timing.latency_ms_p95:.2f} ms")
    seeds = [r["record"]["seed"] for r in runs]
    if len(runs) == 1:
        command = f"--seed {record['seed']}"
    else:
        command = (
            f"--seeds {len(runs)} --seed {seeds[0]} (run folders seed_{seeds[0]}..seed_{seeds[-1]}; validation: mean "
            f"over the {len(runs)} seeds)"
        )
    meta = {
        **_meta_base(model),
        "mirroring": config.model.mirroring,  # the rule the run's models were trained with
        "parameters": count_parameters(agent_model),
        "seeds": [s for r in runs for s in r["seeds"]],
        "validation": _mean_validation(runs),
        "latency_ms_median": round(timing.latency_ms_median, 3),
        "latency_ms_p95": round(timing.latency_ms_p95, 3),
        "latency_batched": False,
        "preset": record["preset"] + (" (with overrides)" if record["overrides"] else ""),
        "notes": (
            f"bimanual-bench-baselines reproduce --preset {record['preset']} {command}"
            f"{' with overrides ' + json.dumps(record['overrides']) if record['overrides'] else ''}; latency: fold 1's "
            f"model{' of the first seed' if len(runs) > 1 else ''} online on {latency_recordings} test recordings of "
            f"fold 1, torch threads {torch.get_num_threads()}"
        ),
    }
    return make_submission([r["predictions"] for r in runs], meta, path, dataset=dataset)


def frame_baseline_submission(
    name: str,
    dataset,
    path: str | Path,
    *,
    seed: int = 0,
    seeds: int = 1,
    latency_recordings: int = 3,
    log: Callable[[str], None] = print,
):
    """Train the per-frame baseline ``name`` (no preset in the registry) on every fold's training recordings (seed
    ``100 * s + fold`` for each base seed ``s`` of ``seed .. seed + seeds - 1``: one run per base seed), predict,
    and write a ready submission of every run (validation: the mean over the runs; latency: the first run's)."""
    if not 1 <= seeds <= 10:
        raise SubmissionRunError(f"--seeds {seeds}: expected 1 to 10 training runs")
    family = registry.family(name)
    fit, parameters, command = family.fit, family.parameters, family.command
    runs, first = [], None
    for base in range(seed, seed + seeds):
        predictions, validation, pair_seeds = {}, {}, []
        for fold in FOLDS:
            split = dataset.fold(fold)
            s = pair_seed(base, fold)
            agent = fit(dataset, split.train, seed=s)
            predictions.update(evaluate(agent, dataset, folds=[fold], batched=True, progress=False).predictions)
            val = agent.predict(dataset, split.validation)
            validation[str(fold)] = validation_scores(dataset, split.validation, val)
            pair_seeds.append(s)
            first = first or agent
            log(f"{name} seed {base} fold {fold}: validation {validation[str(fold)]}")
        runs.append({"predictions": predictions, "validation": validation, "seeds": pair_seeds})
    timing = evaluate(
        first, dataset, folds=[FOLDS[0]], recordings=latency_keys(dataset, FOLDS[0], latency_recordings), progress=False
    )
    log(f"{name}: online latency median {timing.latency_ms_median:.3f} ms, p95 {timing.latency_ms_p95:.3f} ms")
    which = f"--seed {seed}" + (f" --seeds {seeds} (validation: mean over the {seeds} runs)" if seeds > 1 else "")
    meta = {
        **_meta_base(name),
        "parameters": parameters(first),
        "seeds": [s for r in runs for s in r["seeds"]],
        "validation": _mean_validation(runs),
        "latency_ms_median": round(timing.latency_ms_median, 3),
        "latency_ms_p95": round(timing.latency_ms_p95, 3),
        "latency_batched": False,
        "notes": f"bimanual-bench-baselines submit --models {command} {which} (bimanual-bench-baselines "
        f"{command} trains the same models); latency: fold 1's model{' of the first run' if seeds > 1 else ''} "
        f"online on {latency_recordings} test recordings of fold 1",
    }
    return make_submission([r["predictions"] for r in runs], meta, path, dataset=dataset)


def submit_baselines(
    names: Sequence[str],
    dataset,
    *,
    run: str | Path | None = None,
    leaderboard: str | Path = "leaderboards",
    overwrite: bool = False,
    seed: int = 0,
    seeds: int = 1,
    latency_recordings: int = 3,
    suffix: str = "",
    log: Callable[[str], None] = print,
) -> list:
    """Submit each of ``names`` (models of the run in ``run``, or a per-frame baseline of the registry,
    trained here, ``seeds`` runs of it) as the entry of that name followed by ``suffix`` (e.g. ``-cpu`` for a run of
    another preset)."""
    unknown = [n for n in names if n not in registry.names()]
    if unknown:
        raise SubmissionRunError(f"no leaderboard metadata for {unknown}; expected names from {list(registry.names())}")
    frame = registry.frame_baselines()
    if any(n not in frame for n in names) and run is None:
        raise SubmissionRunError("submitting graph-network models needs the reproduce run folder (--run DIR)")
    entries = []
    with tempfile.TemporaryDirectory(prefix="bimanual-submit-") as tmp:
        for name in names:
            path = Path(tmp) / f"{name}.npz"
            if name in frame:
                sub = frame_baseline_submission(
                    name, dataset, path, seed=seed, seeds=seeds, latency_recordings=latency_recordings, log=log
                )
            else:
                sub = run_submission(run, name, dataset, path, latency_recordings=latency_recordings, log=log)
            entry = submit(sub.runs, sub.meta, leaderboard=leaderboard, entry=name + suffix, overwrite=overwrite)
            s = entry.scores
            spread = f" ± {s['top1_macro_f1_seed_std']:.3f} over {s['runs']} seeds" if s.get("runs", 1) > 1 else ""
            log(
                f"{name}: entry {entry.path} — top-1 macro F1 {entry.scores['top1_macro_f1']:.3f}{spread} (95 % "
                f"{s['bootstrap']['interval'][0]:.3f}-{s['bootstrap']['interval'][1]:.3f}), "
                f"top-3 {entry.scores['top3_macro_f1']:.3f}, F1@50 {entry.scores['f1@50']:.3f}"
            )
            entries.append(entry)
    return entries
