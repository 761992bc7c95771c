"""The tables and figures of a ``reproduce`` run: what :func:`baselines.reproduce.write_results` writes once pairs
have finished (a complete model's pooled predictions, report, validation curves and confusion figures; with every
pair finished, the timeline and Tables I and II as Markdown and JSON; after failed pairs, ``failures.json``).

Layout: ``table_i.md``, ``table_i.json``, ``table_ii.md``, ``table_ii.json``, ``figures/timeline.png``,
``figures/confusion_<model>_top{1,3}.png`` and ``figures/val_loss_<model>.png``, beside the run folder's records
(:mod:`baselines.run_folder`).
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import torch

from bimanual_bench.atomic import atomic_path, write_json_atomic, write_text_atomic
from bimanual_bench.errors import BimanualBenchError
from bimanual_bench.predictions import save_predictions
from bimanual_bench.scoring import plot_confusion, plot_timeline, score, table_ii

from .executors import Executor
from .registry import MODELS
from .run_folder import RunFolder

if TYPE_CHECKING:
    from .reproduce import ReproduceResult, RunPlan

PAIR_TIME_FIELDS = {"training": dict, "training.seconds": (int, float), "predict_seconds": (int, float)}
"""The fields of a pair's ``result.json`` the timing of ``table_ii.json`` reads."""


class ReproduceTablesError(BimanualBenchError, ValueError):
    """A finished pair's record that the tables cannot be made from."""


def write_model(plan: RunPlan, result: ReproduceResult, model: str, predictions: dict, stops: dict) -> None:
    """One complete model's pooled predictions, official report, validation curves and confusion figures."""
    out, dataset, folds, figures = plan.out, plan.dataset, plan.folds, plan.out / "figures"
    folder = RunFolder(out)
    result.files.append(save_predictions(folder.predictions(model), predictions))
    report = score(predictions, dataset, folds)
    result.reports[model] = report
    result.files.append(write_json_atomic(folder.report(model), {**report.to_dict(), "training": stops}))
    result.files.append(
        _atomic_figure(
            figures / f"val_loss_{model}.png",
            lambda p: plot_validation_curves(
                stops, p, title=f"{model}: validation loss ({dataset.id}, preset {plan.preset})"
            ),
        )
    )
    for k, matrix in ((1, report.confusion_top1), (3, report.confusion_top3)):
        result.files.append(
            _atomic_figure(
                figures / f"confusion_{model}_top{k}.png",
                lambda p, m=matrix, k=k: plot_confusion(
                    m, p, title=f"{model}, top-{k} ({dataset.id}, folds {_folds_text(folds)})"
                ),
            )
        )


def write_tables(plan: RunPlan, result: ReproduceResult, predictions: dict) -> None:
    """The timeline figure and Tables I and II (Markdown and JSON), once every pair has finished."""
    out, dataset, folds, models = plan.out, plan.dataset, plan.folds, plan.models
    meta = _meta(dataset, plan.preset, plan.seed, folds, plan.executor, models)
    main_model = "reference" if "reference" in models else models[0]
    timeline_key = dataset.fold(folds[0]).test[0]
    result.files.append(
        _atomic_figure(
            out / "figures" / "timeline.png",
            lambda p: plot_timeline(dataset, predictions[main_model], timeline_key, p),
        )
    )
    header = f"{dataset.id} ({dataset.content_hash[:12]}), preset {plan.preset}, seed {plan.seed}"
    header += f", folds {_folds_text(folds)}"
    t1 = result.reports[main_model].table_i()
    result.files.append(write_text_atomic(out / "table_i.md", f"# Table I: {main_model}\n\n{header}\n\n{t1}\n"))
    result.files.append(write_json_atomic(out / "table_i.json", {"model": main_model, **meta, **_table_i(result)}))
    t2 = table_ii(result.reports, paper=True)
    result.files.append(write_text_atomic(out / "table_ii.md", f"# Table II\n\n{header}\n\n{t2}\n"))
    result.wall_seconds = time.perf_counter() - result.started
    timing = {
        "seconds_this_invocation": round(result.wall_seconds, 1),
        "pairs_run": [list(p) for p in result.ran],
        "pairs_reused": [list(p) for p in result.skipped],
        "train_and_predict_seconds": _pair_seconds(out, models, folds),
    }
    summaries = {m: r.summary() for m, r in result.reports.items()}
    result.files.append(write_json_atomic(out / "table_ii.json", {**meta, "models": summaries, "timing": timing}))


