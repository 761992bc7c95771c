"""The processing-steps × latent-size study: which size of the graph network to train on a given budget.

Each *cell* is one model (the reference or an ablation) with ``num_steps`` processing steps and MLPs of
``latent_size`` units, trained on one fold under a preset's recipe (batches, learning rate, validation checks,
patience), but with the iteration cap raised (``max_iterations``, default 3000, the paper's) so that the stopping
rule, not the cap, ends training. Model selection reads the validation columns only: the validation take of the
fold's training subjects is predicted and scored exactly as the test subject is. Per cell it records:

- validation and test top-1 / top-3 macro F1 and the per-sequence segmental F1@50 (both hands, official scorer
  functions);
- the iteration of the best validation check, the iterations run, whether the stopping rule ended training;
- training samples per second and the wall time of the fold (training, and predicting validation and test).

Each cell is one JSON file under ``OUT/cells/`` written when it finishes, so a study can be extended, resumed or run
in several processes at once (e.g. one per fold, each with ``--threads 1``). :func:`report` pools the cells into
``OUT/study.md`` (the table), ``OUT/study.json`` and ``OUT/study.png`` (score against wall time per fold).
"""

from __future__ import annotations

import platform
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from bimanual_bench.atomic import write_json_atomic
from bimanual_bench.errors import BimanualBenchError
from bimanual_bench.jsonread import read_json_file
from bimanual_bench.scoring import recording_scores

from . import registry
from .experiment import ConfigError
from .registry import MODELS, experiment
from .reproduce import pair_seed

CELL_FORMAT = "bimanual-bench-baselines/study-cell"
MAX_CELL_BYTES = 16 << 20
"""Upper bound of a cell file read back (a few KB: its validation curve and scores)."""
SCORES = ("top1_macro_f1", "top3_macro_f1", "f1@50")
"""What a cell records of :func:`bimanual_bench.scoring.recording_scores` for its validation take and test subject."""


class StudyError(BimanualBenchError, ValueError):
    """A bad grid, model or study folder."""


@dataclass(frozen=True, order=True)
class Cell:
    """One configuration of the grid on one fold."""

    model: str
    steps: int
    latent: int
    fold: int

    @property
    def name(self) -> str:
        return f"{self.model}_s{self.steps}_l{self.latent}_f{self.fold}"


def parse_grid(text: str) -> list[tuple[int, int]]:
    """``"1x32,4x64"`` → ``[(1, 32), (4, 64)]`` (steps × latent size), in the given order, de-duplicated."""
    out: list[tuple[int, int]] = []
    for item in text.replace(" ", "").split(","):
        steps, sep, latent = item.partition("x")
        if not sep or not steps.isdigit() or not latent.isdigit() or int(steps) < 1 or int(latent) < 1:
            raise StudyError(f"bad grid cell {item!r} in {text!r}: expected STEPSxLATENT, e.g. 4x64")
        if (int(steps), int(latent)) not in out:
            out.append((int(steps), int(latent)))
    return out


