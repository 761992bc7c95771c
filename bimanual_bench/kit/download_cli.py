"""``bimanual-bench download`` and ``bimanual-bench prepare``: getting the real dataset ready.

::

    bimanual-bench download --root DIR [--modalities 3d_objects,spatial_relations,ground_truth] [--base-url URL]
                            [--sha256 ARCHIVE=HEX ...] [--keep-archives]
    bimanual-bench prepare --root DIR [--fixed-labels] [--force] [--json FILE]

``download`` fetches, verifies and unpacks the archives (:mod:`bimanual_bench.kit.download`); ``prepare`` parses the
tree into the cache that ``load_dataset("bimacs-v1", root=DIR)`` reads and prints the anomaly report
(:mod:`bimanual_bench.kit.prepare`). Then::

    bimanual-bench-baselines reproduce --dataset bimacs-v1 --root DIR --preset paper
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from .download import DEFAULT_BASE_URL, DEFAULT_PARTS, PARTS, DownloadError, download


def _parse_pins(items: list[str] | None) -> dict[str, str]:
    pins = {}
    for item in items or []:
        name, sep, value = item.partition("=")
        value = value.strip().lower()
        if not sep or not name or len(value) != 64 or any(c not in "0123456789abcdef" for c in value):
            raise DownloadError(f"--sha256 {item!r}: expected ARCHIVE=HEX with a 64-digit hex SHA-256")
        pins[name.strip()] = value
    return pins


def _download_command(args: argparse.Namespace) -> int:
    report = download(
        args.root,
        args.modalities,
        base_url=args.base_url,
        sha256=_parse_pins(args.sha256),
        retries=args.retries,
        progress=not args.quiet,
        keep_archives=args.keep_archives,
    )
    print(report.summary())
    if report.downloaded:
        print(f"next: bimanual-bench prepare --root {args.root}")
    return 0


def _prepare_command(args: argparse.Namespace) -> int:
    from .prepare import prepare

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
    """Add ``download`` and ``prepare`` to the main command line."""
    d = subparsers.add_parser(
        "download",
        help="download, verify and unpack the KIT Bimanual Actions archives",
        description="Fetch the dataset's archives (resuming interrupted transfers), verify their SHA-256 "
        "(pinned with --sha256, else recorded in bimacs_download.json), and unpack them into one KIT tree. "
        "A second run downloads nothing.",
    )
    d.add_argument("--root", required=True, type=Path, help="dataset root to create or complete")
    d.add_argument(
        "--modalities",
        default=",".join(DEFAULT_PARTS),
        help=f"comma-separated parts among {','.join(PARTS)} (default: %(default)s)",
    )
    d.add_argument("--base-url", default=DEFAULT_BASE_URL, help="where the archives are (default: %(default)s)")
    d.add_argument(
        "--sha256",
        action="append",
        metavar="ARCHIVE=HEX",
        help="pinned SHA-256 of an archive (its file name or part name), as listed on the site; repeatable",
    )
    d.add_argument("--retries", type=int, default=3, help="resume a cut transfer this many times (default: 3)")
    d.add_argument("--keep-archives", action="store_true", help="keep the zip files after unpacking")
    d.add_argument("--quiet", action="store_true", help="no progress bars")
    d.set_defaults(func=_download_command)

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
        help="apply the known label fixes: the dataset id bimacs-v1-fixed-labels (default: bimacs-v1, the paper's "
        "protocol, null frames skipped)",
    )
    p.add_argument("--force", action="store_true", help="rebuild the cache even when it is up to date")
    p.add_argument("--json", default=None, metavar="FILE", help="also write the report as JSON ('-' for stdout)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_prepare_command)
    return p
