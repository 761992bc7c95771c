"""``bimanual-bench submit`` and ``bimanual-bench leaderboard render|verify``.

``submit PREDICTIONS [MORE ...] --meta META.json [--leaderboard leaderboards/] [--entry NAME] [--overwrite]`` validates,
re-scores and adds an entry, then re-renders the tables; ``leaderboard render`` regenerates the READMEs and the figures;
``leaderboard site --out DIR`` builds the static web site;
``leaderboard verify`` re-scores every entry and exits 1 when a stored score differs, a file is missing or a table
is out of date; ``leaderboard rescore`` rewrites the stored scores that differ (after a scorer change) and lists
what moved; ``leaderboard list`` and ``leaderboard show ENTRY`` read the boards; ``leaderboard check-meta META.json``
checks metadata before the run. ``submit`` prints every fold's score beside its validation score, flagging a fold
far below it. Problems raise a :class:`~bimanual_bench.errors.BimanualBenchError`, printed as one line.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from .entries import DEFAULT_LEADERBOARD, _load, render_leaderboard, submit
from .meta import read_meta, validate_meta
from .official import is_practice, practice_note
from .verify import VerifyError, verify


def _submit_command(args: argparse.Namespace) -> int:
    from .inspect import fold_table, fold_warning, per_fold_scores

    probe = validate_meta(read_meta(args.meta), where=str(args.meta))
    new_board = not (args.leaderboard / probe["dataset"]).is_dir()
    entry = submit(
        args.predictions,
        args.meta,
        leaderboard=args.leaderboard,
        entry=args.entry,
        overwrite=args.overwrite,
        root=args.root,
        progress=True,
        robustness=args.robustness,
        augmentation=args.augmentation,
    )
    s = entry.scores
    runs = s.get("runs", 1)
    spread = f" ± {s['top1_macro_f1_seed_std']:.3f} (mean ± std over {runs} seeds)" if runs > 1 else ""
    interval = s["bootstrap"]["interval"]
    print(
        f"added {entry.dataset_id}/{entry.name} to {args.leaderboard}: top-1 macro F1 {s['top1_macro_f1']:.3f}"
        f"{spread}, 95 % interval {interval[0]:.3f}-{interval[1]:.3f}, "
        f"top-3 macro F1 {s['top3_macro_f1']:.3f}, F1@{{10,25,50}} (per-sequence) {s['f1@10']:.3f} / "
        f"{s['f1@25']:.3f} / {s['f1@50']:.3f}, latency {s['latency_ms_median']:.3g} ms median"
    )
    table, flagged = fold_table(entry, per_fold_scores(entry))  # from the scores submit wrote, not re-read
    print("per fold (first run):\n" + table)
    if fold_warning(flagged):
        print(fold_warning(flagged))
    if new_board:
        print(f"note: started a new board {args.leaderboard / entry.dataset_id}/")
    if is_practice(entry.dataset_id):
        print(f"note: {practice_note(entry.dataset_id)}")
    return 0


def _rescore_command(args: argparse.Namespace) -> int:
    from .rescore import rescore

    print(rescore(args.leaderboard, root=args.root, dry_run=args.dry_run, progress=True).text())
    return 0


def _list_command(args: argparse.Namespace) -> int:
    from .inspect import list_text

    print(list_text(args.leaderboard))
    return 0


def _show_command(args: argparse.Namespace) -> int:
    from .inspect import find_entry, show_text

    entry = find_entry(args.entry, args.leaderboard)
    print(show_text(entry))
    return 0


def _check_meta_command(args: argparse.Namespace) -> int:
    from ..submission import FILLED_IN, check_meta

    meta = read_meta(args.meta)
    dataset_id = args.dataset or meta.get("dataset")
    if not dataset_id:
        raise VerifyError(f"{args.meta}: no 'dataset' field; pass --dataset ID")
    check_meta(meta, _load(dataset_id, args.root, True), where=str(args.meta))
    filled = ", ".join(f for f in FILLED_IN if f not in meta)
    print(f"{args.meta}: metadata fine for {dataset_id}" + (f" (filled in by the run: {filled})" if filled else ""))
    if is_practice(dataset_id):
        print(f"note: {practice_note(dataset_id)}")
    return 0


def _render_command(args: argparse.Namespace) -> int:
    for path in render_leaderboard(args.leaderboard):
        print(f"wrote {path}")
    return 0


def _site_command(args: argparse.Namespace) -> int:
    from .site import build_site  # jinja2 and the templates only for this command

    start = time.perf_counter()
    files = build_site(args.out, args.leaderboard)
    pages = sum(1 for name in files if name.endswith(".html"))
    figures = sum(1 for name in files if name.endswith(".svg"))
    print(
        f"wrote {args.out}/: {pages} pages, {figures} figures in {time.perf_counter() - start:.1f} s; "
        f"open {args.out / 'index.html'}"
    )
    return 0


def _verify_command(args: argparse.Namespace) -> int:
    report = verify(args.leaderboard, root=args.root, progress=True)
    if not report.ok:
        raise VerifyError(report.text())
    print(report.text())
    return 0


def _add_robustness_command(args: argparse.Namespace) -> int:
    from ..data import load_dataset
    from .entries import add_robustness
    from .meta import read_meta

    entry = Path(args.entry)
    meta = read_meta(entry / "meta.json")
    dataset = load_dataset(meta["dataset"])
    doc = add_robustness(entry, args.predictions, augmentation=args.augmentation, dataset=dataset)
    clean = doc["cells"]["clean"]["top1_macro_f1"]
    print(f"added the robustness track to {entry}: {len(doc['cells'])} cells, clean top-1 macro F1 {clean:.3f}")
    return 0


def _leaderboard_option(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--leaderboard",
        type=Path,
        default=DEFAULT_LEADERBOARD,
        metavar="DIR",
        help="leaderboard folder (default: leaderboards/)",
    )
    p.add_argument("--root", type=Path, default=None, help="KIT dataset folder (bimacs-v1 entries only)")


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Add ``submit`` and ``leaderboard`` to the main command line."""
    p = subparsers.add_parser(
        "submit",
        help="validate, re-score and add a submission to a leaderboard",
        description="Validate a submission (predictions of every labelled test frame of the 6 folds, metadata), "
        "score it with the official scorer and write <leaderboard>/<dataset-id>/<entry>/ (meta.json, "
        "predictions.npz, scores.json); nothing is written when a check fails.",
    )
    p.add_argument(
        "predictions",
        type=Path,
        nargs="+",
        metavar="PREDICTIONS",
        help="predictions .npz: compact (make_submission) or full scores (evaluate(...).save); several files are "
        "several training runs (seeds) of one method, scored as their mean",
    )
    p.add_argument("--meta", type=Path, required=True, metavar="META.json", help="the submission's metadata")
    p.add_argument("--entry", default=None, metavar="NAME", help="entry folder name (default: from the method name)")
    p.add_argument("--overwrite", action="store_true", help="replace an existing entry of the same name")
    p.add_argument(
        "--robustness",
        type=Path,
        default=None,
        metavar="PATH",
        help="the robustness track's predictions (.npz, or a folder of one per cell) to store with the entry",
    )
    p.add_argument(
        "--augmentation",
        default=None,
        help="with --robustness: what of the simulator's noise model the method trained with ('none' for none)",
    )
    _leaderboard_option(p)
    p.set_defaults(func=_submit_command)

    lb = subparsers.add_parser(
        "leaderboard", help="render or verify the leaderboards", description="Render or verify the leaderboards."
    )
    sub = lb.add_subparsers(dest="leaderboard_command", metavar="ACTION", required=True)
    r = sub.add_parser(
        "render", help="regenerate leaderboards/README.md, <dataset-id>/README.md and <dataset-id>/_figures/*.svg"
    )
    _leaderboard_option(r)
    r.set_defaults(func=_render_command)
    v = sub.add_parser(
        "verify", help="re-score every entry; fail if a stored score, a table or a figure differs or a file is missing"
    )
    _leaderboard_option(v)
    v.set_defaults(func=_verify_command)
    a = sub.add_parser(
        "add-robustness",
        help="add the robustness track's predictions (every cell) to an entry",
        description="Validate a robustness predictions file, or a 'bimanual-bench-baselines robustness' folder of "
        "one file per cell, against the entry's dataset (all 51 cells, the dataset's recordings and frames), score "
        "it and add robustness.npz and robustness.json to the entry; then re-render the tables and figure.",
    )
    a.add_argument("entry", type=Path, metavar="ENTRY", help="the entry folder, e.g. leaderboards/bimacs-sim-v2/x")
    a.add_argument("predictions", type=Path, metavar="PREDICTIONS", help="robustness .npz or a folder of them")
    a.add_argument(
        "--augmentation",
        required=True,
        help="what of the simulator's noise model the method trained with ('none': the dataset as it is)",
    )
    a.set_defaults(func=_add_robustness_command)
    rs = sub.add_parser(
        "rescore",
        help="re-score every entry from its predictions and rewrite the stored scores that differ (a scorer change)",
    )
    rs.add_argument("--dry-run", action="store_true", help="list what would move, write nothing")
    _leaderboard_option(rs)
    rs.set_defaults(func=_rescore_command)
    ls = sub.add_parser("list", help="every board and its entries, best first")
    _leaderboard_option(ls)
    ls.set_defaults(func=_list_command)
    sh = sub.add_parser("show", help="one entry: metadata, scores, each fold beside its validation score")
    sh.add_argument("entry", metavar="ENTRY", help="DATASET/ENTRY, e.g. bimacs-sim-v2/reference (or ENTRY alone)")
    _leaderboard_option(sh)
    sh.set_defaults(func=_show_command)
    cm = sub.add_parser(
        "check-meta",
        help="check a meta.json before the expensive run (fields the run fills in may be absent)",
    )
    cm.add_argument("meta", type=Path, metavar="META.json")
    cm.add_argument("--dataset", default=None, metavar="ID", help="dataset id (default: the file's 'dataset')")
    _leaderboard_option(cm)
    cm.set_defaults(func=_check_meta_command)

    s = sub.add_parser(
        "site",
        help="build the leaderboards as a static web site (opens from disk, offline)",
        description="Build the leaderboards as a static web site from the committed entries: an index of the "
        "datasets, per dataset the ranked table (sortable by every numeric column) and its figures, per entry a "
        "page with its Table I, per-fold scores, confusion matrix and metadata. DIR must be absent, empty or a "
        "site built before; it is replaced whole.",
    )
    s.add_argument("--out", type=Path, required=True, metavar="DIR", help="the site's folder, e.g. site/")
    s.add_argument(
        "--leaderboard",
        type=Path,
        default=DEFAULT_LEADERBOARD,
        metavar="DIR",
        help="leaderboard folder (default: leaderboards/)",
    )
    s.set_defaults(func=_site_command)
    return lb


__all__ = ["add_parser"]