def cpu_name() -> str:
    """This machine's CPU model, as /proc/cpuinfo names it (the figures of a study depend on it)."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def run_cell(
    dataset, cell: Cell, *, preset: str, seed: int, max_iterations: int, device: str = "cpu", progress: bool = True
) -> dict:
    """Train, predict validation and test, and score one cell: its record (see the module docstring)."""
    t0 = time.perf_counter()
    config = experiment(
        cell.model, preset, num_steps=cell.steps, latent_size=cell.latent, max_iterations=max_iterations
    )
    split = dataset.fold(cell.fold)
    family = registry.family(cell.model)
    result = family.train(
        dataset, split, config, seed=seed, device=device, progress=progress, desc=f"train {cell.name}"
    )
    t1 = time.perf_counter()
    scores = {}
    for name, keys in (("validation", split.validation), ("test", split.test)):
        preds = family.predict(
            result.model, dataset, keys, config, device=device, progress=progress, desc=f"{name} {cell.name}"
        )
        scores[name] = {k: v for k, v in recording_scores(preds, dataset, keys).items() if k in SCORES}
    summary = result.summary()
    return {
        "format": CELL_FORMAT,
        "cell": {"model": cell.model, "steps": cell.steps, "latent": cell.latent, "fold": cell.fold},
        "dataset": {"id": dataset.id, "content_hash": dataset.content_hash},
        "preset": preset,
        "seed": seed,
        "config": config.to_dict(),
        "training": {k: v for k, v in summary.items() if k != "history"},
        "val_curve": [[h["iteration"], h["val_loss"]] for h in summary["history"]],
        "samples_per_s": result.samples_seen / max(result.seconds, 1e-9),
        "predict_seconds": time.perf_counter() - t1,
        "wall_seconds": time.perf_counter() - t0,
        "validation": scores["validation"],
        "test": scores["test"],
        "torch_threads": torch.get_num_threads(),
        "cpu": cpu_name(),
    }


def run_study(
    dataset,
    out: str | Path,
    *,
    models: Sequence[str],
    grid: Sequence[tuple[int, int]],
    folds: Iterable[int],
    preset: str = "quick",
    seed: int = 0,
    max_iterations: int = 3000,
    device: str = "cpu",
    progress: bool = True,
    log: Callable[[str], None] = print,
) -> list[Path]:
    """Run every (model, steps × latent, fold) cell not yet in ``out/cells``, cheapest first; the cell files."""
    for m in models:
        if m not in MODELS:
            raise StudyError(f"unknown model {m!r}; the study trains the paper's models {list(MODELS)}")
    try:  # every configuration is valid before anything trains
        for steps, latent in grid:
            experiment(models[0], preset, num_steps=steps, latent_size=latent, max_iterations=max_iterations)
    except ConfigError as exc:
        raise StudyError(str(exc)) from None
    cells_dir = Path(out) / "cells"
    cells_dir.mkdir(parents=True, exist_ok=True)
    # a window-1 model's edges are a tenth of a window's: order by an estimate of the cost
    cost = {m: registry.get(m).model["window"] for m in models}
    cells = sorted(
        (Cell(m, s, n, f) for m in models for s, n in grid for f in folds),
        key=lambda c: ((c.steps - 0.9) * c.latent * cost[c.model], c),
    )

    def seed_of(cell: Cell) -> int:  # the seed reproduce gives the same (model, fold) pair
        return pair_seed(seed, cell.fold)

    written = []
    for cell in cells:
        path = cells_dir / f"{cell.name}.json"
        if path.exists():
            old = read_json_file(path, what="study cell", max_bytes=MAX_CELL_BYTES, error=StudyError)
            if (
                not isinstance(old, dict)
                or old.get("dataset", {}).get("content_hash") != dataset.content_hash
                or old.get("seed") != seed_of(cell)
            ):
                raise StudyError(f"{path}: made with another dataset or seed; use a fresh --out")
            log(f"{cell.name}: done earlier")
            continue
        record = run_cell(dataset, cell, preset=preset, seed=seed_of(cell), max_iterations=max_iterations,
                          device=device, progress=progress)  # fmt: skip
        write_json_atomic(path, record)
        written.append(path)
        t, v = record["training"], record["validation"]
        log(
            f"{cell.name}: {t['iterations']} iterations (best {t['best_iteration']}, "
            f"{'stopped by the rule' if t['stopped_early'] else 'HIT THE CAP'}), {record['samples_per_s']:.0f} "
            f"samples/s, {record['wall_seconds']:.0f} s; validation top-1 {v['top1_macro_f1']:.3f}, "
            f"test top-1 {record['test']['top1_macro_f1']:.3f}"
        )
    return written


def load_cells(out: str | Path) -> list[dict]:
    """Every finished cell of a study folder, as written by :func:`run_study`."""
    paths = sorted((Path(out) / "cells").glob("*.json"))
    cells = []
    for path in paths:
        record = read_json_file(path, what="study cell", max_bytes=MAX_CELL_BYTES, error=StudyError)
        if not isinstance(record, dict) or record.get("format") != CELL_FORMAT:
            raise StudyError(f"{path}: not a study cell (format {record.get('format')!r})")
        cells.append(record)
    if not cells:
        raise StudyError(f"{out}: no finished cells in {Path(out) / 'cells'}")
    return cells


def summarize(cells: list[dict]) -> list[dict]:
    """One row per (model, steps, latent): fold means of the scores and costs, and what ended each fold."""
    groups: dict[tuple, list[dict]] = {}
    for c in cells:
        key = (c["cell"]["model"], c["cell"]["steps"], c["cell"]["latent"])
        groups.setdefault(key, []).append(c)
    rows = []
    for (model, steps, latent), cs in sorted(groups.items(), key=lambda kv: (kv[0][0] != "reference", kv[0])):
        cs = sorted(cs, key=lambda c: c["cell"]["fold"])

        def mean(part, metric, cs=cs):
            return float(np.mean([c[part][metric] for c in cs]))

        rows.append(
            {
                "model": model,
                "steps": steps,
                "latent": latent,
                "folds": [c["cell"]["fold"] for c in cs],
                **{f"val_{m}": mean("validation", m) for m in SCORES},
                **{f"test_{m}": mean("test", m) for m in SCORES},
                "best_iterations": [c["training"]["best_iteration"] for c in cs],
                "stopped_by_rule": all(c["training"]["stopped_early"] for c in cs),
                "samples_per_s": float(np.mean([c["samples_per_s"] for c in cs])),
                "wall_seconds_per_fold": float(np.mean([c["wall_seconds"] for c in cs])),
                "cpu": sorted({c["cpu"] for c in cs}),
                "torch_threads": sorted({c["torch_threads"] for c in cs}),
            }
        )
    return rows


BUDGETS: dict[str, float] = {"quick": 20 * 60, "cpu": 2 * 3600}
"""The wall-time budget of ``reproduce --preset NAME`` (every model of Table II on 6 folds, 2 cores), seconds."""

TEMPORAL_MODELS = 4
"""Table II's models with the 10-frame window (reference, contact, centroids, sizes); no-temporal is the fifth."""


