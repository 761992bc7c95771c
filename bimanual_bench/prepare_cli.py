"""``bimanual-bench prepare``: a KIT tree into the dataset cache, with its anomaly report.

::

    bimanual-bench prepare --root DIR [--fixed-labels] [--force] [--json FILE]

parses the tree (after ``bimanual-bench download``) into the cache that ``load_dataset("bimacs-v1", root=DIR)``
reads (:func:`bimanual_bench.data.prepare`) and prints the anomaly report (:mod:`bimanual_bench.kit.prepare`). It
lives above ``kit/`` because it fills the dataset layer's cache. Then::

    bimanual-bench-baselines reproduce --dataset bimacs-v1 --root DIR --preset paper
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from .data import prepare
from .registry import FIXED_LABELS_DATASET, REAL_DATASET


def _prepare_command(args: argparse.Namespace) -> int:
    report, dataset = prepare(args.root, fixed_labels=args.fixed_labels, progress=not args.quiet, force=args.force)
    print(report.text())
    print(
        f"\ncache: {dataset.source}\n{dataset.id}: {len(dataset)} recordings, content hash {dataset.content_hash[:12]}"
    )
    print(
        f"next: bimanual-bench-baselines reproduce --dataset {dataset.id} --root {args.root} --preset paper",
    )
    if args.json:
        text = json.dumps(report.to_dict(), indent=2)
        if str(args.json) == "-":
            sys.stdout.write(text + "\n")
        else:
            Path(args.json).write_text(text + "\n", encoding="utf-8")
    return 0


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Add ``prepare`` to the main command line."""
    p = subparsers.add_parser(
        "prepare",
        help="parse a KIT tree into the cache and report its anomalies",
        description="Parse the whole tree (recording by recording) into the cache load_dataset reads, and print "
        "what is missing and every anomaly (missing or duplicate hands, non-finite boxes, frame-count mismatches, null "
        "labels, 15 fps recordings).",
    )
    p.add_argument("--root", required=True, type=Path, help="dataset root (holds bimacs_derived_data/)")
    p.add_argument(
        "--fixed-labels",
        action="store_true",
        help=f"apply the known label fixes: the dataset id {FIXED_LABELS_DATASET} (default: {REAL_DATASET}, the "
        "paper's protocol, null frames skipped)",
    )
    p.add_argument("--force", action="store_true", help="rebuild the cache even when it is up to date")
    p.add_argument("--json", default=None, metavar="FILE", help="also write the report as JSON ('-' for stdout)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_prepare_command)
    return p