def plot_validation_curves(per_fold: dict[str, dict], path: Path, *, title: str = "") -> Path:
    """One model's validation-loss curve of every fold, its best check marked and a cap stop drawn dashed."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4), dpi=110)
    for fold, s in sorted(per_fold.items(), key=lambda kv: int(kv[0])):
        it, loss = zip(*s["val_curve"]) if s["val_curve"] else ((), ())
        style = "-" if s["stopped_by"] == "rule" else "--"
        (line,) = ax.plot(it, loss, style, lw=1.2, label=f"fold {fold} ({s['stopped_by']}, best {s['best_iteration']})")
        if s["val_curve"]:  # the best check: the curve's minimum (a long-context curve counts both stages)
            best = min(s["val_curve"], key=lambda point: point[1])
            ax.plot([best[0]], [best[1]], "o", color=line.get_color(), ms=4)
    ax.set_xlabel("iteration")
    ax.set_ylabel("validation cross-entropy (last step)")
    ax.set_title(title, fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return Path(path)


def _folds_text(folds) -> str:
    folds = list(folds)
    if folds == list(range(folds[0], folds[-1] + 1)) and len(folds) > 1:
        return f"{folds[0]}-{folds[-1]}"
    return ",".join(map(str, folds))


def _meta(dataset, preset, seed, folds, executor: Executor, models: Sequence[str] = MODELS) -> dict:
    """The run's identity and the command that reproduces it (the executor and torch threads included: with more
    than one thread training is not bit-for-bit repeatable)."""
    threads = executor.threads or torch.get_num_threads()
    where = "" if executor.name == "local" else f" --executor {executor.name}"
    which = "" if tuple(models) == MODELS else f" --models {','.join(models)}"
    return {
        "dataset": dataset.id,
        "content_hash": dataset.content_hash,
        "preset": preset,
        "seed": seed,
        "folds": list(folds),
        "command": (
            f"bimanual-bench-baselines reproduce --dataset {dataset.id} --preset {preset}{which} "
            f"--folds {_folds_text(folds)} --seed {seed}{where} --threads {threads}"
        ),
    }


def _table_i(result: ReproduceResult) -> dict:
    main = "reference" if "reference" in result.reports else next(iter(result.reports))
    r = result.reports[main]
    return {"top1": r.top1, "top3": r.top3}


def _pair_seconds(out: Path, models, folds) -> dict:
    folder, times = RunFolder(out), {}
    for m in models:
        for f in folds:
            rec = folder.read_result(m, f, ReproduceTablesError, PAIR_TIME_FIELDS)
            times[f"{m}/fold_{f}"] = round(rec["training"]["seconds"] + rec["predict_seconds"], 1)
    return times


def _atomic_figure(path: Path, draw) -> Path:
    """``draw(file name)`` into a temporary file renamed to ``path`` (:func:`bimanual_bench.atomic.atomic_path`)."""
    with atomic_path(path) as tmp:
        draw(tmp)
    return path


def failures_record(result: ReproduceResult, dataset, preset: str, seed: int, executor: Executor, models) -> dict:
    return {
        **_meta(dataset, preset, seed, result.folds, executor, models),
        "executor": executor.describe(),
        "failed": [
            {"model": f.model, "fold": f.fold, "error": f.error, "attempts": f.attempts, "traceback": f.traceback}
            for f in result.failed
        ],
        "pairs_run": [list(p) for p in result.ran],
        "pairs_reused": [list(p) for p in result.skipped],
        "complete_models": result.complete_models,
    }
