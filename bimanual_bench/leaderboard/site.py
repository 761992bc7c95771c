"""``bimanual-bench leaderboard site --out DIR``: the leaderboards as a static web site, from the committed entries.

Layout of ``DIR`` (it opens from disk, offline: no server, no CDN, one small script of its own)::

    index.html                           the datasets
    assets/style.css, assets/sort.js     the look; sorting the tables (mouse and keyboard: a button per header)
    <dataset-id>/index.html              the ranked table, its figures
    <dataset-id>/_figures/*.svg          the figures (:mod:`.figures`, the same bytes ``render`` commits)
    <dataset-id>/robustness.svg          the robustness track's figure, once an entry has its files
    <dataset-id>/entries/<entry>.html    one entry: Table I, per-fold scores, confusion matrix, its meta.json

The pages are Jinja2 templates (``templates/``, package data) with autoescape on: every field of ``meta.json`` is
text, never markup, and only an http(s) link (:func:`~.meta.is_url`) becomes an ``href``; code kept in this
repository is shown as its path. Each page also carries a Content-Security-Policy that allows the site's own
script, style sheet and images and nothing else (no inline script), should anything slip through.
"""

from __future__ import annotations

import json
import os
import shutil
from importlib import resources
from pathlib import Path
from urllib.parse import quote

import jinja2

from ..atomic import install_folder, new_temp_folder
from ..errors import BimanualBenchError
from ..vocab import ACTIONS
from .entries import DEFAULT_LEADERBOARD, Entry, load_entries
from .figures import FIGURES, FIGURES_DIR, figure_svgs
from .meta import is_url, mirroring_of
from .render import inputs_text, interval_text, ranks, score_text, superseded_by, versus_text
from .robustness import FIGURE as ROBUSTNESS_FIGURE
from .robustness import robustness_figure
from .runs import n_runs
from .views import PER_CLASS_FIELDS, confusion, paper_f1, per_class, per_fold, run_reports

MARKER = ".bimanual-bench-site"
"""The file that marks a folder as a site this command built: only such a folder (or an empty one) is replaced."""
ASSETS = ("style.css", "sort.js")


class SiteError(BimanualBenchError):
    """The site cannot be built where asked."""


def _env() -> jinja2.Environment:
    env = jinja2.Environment(
        loader=jinja2.PackageLoader("bimanual_bench.leaderboard", "templates"),
        autoescape=True,
        undefined=jinja2.StrictUndefined,
        trim_blocks=True,
        lstrip_blocks=True,
        keep_trailing_newline=True,
    )
    env.filters["f3"] = lambda v: "–" if v is None else f"{v:.3f}"
    env.filters["pct"] = lambda v: f"{100 * v:.1f}"
    return env


def href(url) -> str | None:
    """``url`` where it may become a link (an http(s) one), else None: ``javascript:``, ``data:`` and the rest are
    shown as text."""
    return url if is_url(url) else None


def _cell(text, value=None, link: str | None = None) -> dict:
    return {"text": str(text), "value": None if value is None else repr(float(value)), "href": link}


COLUMNS: tuple[tuple[str, bool], ...] = (
    ("#", True),
    ("entry", False),
    ("method", False),
    ("preset", False),
    ("top-1 macro F1", True),
    ("95 % interval", True),
    ("vs the entry above", True),
    ("runs", True),
    ("top-3 macro F1", True),
    ("F1@10", True),
    ("F1@25", True),
    ("F1@50", True),
    ("latency ms, median", True),
    ("latency ms, p95", True),
    ("hardware", False),
    ("inputs", False),
    ("parameters", True),
    ("code", False),
)
"""The ranked table's columns: (header, sortable). Every numeric column sorts; text columns do not."""


def _code_cell(code) -> dict:
    return _cell(code, link=href(code))