def run_estimate(rows: list[dict], steps: int, latent: int, *, cores: int = 2, folds: int = 6) -> float | None:
    """Wall seconds of a whole ``reproduce`` at ``steps`` × ``latent``: every windowed model costed as the
    reference's fold, the no-temporal model as its own, ``folds`` folds spread over ``cores`` pairs at a time (the
    study's folds ran that way: one process per core). None without both cells."""
    cell = {r["model"]: r for r in rows if (r["steps"], r["latent"]) == (steps, latent)}
    if "reference" not in cell or "no-temporal" not in cell:
        return None
    per_fold = (
        TEMPORAL_MODELS * cell["reference"]["wall_seconds_per_fold"] + cell["no-temporal"]["wall_seconds_per_fold"]
    )
    return per_fold * folds / cores


def choose(rows: list[dict], budget_s: float) -> dict | None:
    """The configuration a preset with this budget takes: the best **validation** top-1 macro F1 of the reference
    among the cells whose :func:`run_estimate` fits the budget and whose every fold stopped by the rule (test
    columns are never read)."""
    fits = [
        r
        for r in rows
        if r["model"] == "reference"
        and r["stopped_by_rule"]
        and (est := run_estimate(rows, r["steps"], r["latent"])) is not None
        and est <= budget_s
    ]
    return max(fits, key=lambda r: r["val_top1_macro_f1"], default=None)


def choices_text(rows: list[dict]) -> str:
    """One line per preset budget: the configuration :func:`choose` takes, its validation score and estimate."""
    lines = []
    for name, budget in BUDGETS.items():
        r = choose(rows, budget)
        if r is None:
            lines.append(f"- `{name}` (≤ {budget / 60:.0f} min): no measured configuration fits")
            continue
        est = run_estimate(rows, r["steps"], r["latent"])
        lines.append(
            f"- `{name}` (≤ {budget / 60:.0f} min for the whole run): **{r['steps']} × {r['latent']}** "
            f"(steps × latent) — the best validation top-1 macro F1 of the reference within the budget "
            f"({r['val_top1_macro_f1']:.3f}; estimated run {est / 60:.0f} min)"
        )
    return "\n".join(lines)


