"""``bimanual-bench download``: getting the real dataset's files.

::

    bimanual-bench download --root DIR [--modalities 3d_objects,spatial_relations,ground_truth] [--base-url URL]
                            [--sha256 ARCHIVE=HEX ...] [--keep-archives]

fetches, verifies and unpacks the archives (:mod:`bimanual_bench.kit.download`). Then ``bimanual-bench prepare
--root DIR`` (:mod:`bimanual_bench.prepare_cli`, above ``kit/``: it fills the dataset cache) parses the tree into
the cache that ``load_dataset("bimacs-v1", root=DIR)`` reads and prints the anomaly report.
"""

from __future__ import annotations

import argparse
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


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Add ``download`` to the main command line."""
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

    return d
