"""The robustness track on the leaderboard: an entry's robustness.npz and robustness.json, the table, the figure.

An entry of a dataset with corrupted versions (``bimacs-sim-v2``) may hold, beside its three files:

    robustness.npz    the top-1 actions of every cell (:mod:`bimanual_bench.robustness`, all 51 cells)
    robustness.json   each cell's figures as the scorer computes them, and the cells' content hashes

and then declares in ``meta.json`` its ``augmentation``: what of the simulator's noise model (public, so usable
for training) it trained with, "none" for none; the table shows it.

``entries.add_robustness`` validates and adds both (``bimanual-bench leaderboard add-robustness``); ``verify`` re-scores
them and checks that every entry's cells were generated from the same corrupted sets. The dataset's README gets
the robustness table (mCE, relative mCE, the validation corruptions apart, per-corruption CE), normalised by the
entry named :data:`NORMALISER`, and the figure ``robustness.svg`` (F1 against severity, one panel per corruption,
one line per entry). Both are written by ``leaderboard render``.
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Callable, Mapping
from pathlib import Path

from tabulate import tabulate

from ..errors import BimanualBenchError
from ..jsonread import read_json_file
from ..registry import CORRUPTIONS, SEVERITIES, SPECS, TEST_CORRUPTIONS, VALIDATION_CORRUPTIONS
from ..robustness import RobustnessError, RobustnessPredictions, check_base, load, load_folder, parse, read_bytes
from ..scoring.robustness import ALL_CELLS, CLEAN, cell_name, corruption_errors

ROBUSTNESS_NPZ, ROBUSTNESS_JSON = "robustness.npz", "robustness.json"
ROBUSTNESS_FILES: tuple[str, ...] = (ROBUSTNESS_NPZ, ROBUSTNESS_JSON)
FIGURE = "robustness.svg"
NORMALISER = "reference"
"""The entry whose cells normalise every CE (the paper's network, quick preset): its mCE is 100."""
FORMAT = "bimanual-bench-robustness-scores/1"
MAX_BYTES = 5 * 1024 * 1024
_ROUND = 6


def _sha256(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def robustness_document(rp: RobustnessPredictions, dataset, *, npz: bytes) -> dict:
    """``robustness.json`` for ``rp`` scored against ``dataset``."""
    scores = rp.scores(dataset)
    return {
        "format": FORMAT,
        "dataset": rp.dataset,
        "content_hash": rp.content_hash,
        "predictions_sha256": _sha256(npz),
        "cells": {
            c: {**{k: round(v, _ROUND) for k, v in scores[c].items()}, "content_hash": rp.cells[c][0]} for c in scores
        },
    }


def _complete(rp: RobustnessPredictions, where: str) -> None:
    missing = [c for c in ALL_CELLS if c not in rp.cells]
    if missing:
        raise RobustnessError(
            f"{where}: {len(missing)} of the track's {len(ALL_CELLS)} cells missing, e.g. {missing[0]}"
        )


def check_augmentation(text) -> str:
    if not isinstance(text, str) or not text.strip() or len(text) > 500:
        raise RobustnessError(
            "augmentation: declare what of the simulator's noise model the entry trained with, in at most 500 "
            "characters ('none' for training on the dataset as it is)"
        )
    return text.strip()


def other_cell_hashes(board: Path, skip: str) -> dict[str, str]:
    """The cells' content hashes of the board's entries with robustness scores (but ``skip``), one per cell."""
    out: dict[str, str] = {}
    for e_dir in sorted(p for p in board.iterdir() if p.is_dir() and not p.name.startswith((".", "_"))):
        if e_dir.name == skip or not (e_dir / ROBUSTNESS_JSON).is_file():
            continue
        doc = read_robustness(e_dir)
        for c, v in doc["cells"].items():
            out.setdefault(c, v["content_hash"])
    return out


def _hash_problems(doc: Mapping, known: Mapping[str, str], where: str) -> list[str]:
    return [
        f"{where}: cell {c} was made from a set of content hash {v['content_hash'][:16]}…, the board's other entries "
        f"from {known[c][:16]}… (a different generator?)"
        for c, v in doc["cells"].items()
        if c in known and known[c] != v["content_hash"]
    ]


def prepare_robustness(predictions: str | Path, dataset, *, board: Path, entry: str) -> dict[str, bytes]:
    """Validate a complete robustness predictions file (or a run's folder of cell files) against ``dataset`` and
    the board's other entries; returns the entry's two files as bytes (nothing is written here)."""
    if not SPECS[dataset.id].corruptions:
        raise RobustnessError(f"{dataset.id} has no robustness track (no corrupted versions)")
    where = str(predictions)
    rp = load_folder(predictions) if Path(predictions).is_dir() else load(predictions)
    check_base(rp, dataset, where=where)
    _complete(rp, where)
    npz = rp.to_bytes()
    doc = robustness_document(rp, dataset, npz=npz)
    known = other_cell_hashes(board, entry) if board.is_dir() else {}
    problems = _hash_problems(doc, known, where)
    if problems:
        raise RobustnessError("; ".join(problems))
    return {ROBUSTNESS_NPZ: npz, ROBUSTNESS_JSON: (json.dumps(doc, indent=1) + "\n").encode()}


def read_robustness(entry_dir: Path) -> dict:
    """An entry's parsed ``robustness.json``, its structure checked."""
    path = entry_dir / ROBUSTNESS_JSON
    doc = read_json_file(path, what=ROBUSTNESS_JSON, max_bytes=MAX_BYTES, error=RobustnessError)
    if not isinstance(doc, dict) or doc.get("format") != FORMAT:
        raise RobustnessError(f"{path}: not a {FORMAT} document")
    cells = doc.get("cells")
    if not isinstance(cells, dict) or list(cells) != list(ALL_CELLS):
        raise RobustnessError(f"{path}: 'cells' must hold every cell of the track in order ({len(ALL_CELLS)})")
    for c, v in cells.items():
        if not isinstance(v, dict) or set(v) != {"top1_macro_f1", "f1@50", "content_hash"}:
            raise RobustnessError(f"{path}: cell {c}: expected top1_macro_f1, f1@50 and content_hash")
    return doc


def verify_robustness(
    e_dir: Path, dataset, problems: list[str], known: dict[str, str], meta, differences: Callable
) -> None:
    """Re-score an entry's robustness files (when it has them) into ``problems``; ``known`` collects the board's
    cell hashes, so entries made from different corrupted sets are reported; ``meta`` (its parsed meta.json) must
    declare the ``augmentation``; ``differences(stored, fresh)`` lists where two documents differ (verify's)."""

    present = [f for f in ROBUSTNESS_FILES if os.path.lexists(e_dir / f)]
    if not present:
        return
    if len(present) != len(ROBUSTNESS_FILES):
        problems.append(f"{e_dir}: holds {present[0]} without {[f for f in ROBUSTNESS_FILES if f not in present]}")
        return
    try:
        stored = read_robustness(e_dir)
        raw = read_bytes(e_dir / ROBUSTNESS_NPZ)
        rp = parse(raw, where=str(e_dir / ROBUSTNESS_NPZ))
        check_base(rp, dataset, where=str(e_dir / ROBUSTNESS_NPZ))
        _complete(rp, str(e_dir / ROBUSTNESS_NPZ))
    except BimanualBenchError as exc:
        problems.append(str(exc))
        return
    if isinstance(meta, dict) and "augmentation" not in meta:
        problems.append(f"{e_dir / 'meta.json'}: an entry on the robustness track declares its 'augmentation'")
    fresh = robustness_document(rp, dataset, npz=raw)
    problems += [f"{e_dir / ROBUSTNESS_JSON}: {d}" for d in differences(stored, fresh)]
    problems += _hash_problems(stored, known, str(e_dir / ROBUSTNESS_JSON))
    for c, v in stored["cells"].items():
        known.setdefault(c, v["content_hash"])


# -- the table and the figure -----------------------------------------------------------------------------------
def _docs(entries: list) -> dict[str, dict]:
    out = {}
    for e in entries:
        if (Path(e.path) / ROBUSTNESS_JSON).is_file():
            out[e.name] = {**read_robustness(Path(e.path)), "augmentation": e.meta.get("augmentation", "–")}
    return out


def _num(v, digits: int = 1) -> str:
    return "–" if v is None else f"{v:.{digits}f}"


def robustness_section(dataset_id: str, entries: list) -> list[str]:
    """The README lines of the robustness table ([] when no entry has robustness scores)."""
    docs = _docs(entries)
    if not docs:
        return []
    lines = [
        "## Robustness",
        "",
        "Scores as perception fails (ImageNet-C's protocol for scene graphs; the rules and the corruptions: "
        "[docs/robustness.md](../../docs/robustness.md)). Each fold's model predicts its test subject in "
        f"{len(CORRUPTIONS)} corrupted versions of {dataset_id} at 5 severities; CE = Σ_s (1 − F1) over "
        f"Σ_s (1 − F1) of the `{NORMALISER}` entry, relative CE the same of the drop from the entry's own clean "
        "score; mCE = 100 × the mean CE over the test corruptions (the normaliser: 100; lower is better). "
        "camera-tilt and frame-rate are held out for model selection: val. mCE, not in the mCE. F1 is top-1 macro "
        "F1; one training run (the first seed) per entry.",
        "",
    ]
    if NORMALISER not in docs:
        return lines + [f"No `{NORMALISER}` entry with robustness scores yet: CE needs it as the normaliser.", ""]
    ref = docs[NORMALISER]["cells"]
    rows = []
    errs = {n: corruption_errors(d["cells"], ref) for n, d in docs.items()}
    for name in sorted(docs, key=lambda n: (errs[n]["mce"] is None, errs[n]["mce"] or 0.0, n)):
        d, e = docs[name], errs[name]
        mean_f1 = sum(d["cells"][cell_name(c, s)]["top1_macro_f1"] for c in TEST_CORRUPTIONS for s in SEVERITIES)
        rows.append(
            [
                name,
                f"{d['cells'][CLEAN]['top1_macro_f1']:.3f}",
                f"{mean_f1 / (len(TEST_CORRUPTIONS) * len(SEVERITIES)):.3f}",
                _num(e["mce"]),
                _num(e["relative_mce"]),
                _num(e["validation_mce"]),
                *(
                    _num(None if e["per_corruption"][c]["ce"] is None else 100 * e["per_corruption"][c]["ce"], 0)
                    for c in CORRUPTIONS
                ),
                d["augmentation"],
            ]
        )
    headers = ["entry", "clean F1", "corrupted F1", "mCE", "rel. mCE", "val. mCE", *CORRUPTIONS, "augmentation"]
    lines += [tabulate(rows, headers=headers, tablefmt="github", disable_numparse=True), ""]
    lines += [f"![F1 against severity, one panel per corruption]({FIGURE})", ""]
    return lines


def robustness_figure(dataset_id: str, entries: list) -> str | None:
    """``robustness.svg``: top-1 macro F1 against severity (0 = clean), one panel per corruption, one line per
    entry; deterministic SVG text (None when no entry has robustness scores)."""
    docs = _docs(entries)
    if not docs:
        return None
    import matplotlib.style
    from matplotlib import rc_context
    from matplotlib.figure import Figure

    from .figures import RC, _svg

    names = sorted(docs)
    with matplotlib.style.context("default"), rc_context(RC):
        fig = Figure(figsize=(13, 5.6), layout="tight")
        axes = fig.subplots(2, 5, sharex=True, sharey=True)
        for ax, c in zip(axes.ravel(), CORRUPTIONS):
            for n in names:
                cells = docs[n]["cells"]
                ys = [cells[CLEAN]["top1_macro_f1"], *(cells[cell_name(c, s)]["top1_macro_f1"] for s in SEVERITIES)]
                ax.plot(range(len(ys)), ys, marker="o", ms=3, lw=1.2, label=n)
            ax.set_title(c + (" (validation)" if c in VALIDATION_CORRUPTIONS else ""))
            ax.set_xticks(range(len(SEVERITIES) + 1))
        for ax in axes[:, 0]:
            ax.set_ylabel("top-1 macro F1")
        for ax in axes[-1]:
            ax.set_xlabel("severity (0 = clean)")
        axes[0, 0].legend(loc="lower left", fontsize=7)
        fig.suptitle(f"{dataset_id}: robustness track")
        return _svg(fig)


__all__ = [
    "FIGURE",
    "NORMALISER",
    "ROBUSTNESS_FILES",
    "ROBUSTNESS_JSON",
    "ROBUSTNESS_NPZ",
    "check_augmentation",
    "prepare_robustness",
    "read_robustness",
    "robustness_figure",
    "robustness_section",
    "verify_robustness",
]
