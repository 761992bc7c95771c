"""``bimanual-bench score PREDICTIONS --dataset ID``: the official scorer on a predictions file.

Prints Table I (per class, top-1 | top-3, and which classes the macro averages cover), the Table II row, the
segmental table (F1@{10,25,50} under both named conventions, and the edit score) and the per-fold macro F1 with
its mean ± std; writes ``report.json``
(:meth:`Report.to_dict`), ``confusion_top1.png``, ``confusion_top3.png`` and ``timeline.png`` (``--timeline KEY``;
default: the first test recording) to ``--out`` (default: ``<predictions stem>_report/`` beside the predictions).

Bad input (a missing or unreadable file, an unknown dataset id, a missing recording, NaN scores) raises a
:class:`~bimanual_bench.errors.BimanualBenchError`, which the main command line prints as one line (exit code 1); a
bad ``--folds`` is a usage error (one line, exit code 2; :mod:`bimanual_bench.cli`).
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Sequence
from pathlib import Path

from ..data import load_dataset
from ..errors import BimanualBenchError, option_errors
from ..splits import FOLDS, parse_folds

SEGMENTAL_HEADERS = ("convention", "F1@10", "F1@25", "F1@50", "edit")
FOLD_HEADERS = ("fold", "test recordings", "macro F1", "macro F1@3")
OUTPUT_FILES = ("report.json", "confusion_top1.png", "confusion_top3.png", "timeline.png")


class OutputError(BimanualBenchError, OSError):
    """The report folder cannot be written."""


def default_out(predictions: Path) -> Path:
    """``<predictions stem>_report`` beside the predictions file."""
    return predictions.with_name(f"{predictions.stem}_report")


def segmental_table(report, tablefmt: str = "github") -> str:
    """F1@{10,25,50} and edit under both conventions, each named."""
    from tabulate import tabulate

    rows = []
    for convention, name in (("per-sequence", "per-sequence (every class)"), ("pooled", "pooled (idle excluded)")):
        seg = report.segmental[convention]
        rows.append([name, seg["f1@10"], seg["f1@25"], seg["f1@50"], seg["edit"]])
    return tabulate(rows, headers=SEGMENTAL_HEADERS, tablefmt=tablefmt, floatfmt=".3f")


def fold_table(report, dataset, tablefmt: str = "github") -> str:
    """Macro F1 (top-1, top-3) of every fold, then their mean ± population std."""
    from tabulate import tabulate

    rows = [
        [f"fold {f}", len(dataset.fold(f).test), v["top1_macro_f1"], v["top3_macro_f1"]]
        for f, v in sorted(report.per_fold.items())
    ]
    m1, s1 = report.fold_mean_std("top1_macro_f1")
    m3, s3 = report.fold_mean_std("top3_macro_f1")
    table = tabulate(rows, headers=FOLD_HEADERS, tablefmt=tablefmt, floatfmt=".3f")
    return f"{table}\nmean ± std over {len(rows)} fold(s): macro F1 {m1:.3f} ± {s1:.3f}, macro F1@3 {m3:.3f} ± {s3:.3f}"


def run_score(
    predictions: str | Path,
    dataset_id: str,
    *,
    root: str | Path | None = None,
    folds: Sequence[int] = FOLDS,
    out: str | Path | None = None,
    progress: bool = True,
    timeline: str | None = None,
) -> tuple[str, Path]:
    """Score a predictions file and write the report folder; returns the text to print and the folder."""
    from ..predictions import load_arrays, parse_compact
    from . import plot_confusion, plot_timeline, score, table_ii

    predictions = Path(predictions)
    dataset = load_dataset(dataset_id, root=root, progress=progress)
    # submit's reader: every member's header checked against the dataset before its data is inflated (a 1 MB file
    # declaring huge arrays took 1.1 GB), one rule for repeated members, and the compact format the leaderboard keeps
    preds = load_arrays(predictions, dataset)
    if "format" in preds:
        preds = parse_compact(preds, dataset, where=str(predictions)).scores(dataset)
    report = score(preds, dataset, folds)
    out = default_out(predictions) if out is None else Path(out)
    first_key = dataset.fold(report.folds[0]).test[0] if timeline is None else timeline
    scored = [k for f in report.folds for k in dataset.fold(f).test]
    if first_key not in scored:
        raise BimanualBenchError(
            f"--timeline {first_key!r} is not a test recording of folds {list(report.folds)}; e.g. {scored[0]}"
        )
    try:
        out.mkdir(parents=True, exist_ok=True)
        (out / "report.json").write_text(json.dumps(report.to_dict(), indent=2) + "\n")
        plot_confusion(report.confusion_top1, out / "confusion_top1.png", title="confusion, top prediction")
        plot_confusion(report.confusion_top3, out / "confusion_top3.png", title="confusion, top 3 predictions")
        plot_timeline(dataset, preds, first_key, out / "timeline.png")
    except OSError as exc:
        raise OutputError(f"cannot write the report to {out}: {exc.strerror or exc}") from None

    name = predictions.stem
    frames = report.top1["frames"]
    text = "\n\n".join(
        [
            f"{name}: {dataset.id} (content hash {dataset.content_hash[:12]}), folds {list(report.folds)}, "
            f"{frames} labelled hand-frames",
            "Table I (top prediction | top 3 predictions)\n" + report.table_i() + "\n" + report.macro_note(),
            "Table II\n" + table_ii({name: report}),
            "Segmental metrics (top-1 sequences per recording and hand)\n" + segmental_table(report),
            "Per fold\n" + fold_table(report, dataset),
            f"wrote {', '.join(OUTPUT_FILES)} to {out}",
        ]
    )
    return text, out


def _score_command(args: argparse.Namespace) -> int:
    with option_errors("--folds"):
        folds = parse_folds(args.folds)
    text, _ = run_score(
        args.predictions, args.dataset, root=args.root, folds=folds, out=args.out, timeline=args.timeline
    )
    print(text)
    return 0


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Add ``score`` to the main command line."""
    p = subparsers.add_parser(
        "score",
        help="score a predictions file with the official scorer",
        description="Score predictions (.npz: recording key -> scores [T, 2, 14], rows right/left hand) on a "
        "dataset's test folds: print Table I, the Table II row, segmental F1 and per-fold figures, and write "
        "report.json and the figures.",
    )
    p.add_argument("predictions", type=Path, metavar="PREDICTIONS", help="predictions .npz (see evaluate().save)")
    p.add_argument("--dataset", required=True, metavar="ID", help="dataset id, e.g. bimacs-sim-v2 or bimacs-v1")
    p.add_argument("--root", type=Path, default=None, help="KIT dataset folder (bimacs-v1 only)")
    p.add_argument("--folds", default="1-6", help="test folds: '1-6' (default), '1,3', '2'")
    p.add_argument(
        "--out", type=Path, default=None, help="report folder (default: <predictions stem>_report beside it)"
    )
    p.add_argument(
        "--timeline",
        default=None,
        metavar="KEY",
        help="recording whose timeline.png is drawn (default: the first test recording of the first fold)",
    )
    p.set_defaults(func=_score_command)
    return p


__all__ = ["add_parser", "default_out", "fold_table", "run_score", "segmental_table"]
