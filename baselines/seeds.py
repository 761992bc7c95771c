"""``reproduce --seeds K``: ``K`` ordinary runs side by side, and Table II as mean ± std over them.

Layout of ``--out DIR`` with ``--seeds K --seed S``::

    DIR/seed_<s>/      for s = S, S+1, ..., S+K-1: an ordinary, complete run folder, exactly what
                       ``reproduce --seed s --out DIR/seed_<s>`` writes (pair seeds 100 * s + fold)
    DIR/seeds.json     per model and figure: the value of every seed, their mean and std (sample std, ddof 1)
    DIR/table_ii.md    Table II with mean ± std over the seeds

A seed folder made by a separate ``reproduce --seed s --out DIR/seed_<s>`` is the same folder: ``--seeds`` reuses
its finished pairs, and ``submit --run DIR`` reads either. The summary is built from each seed's ``table_ii.json``
(the official scorer's figures of that run), so it needs no re-scoring. ``DIR`` itself is never a run folder.
"""

from __future__ import annotations

import re
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from tabulate import tabulate

from bimanual_bench.atomic import write_json_atomic, write_text_atomic
from bimanual_bench.errors import BimanualBenchError
from bimanual_bench.jsonread import read_json_file
from bimanual_bench.scoring.bootstrap import mean_std

from .run_folder import RunFolder

SEEDS_FORMAT = "bimanual-bench-baselines/seeds"
SEED_DIR = re.compile(r"seed_(0|[1-9][0-9]*)")
FIGURES = ("top1_macro_f1", "top3_macro_f1", "f1@10", "f1@25", "f1@50")
"""The figures of Table II summarised over seeds."""


class SeedsError(BimanualBenchError, ValueError):
    """A multi-seed folder that is not one: a run folder at its top, seeds of different runs, a missing table."""


def seed_dir(out: str | Path, seed: int) -> Path:
    return Path(out) / f"seed_{seed}"


def run_folders(run: str | Path) -> list[tuple[int | None, Path]]:
    """The run folders of ``run``: ``[(None, run)]`` for an ordinary run folder (it holds ``run.json``), else
    ``[(s, run/seed_<s>), ...]`` by increasing seed for a multi-seed folder."""
    run = Path(run)
    if RunFolder(run).is_run():
        return [(None, run)]
    found = sorted((int(m.group(1)), p) for p in run.glob("seed_*") if p.is_dir() and (m := SEED_DIR.fullmatch(p.name)))
    if not found:
        raise SeedsError(f"{run}: not a reproduce run folder (no run.json) nor a multi-seed one (no seed_<s>/ folders)")
    lacking = [str(p) for _, p in found if not RunFolder(p).is_run()]
    if lacking:
        raise SeedsError(f"{run}: seed folder(s) without run.json (not reproduce run folders): {lacking}")
    return found


def check_seeds(seeds, out: str | Path) -> Path:
    """``out`` as a Path, after checking ``seeds`` (a positive int) and that ``out`` is not an ordinary run folder."""
    if isinstance(seeds, bool) or not isinstance(seeds, int) or seeds < 1:
        raise SeedsError(f"--seeds must be a positive number of seeds, got {seeds!r}")
    out = Path(out)
    if RunFolder(out).run_json.exists():
        raise SeedsError(
            f"{out} is an ordinary run folder (it holds run.json); --seeds writes {out}/seed_<s>/ folders: "
            "use another --out"
        )
    return out


@dataclass
class SeedsResult:
    """What ``reproduce_seeds`` ran: each seed's :class:`~baselines.reproduce.ReproduceResult` and the summary."""

    out: Path
    results: dict[int, object]
    summary: dict = field(default_factory=dict)
    table: str = ""


def reproduce_seeds(
    dataset,
    *,
    seeds: int,
    seed: int = 0,
    out: str | Path,
    log: Callable[[str], None] = print,
    **kwargs,
) -> SeedsResult:
    """Run :func:`baselines.reproduce.reproduce` for seeds ``seed .. seed + seeds - 1`` into ``out/seed_<s>`` (each
    an ordinary run folder; finished pairs are reused as by any re-run), then write ``seeds.json`` and
    ``table_ii.md`` at ``out``. ``kwargs`` go to every ``reproduce`` call."""
    from .reproduce import reproduce

    out = check_seeds(seeds, out)
    results = {}
    for s in range(seed, seed + seeds):
        log(f"seed {s} of {seed}..{seed + seeds - 1}: {seed_dir(out, s)}")
        results[s] = reproduce(dataset, seed=s, out=seed_dir(out, s), log=log, **kwargs)
    summary, table = write_summary(out, list(results))
    return SeedsResult(out, results, summary, table)