def table_rows(entries: list[Entry]) -> list[list[dict]]:
    """The ranked table's cells, row by row, in :data:`COLUMNS` order; ``value`` is the number a column sorts by."""
    rows = []
    order, numbers, tests = ranks(entries)
    for rank, e, test in zip(numbers, order, tests):
        m, s = e.meta, e.scores
        block = s.get("bootstrap")
        low = block["interval"][0] if isinstance(block, dict) else None
        batched = " (batched)" if m.get("latency_batched") else ""
        rows.append(
            [
                _cell(rank, rank),
                _cell(e.name, link=f"entries/{quote(e.name)}.html"),
                _cell(m["method"]),
                _cell(m.get("preset", "–")),
                _cell(score_text(s), s["top1_macro_f1"]),
                _cell(interval_text(s), low),
                _cell(versus_text(test), None if test is None else -test["difference"]),
                _cell(n_runs(s), n_runs(s)),
                _cell(f"{s['top3_macro_f1']:.3f}", s["top3_macro_f1"]),
                *(_cell(f"{s[k]:.3f}", s[k]) for k in ("f1@10", "f1@25", "f1@50")),
                _cell(f"{m['latency_ms_median']:.3g}{batched}", m["latency_ms_median"]),
                _cell(f"{m['latency_ms_p95']:.3g}", m["latency_ms_p95"]),
                _cell(m["hardware"]),
                _cell(inputs_text(m["inputs"])),
                _cell(f"{m['parameters']:,}", m["parameters"]),
                _code_cell(m["code"]),
            ]
        )
    return rows


def _shade(v: float) -> int:
    """A confusion cell's shade class 0..10 (the style sheet's ``h0``..``h10``; no inline style)."""
    return max(0, min(10, round(10 * v)))


def entry_context(entry: Entry) -> dict:
    """What an entry's page shows, from its ``meta.json`` and ``scores.json``."""
    m, s = entry.meta, entry.scores
    top1, top3 = per_class(s, "top1"), per_class(s, "top3")
    paper1, paper3 = paper_f1("top1"), paper_f1("top3")
    table_i = [
        {
            "name": c,
            **{k: top1[c][k] for k in PER_CLASS_FIELDS},
            "f1_top3": top3[c]["f1"],
            "paper_top1": paper1[i],
            "paper_top3": paper3[i],
        }
        for i, c in enumerate(ACTIONS)
    ]
    validation = m.get("validation", {})
    val_keys = sorted({k for fold in validation.values() if isinstance(fold, dict) for k in fold})
    folds = [
        {"fold": f, **v, "validation": [validation.get(f, {}).get(k) for k in val_keys]} for f, v in per_fold(s).items()
    ]
    matrix = confusion(s, "top1")
    reports = run_reports(s)
    summary = [
        ("top-1 macro F1", score_text(s)),
        ("95 % interval (bootstrap over recordings)", interval_text(s)),
        ("top-3 macro F1", f"{s['top3_macro_f1']:.3f}"),
        ("top-1 / top-3 micro F1", f"{s['top1_micro_f1']:.3f} / {s['top3_micro_f1']:.3f}"),
        ("segmental F1@10 / @25 / @50 (per-sequence)", f"{s['f1@10']:.3f} / {s['f1@25']:.3f} / {s['f1@50']:.3f}"),
        ("edit score (per-sequence)", f"{s['edit']:.3f}" if "edit" in s else "–"),
        ("runs (seeds)", str(n_runs(s))),
        (
            "latency ms per frame, median / p95",
            f"{m['latency_ms_median']:.3g} / {m['latency_ms_p95']:.3g}"
            + (" (batched)" if m.get("latency_batched") else " (online, one act call per frame)"),
        ),
        ("hardware", m["hardware"]),
        ("parameters", f"{m['parameters']:,}"),
        ("inputs", inputs_text(m["inputs"])),
        ("preset", m.get("preset", "–")),
        ("mirroring", mirroring_of(m)),
        ("training seeds", ", ".join(str(x) for x in m["seeds"]) or "none"),
    ]
    return {
        "entry": entry,
        "meta": m,
        "summary": summary,
        "code": _code_cell(m["code"]),
        "paper": _code_cell(m["paper"]) if m.get("paper") else None,
        "runs": n_runs(s),
        "table_i": table_i,
        "folds": folds,
        "val_keys": val_keys,
        "classes": ACTIONS,
        "confusion": [
            {"name": c, "cells": [{"value": v, "shade": _shade(v)} for v in row]} for c, row in zip(ACTIONS, matrix)
        ],
        "seed_runs": [
            {
                "file": r.get("predictions", "predictions.npz"),
                "top1": r["top1_macro_f1"],
                "top3": r["top3_macro_f1"],
                "f1_50": r["f1@50"],
            }
            for r in reports
        ]
        if len(reports) > 1
        else [],
        "meta_fields": [(k, v if isinstance(v, str) else json.dumps(v, indent=2)) for k, v in m.items()],
    }


