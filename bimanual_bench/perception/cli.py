"""``bimanual-bench extract`` and ``bimanual-bench show``: stages 2–3 from the command line.

``bimanual-bench extract RECORDING_DIR --out OUT [--cam-norm FILE] [--mode kit|corrected]`` runs stages 2–3 over
every frame of a recording (from its depth frames, ``2d_objects`` and ``hand_pose``; layout in
:mod:`~bimanual_bench.perception.inputs`) with a progress bar, and writes the result as a KIT recording under the
root ``OUT``: ``OUT/bimacs_derived_data/<key>/{3d_objects,spatial_relations}/frame_<n>.json``, plus the recording's
``metadata.csv`` and, when the input root has it, its ground truth, so that ``bimanual-bench kit inspect --root
OUT`` and :func:`bimanual_bench.kit.read_recording` read it back. Existing ``3d_objects`` / ``spatial_relations``
frames there (for instance the dataset's own, when ``OUT`` is the input root) are not overwritten unless
``--overwrite`` is given.

``bimanual-bench show RECORDING_DIR --frame N --out PNG`` draws frame ``N``: its 2D boxes, the projected 3D boxes and
the relation graph over the RGB frame (:mod:`~bimanual_bench.perception.show`). By default it runs stages 2–3 over
frames ``0..N`` (tracking and smoothing need the history); with ``--derived ROOT`` it draws the ``3d_objects`` /
``spatial_relations`` files of a KIT root instead (the output of ``extract``, or the dataset's released files).

``RECORDING_DIR`` is ``ROOT/bimacs_rgbd_data/<key>`` (or ``ROOT/bimacs_derived_data/<key>``); with ``--key KEY`` it
is the dataset root itself.
"""

from __future__ import annotations

import argparse
import time
from collections import deque
from pathlib import Path

import numpy as np

from ..errors import KitFormatError


def _out_guard(root: Path, key: str, overwrite: bool) -> None:
    from ..kit.paths import derived_dir, list_frames

    for modality in ("3d_objects", "spatial_relations"):
        folder = derived_dir(root, key, modality)
        if folder.is_dir() and list_frames(root, key, modality):
            if not overwrite:
                raise KitFormatError(
                    f"already holds {modality} frames; pass --overwrite to replace them, or choose another --out",
                    file=folder,
                )
            for n in list_frames(root, key, modality):
                (folder / f"frame_{n}.json").unlink()


def _workers(args: argparse.Namespace) -> int:
    from .pipeline import DEFAULT_WORKERS

    if args.workers is None:
        return DEFAULT_WORKERS
    if args.workers < 1:
        raise KitFormatError(f"--workers must be at least 1, got {args.workers}")
    return args.workers


def extract_command(args: argparse.Namespace) -> int:
    from ..kit.recording_io import write_recording
    from .inputs import open_recording
    from .pipeline import extract_recording

    args.workers = _workers(args)
    inputs = open_recording(args.recording, args.key, cam_norm=args.cam_norm)
    out = Path(args.out)
    _out_guard(out, inputs.key, args.overwrite)
    start = time.perf_counter()
    recording = extract_recording(inputs, mode=args.mode, progress=not args.quiet, workers=args.workers)
    seconds = time.perf_counter() - start
    write_recording(out, recording)
    frames = recording.num_frames
    per_frame = float(recording.counts.mean()) if frames else 0.0
    rate = frames / seconds if seconds > 0 else float("inf")
    print(
        f"{inputs.key}: {frames} frames, {per_frame:.2f} instances/frame, {len(recording.instance_names)} instances, "
        f"mode {args.mode}, {rate:.1f} frames/s -> {out / 'bimacs_derived_data' / inputs.key}"
    )
    return 0


def _drawing_from_files(inputs, derived: Path, n: int, detections):
    from ..kit.objects import read_objects_frame, read_relations_frame
    from .show import drawing_of

    objects = read_objects_frame(derived, inputs.key, n)
    relations = read_relations_frame(derived, inputs.key, n, len(objects))
    return drawing_of(objects.instance_names, objects, relations, detections)