def _table(path: Path, seed: int) -> dict:
    doc = read_json_file(path, what="table_ii.json", max_bytes=16 << 20, error=SeedsError)
    if not isinstance(doc, dict) or not isinstance(doc.get("models"), dict):
        raise SeedsError(f"{path}: not a reproduce run's Table II (no 'models' object)")
    if doc.get("seed") != seed:
        raise SeedsError(f"{path}: made with seed {doc.get('seed')!r}, but its folder is seed_{seed}")
    return doc


def summarise(out: str | Path, seeds: list[int]) -> dict:
    """``seeds.json``'s record: per model and figure the per-seed values (each seed's ``table_ii.json``), their mean
    and sample std; every seed must come from the same dataset, preset, folds and models."""
    out = Path(out)
    tables = {}
    for s in seeds:
        path = seed_dir(out, s) / "table_ii.json"
        if not path.is_file():
            raise SeedsError(f"{path}: missing (seed {s}'s run has not finished every pair)")
        tables[s] = _table(path, s)
    first = tables[seeds[0]]
    for s, t in tables.items():
        for k in ("dataset", "content_hash", "preset", "folds"):
            if t.get(k) != first.get(k):
                raise SeedsError(
                    f"{seed_dir(out, s) / 'table_ii.json'}: {k} {t.get(k)!r}, but seed {seeds[0]} has "
                    f"{first.get(k)!r}: seeds of different runs are never averaged"
                )
        if sorted(t["models"]) != sorted(first["models"]):
            raise SeedsError(
                f"{seed_dir(out, s)}: models {sorted(t['models'])}, seed {seeds[0]}: {sorted(first['models'])}"
            )
    models = {}
    for m in first["models"]:
        models[m] = {}
        for fig in FIGURES:
            values = [float(tables[s]["models"][m][fig]) for s in seeds]
            mean, std = mean_std(values)
            models[m][fig] = {"mean": mean, "std": std, "per_seed": dict(zip(map(str, seeds), values))}
    return {
        "format": SEEDS_FORMAT,
        "format_version": 1,
        **{k: first[k] for k in ("dataset", "content_hash", "preset", "folds")},
        "seeds": seeds,
        "runs": [f"seed_{s}" for s in seeds],
        "std": "sample standard deviation over seeds (ddof 1); none for one seed",
        "models": models,
    }


def _pm(figure: dict) -> str:
    return f"{figure['mean']:.3f}" if figure["std"] is None else f"{figure['mean']:.3f} ± {figure['std']:.3f}"


def table_ii_seeds(summary: dict, tablefmt: str = "github") -> str:
    """Table II as mean ± std over seeds (each seed's pooled figure), one row per model."""
    headers = ["model", "macro F1", "macro F1@3", "F1@10", "F1@25", "F1@50", "seeds"]
    rows = [[m, *(_pm(figs[f]) for f in FIGURES), len(summary["seeds"])] for m, figs in summary["models"].items()]
    return tabulate(rows, headers=headers, tablefmt=tablefmt, disable_numparse=True)


def write_summary(out: str | Path, seeds: list[int]) -> tuple[dict, str]:
    """Write ``out/seeds.json`` and ``out/table_ii.md`` from the seeds' runs; returns the record and the table."""
    out = Path(out)
    summary = summarise(out, seeds)
    table = table_ii_seeds(summary)
    write_json_atomic(out / "seeds.json", summary)
    header = (
        f"{summary['dataset']} ({summary['content_hash'][:12]}), preset {summary['preset']}, seeds "
        f"{seeds[0]}..{seeds[-1]} ({len(seeds)}), folds {','.join(map(str, summary['folds']))}; each seed's pooled "
        "figure, then mean ± sample std over seeds"
    )
    write_text_atomic(out / "table_ii.md", f"# Table II over seeds\n\n{header}\n\n{table}\n")
    return summary, table