def site_files(boards: dict[str, list[Entry]]) -> dict[str, bytes]:
    """``{relative path: bytes}`` of the whole site for ``boards`` (dataset id -> entries)."""
    env = _env()
    files: dict[str, bytes] = {}

    def page(path: str, template: str, **context) -> None:
        root = "../" * path.count("/")
        files[path] = env.get_template(template).render(root=root, **context).encode("utf-8")

    static = resources.files("bimanual_bench.leaderboard") / "templates" / "static"
    for name in ASSETS:
        files[f"assets/{name}"] = (static / name).read_bytes()
    datasets = []
    shown = {d for d, entries in boards.items() if entries}
    for dataset_id in sorted(boards):
        entries = boards[dataset_id]
        if not entries:
            continue
        order = ranks(entries)[0]
        best = order[0]
        datasets.append(
            {
                "id": dataset_id,
                "href": f"{quote(dataset_id)}/index.html",
                "entries": len(entries),
                "best": best,
                "superseded_by": superseded_by(dataset_id),
            }
        )
        for name, svg in figure_svgs(dataset_id, order).items():
            files[f"{dataset_id}/{FIGURES_DIR}/{name}"] = svg.encode("utf-8")
        figures = [(f"{FIGURES_DIR}/{quote(n)}", caption) for n, caption in FIGURES.items()]
        robustness = robustness_figure(dataset_id, entries)  # once an entry holds the robustness track's files
        if robustness is not None:
            files[f"{dataset_id}/{ROBUSTNESS_FIGURE}"] = robustness.encode("utf-8")
            figures.append((ROBUSTNESS_FIGURE, "Robustness track: top-1 macro F1 against severity, per corruption"))
        hashes = sorted({e.meta["content_hash"] for e in entries})
        page(
            f"{dataset_id}/index.html",
            "dataset.html",
            dataset_id=dataset_id,
            columns=COLUMNS,
            rows=table_rows(entries),
            hashes=hashes,
            superseded_by=superseded_by(dataset_id),
            successor_shown=superseded_by(dataset_id) in shown,
            figures=figures,
        )
        for e in entries:
            page(f"{dataset_id}/entries/{e.name}.html", "entry.html", dataset_id=dataset_id, **entry_context(e))
    page("index.html", "index.html", datasets=datasets)
    files[MARKER] = b"built by bimanual-bench leaderboard site; the whole folder is replaced by the next build\n"
    return files


def _replaceable(out: Path) -> bool:
    """``out`` is absent, an empty folder, or a site built before (a real folder holding :data:`MARKER`)."""
    if not os.path.lexists(out):
        return True
    if out.is_symlink() or not out.is_dir():
        return False
    return (out / MARKER).is_file() or not any(out.iterdir())


def build_site(
    out: str | Path, leaderboard: str | Path = DEFAULT_LEADERBOARD, *, boards: dict[str, list[Entry]] | None = None
) -> dict[str, bytes]:
    """Write the site of ``leaderboard``'s entries (or of ``boards``) to ``out``; returns what it wrote.

    ``out`` must be absent, empty, or a site built before (it holds :data:`MARKER`): it is then replaced whole, by
    a rename of a folder written beside it. Any other folder is refused with :class:`SiteError`.
    """
    out = Path(out)
    if not _replaceable(out):
        raise SiteError(
            f"{out}: exists and is not a site built by 'bimanual-bench leaderboard site' (no {MARKER} in it); "
            "choose an absent or empty folder for --out"
        )
    files = site_files(load_entries(leaderboard) if boards is None else boards)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = new_temp_folder(out.parent, out.name)
    try:
        for rel, data in files.items():
            path = tmp / rel
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_bytes(data)
        os.chmod(tmp, 0o755)
        install_folder(tmp, out, overwrite=True)  # _replaceable refused a folder that may not be replaced
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return files


__all__ = ["ASSETS", "COLUMNS", "MARKER", "SiteError", "build_site", "entry_context", "href", "site_files"]