def show_command(args: argparse.Namespace) -> int:
    import cv2

    from ..kit.paths import metadata_path
    from .inputs import open_recording
    from .pipeline import FrameExtractor, iter_frames
    from .show import drawing_from_result, render

    args.workers = _workers(args)
    inputs = open_recording(args.recording, args.key, cam_norm=args.cam_norm)
    n = args.frame
    if not 0 <= n < inputs.num_frames:
        raise KitFormatError(
            f"--frame {n} is out of range; the recording has frames 0..{inputs.num_frames - 1}",
            file=metadata_path(inputs.root, inputs.key, "depth"),
        )
    rgb = inputs.read_rgb(n)
    if args.derived is not None:
        extractor = FrameExtractor(inputs.camera, inputs.table, mode=args.mode)
        detections = extractor.observe(inputs.read_depth(n), inputs.objects_2d[n], inputs.hand_pose[n])
        drawing = _drawing_from_files(inputs, Path(args.derived), n, detections)
        source = f"files of {args.derived}"
    else:
        frames = iter_frames(inputs, mode=args.mode, stop=n + 1, progress=not args.quiet, workers=args.workers)
        last = deque(frames, maxlen=1)
        drawing = drawing_from_result(last[0])
        source = f"extracted, {args.mode} mode"
    image = render(rgb, drawing, inputs.camera, title=f"{inputs.key} frame {n} ({source})")
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(str(out), image):
        raise KitFormatError("could not write the picture (is the extension .png?)", file=out)
    print(f"{out}: frame {n}, {len(drawing.names)} instances, {int(np.count_nonzero(drawing.relations))} related pairs")
    return 0


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "recording",
        metavar="RECORDING_DIR",
        help="the recording, ROOT/bimacs_rgbd_data/<key> (or ROOT/bimacs_derived_data/<key>); with --key, ROOT",
    )
    p.add_argument("--key", default=None, help="recording key subject_<s>/<task>/take_<k> when RECORDING_DIR is ROOT")
    p.add_argument(
        "--cam-norm",
        default=None,
        metavar="FILE",
        help="cam-norm file (camera tilt, table offsets); default ROOT/bimacs_rgbd_data_cam_norm.json",
    )
    p.add_argument(
        "--mode",
        choices=("kit", "corrected"),
        default="kit",
        help="relation mode: kit reproduces the released files' quirks, corrected fixes them (default kit)",
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument(
        "--workers",
        type=int,
        default=None,
        help="threads for a frame's patches (default: 2 on a machine with 2 or more cores; same results)",
    )


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    """Add ``extract`` and ``show`` to the main command line."""
    p = subparsers.add_parser(
        "extract",
        help="run stages 2-3 (3D boxes, tracking, relations) over a recording's RGB-D frames",
        description="Run stages 2-3 over every frame of a recording (depth frames + 2d_objects + hand_pose) and "
        "write 3d_objects/spatial_relations frames under OUT/bimacs_derived_data/<key>/.",
    )
    _common(p)
    p.add_argument("--out", required=True, metavar="OUT", help="KIT root to write into (created if needed)")
    p.add_argument("--overwrite", action="store_true", help="replace existing 3d_objects/spatial_relations frames")
    p.set_defaults(func=extract_command)

    p = subparsers.add_parser(
        "show",
        help="draw one frame's 2D boxes, projected 3D boxes and relation graph over its RGB frame",
        description="Draw frame N of a recording: 2D boxes, projected 3D boxes and the relation graph (PNG).",
    )
    _common(p)
    p.add_argument("--frame", required=True, type=int, metavar="N", help="frame number")
    p.add_argument("--out", required=True, metavar="PNG", help="picture to write")
    p.add_argument(
        "--derived",
        default=None,
        metavar="ROOT",
        help="draw the 3d_objects/spatial_relations files of this KIT root instead of extracting",
    )
    p.set_defaults(func=show_command)