def table(rows: list[dict]) -> str:
    """The study as a Markdown table (fold means; the folds each row averages are named)."""
    from tabulate import tabulate

    body = [
        [
            r["model"],
            r["steps"],
            r["latent"],
            ",".join(map(str, r["folds"])),
            f"{r['val_top1_macro_f1']:.3f}",
            f"{r['val_top3_macro_f1']:.3f}",
            f"{r['val_f1@50']:.3f}",
            f"{r['test_top1_macro_f1']:.3f}",
            f"{r['test_top3_macro_f1']:.3f}",
            f"{r['test_f1@50']:.3f}",
            ",".join(map(str, r["best_iterations"])),
            "yes" if r["stopped_by_rule"] else "**no**",
            f"{r['samples_per_s']:.0f}",
            f"{r['wall_seconds_per_fold']:.0f}",
        ]
        for r in rows
    ]
    headers = [
        "model", "steps", "latent", "folds", "val F1", "val F1@3", "val F1@50", "test F1", "test F1@3",
        "test F1@50", "best iteration", "stopped by rule", "samples/s", "s per fold",
    ]  # fmt: skip
    return tabulate(body, headers=headers, tablefmt="github", disable_numparse=True)


def plot(rows: list[dict], path: str | Path) -> Path:
    """Validation and test top-1 macro F1 against the wall time of a fold, one point per configuration."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2), dpi=110, sharey=True)
    colors = {"reference": "tab:blue", "no-temporal": "tab:orange", "contact": "tab:green", "centroids": "tab:red"}
    for ax, part in zip(axes, ("val", "test")):
        for model in dict.fromkeys(r["model"] for r in rows):
            rs = [r for r in rows if r["model"] == model]
            ax.scatter([r["wall_seconds_per_fold"] for r in rs], [r[f"{part}_top1_macro_f1"] for r in rs],
                       label=model, color=colors.get(model), s=28)  # fmt: skip
            for r in rs:
                ax.annotate(f"{r['steps']}×{r['latent']}", (r["wall_seconds_per_fold"], r[f"{part}_top1_macro_f1"]),
                            fontsize=7, xytext=(3, 3), textcoords="offset points")  # fmt: skip
        ax.set_xscale("log")
        ax.set_xlabel("wall time per fold (s, log scale)")
        ax.set_title(f"{'validation take' if part == 'val' else 'test subject'}: top-1 macro F1")
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("top-1 macro F1 (fold mean)")
    axes[0].legend(fontsize=8)
    fig.suptitle("steps × latent size (labels); " + ", ".join(sorted({c for r in rows for c in r["cpu"]})), fontsize=9)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return Path(path)


def report(out: str | Path) -> dict[str, Path]:
    """Pool a study folder's cells into ``study.md``, ``study.json`` and ``study.png`` there."""
    out = Path(out)
    cells = load_cells(out)
    rows = summarize(cells)
    first = cells[0]
    header = (
        f"{first['dataset']['id']} ({first['dataset']['content_hash'][:12]}), preset {first['preset']} recipe, "
        f"pair seeds 100·seed + fold, iteration cap {first['config']['train']['max_iterations']}; "
        f"{', '.join(sorted({c for r in rows for c in r['cpu']}))}, "
        f"{'/'.join(map(str, sorted({t for r in rows for t in r['torch_threads']})))} torch thread(s)"
    )
    md = out / "study.md"
    choices = choices_text(rows)
    md.write_text(
        f"# Steps × latent study\n\n{header}\n\n{table(rows)}\n\nPreset choices (validation only):\n\n{choices}\n"
    )
    js = write_json_atomic(out / "study.json", {"header": header, "rows": rows, "choices": choices})
    return {"table": md, "json": js, "figure": plot(rows, out / "study.png")}
