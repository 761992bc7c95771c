"""``bimanual-bench kit ...``: commands on a KIT-format dataset folder.

``bimanual-bench kit inspect --root DIR [KEY ...]`` reads recordings (all of those with ``3d_objects`` under
``DIR`` when no key is given) and prints one table row per recording: frame rate, frames, mean instances per
frame, labelled frames per hand and skipped frames. Bad input stops it with a :class:`KitFormatError` naming the
file, frame and field, unless ``--skip-bad-frames`` is given (then bad frames are counted and summarised).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from ..errors import KitFormatError, UsageError
from ..recording import Recording
from .paths import DERIVED_DIR, list_recordings
from .recording_io import read_recording, summarize_skipped

INSPECT_HEADERS: tuple[str, ...] = (
    "key",
    "fps",
    "frames",
    "instances/frame",
    "labelled right",
    "labelled left",
    "skipped",
)


def inspect_row(recording: Recording) -> list:
    """One ``kit inspect`` table row for a recording (labelled counts are ``-`` without ground truth)."""
    counts = recording.counts
    mean = float(counts.mean()) if len(counts) else 0.0
    if recording.labels is None:
        right = left = "-"
    else:
        right, left = (int((recording.labels[h] >= 0).sum()) for h in range(2))
    return [
        recording.key,
        recording.fps,
        recording.num_frames,
        mean,
        right,
        left,
        len(recording.skipped),
    ]


def inspect(
    root: str | Path, keys: list[str] | None = None, *, fps: float | None = None, skip_bad_frames: bool = False
) -> str:
    """The text ``kit inspect`` prints: a table and, for recordings with skipped frames, a summary line each."""
    from tabulate import tabulate

    root = Path(root)
    if not root.is_dir():
        raise KitFormatError("dataset root is not a folder", file=str(root))
    if not keys:
        keys = list_recordings(root, modality="3d_objects")
        if not keys:
            raise KitFormatError(
                f"no recordings with 3d_objects under {root / DERIVED_DIR}; expected "
                "<root>/bimacs_derived_data/subject_<s>/<task>/take_<k>/3d_objects/",
                file=str(root),
            )
    rows = []
    notes = []
    for key in keys:
        recording = read_recording(root, key, fps=fps, skip_bad_frames=skip_bad_frames)
        rows.append(inspect_row(recording))
        if recording.skipped:
            notes.append(f"{key}: {summarize_skipped(recording.skipped)}")
    text = tabulate(rows, headers=INSPECT_HEADERS, tablefmt="simple", floatfmt=("", "g", "", ".2f", "", "", ""))
    return "\n".join([text, *notes])


FPS_RANGE = (1.0, 1000.0)
"""The frame rates ``--fps`` accepts (the KIT recordings run at 30 fps; nan, inf, 0 or 1e-300 make no time axis)."""


def _inspect_command(args: argparse.Namespace) -> int:
    lo, hi = FPS_RANGE
    if args.fps is not None and not lo <= args.fps <= hi:  # also false for nan
        raise UsageError(f"--fps must be a frame rate of {lo:g} to {hi:g} frames per second, got {args.fps:g}")
    print(inspect(args.root, args.keys, fps=args.fps, skip_bad_frames=args.skip_bad_frames))
    return 0


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Add ``kit`` (with its ``inspect`` sub-command) to the main command line."""
    kit = subparsers.add_parser(
        "kit",
        help="inspect KIT-format recordings",
        description="Commands on a KIT Bimanual Actions folder (bimacs_derived_data/, ground truth, metadata).",
    )

    def _help(_: argparse.Namespace) -> int:
        kit.print_help()
        return 2

    kit.set_defaults(func=_help)
    sub = kit.add_subparsers(dest="kit_command", metavar="KIT_COMMAND")
    p = sub.add_parser(
        "inspect",
        help="read recordings and print a summary table",
        description="Read recordings and print key, fps, frames, mean instances per frame, labelled frames per "
        "hand and skipped frames.",
    )
    p.add_argument("--root", required=True, type=Path, help="dataset root (holds bimacs_derived_data/)")
    p.add_argument("keys", nargs="*", metavar="KEY", help="recording keys subject_<s>/<task>/take_<k> (default: all)")
    p.add_argument(
        "--skip-bad-frames",
        action="store_true",
        help="turn frames with missing or bad files into empty frames and count them, instead of stopping",
    )
    p.add_argument("--fps", type=float, default=None, help="frame rate of recordings that have no metadata.csv")
    p.set_defaults(func=_inspect_command)
    return p
