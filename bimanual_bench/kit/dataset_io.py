"""A whole KIT dataset folder → its recordings (the real dataset ``bimacs-v1``).

:func:`read_dataset` is the one reader of a tree: it reads every recording found under a dataset root (in any of
its stores, see :func:`~bimanual_bench.kit.paths.list_recordings`), sorted by (subject, task id, take), with a
progress bar. ``strict=True`` (default): a recording found in one store but lacking its ``3d_objects`` or
``spatial_relations`` folder is an error naming it, so a partly downloaded dataset is never silently read as a
smaller one. ``strict=False`` reads a partial or defective tree (:mod:`bimanual_bench.kit.prepare`'s two passes,
one recording at a time): incomplete or inconsistent recordings are left out and listed (with every other anomaly)
in the ``report`` it fills, bad frames are read as empty frames, and frame rates without ``metadata.csv`` are
inferred. ``fixed_labels=True`` applies :data:`~bimanual_bench.kit.labels.KNOWN_LABEL_FIXES` in either mode.
"""

from __future__ import annotations

import os
from pathlib import Path

from tqdm import tqdm

from ..errors import KitFormatError
from ..recording import Recording
from .paths import DERIVED_DIR, GROUND_TRUTH_DIR, RGBD_DIR, list_recordings
from .prepare import PrepareReport, fix_labels, read_usable
from .recording_io import read_recording


def read_dataset(
    root: str | os.PathLike,
    *,
    strict: bool = True,
    progress: bool = True,
    skip_bad_frames: bool = False,
    fixed_labels: bool = False,
    report: PrepareReport | None = None,
) -> list[Recording]:
    """Read every recording under a KIT dataset root, in sorted key order.

    Parameters
    ----------
    root
        The dataset root holding ``bimacs_derived_data/`` (and usually ``bimacs_rgbd_data_ground_truth/`` and the
        ``metadata.csv`` files of ``bimacs_rgbd_data/``, which give each recording's frame rate).
    strict
        ``False`` reads a partial or defective tree (see the module docstring); ``skip_bad_frames`` is then implied.
    progress
        Show a progress bar.
    skip_bad_frames
        Passed to :func:`~bimanual_bench.kit.read_recording`: frames with missing or bad files become empty frames
        listed in ``Recording.skipped`` instead of stopping the read.
    fixed_labels
        Apply the known label fixes (the ``bimacs-v1-fixed-labels`` dataset id).
    report
        With ``strict=False``: a :class:`~bimanual_bench.kit.prepare.PrepareReport` to fill with the findings.

    Raises
    ------
    KitFormatError
        When ``root`` is not a folder or holds no recordings (or, with ``strict=False``, none that is usable), or
        (strict) naming the file, frame and field of the first problem in a recording.
    """
    if strict and report is not None:
        raise ValueError("read_dataset: a report is filled only with strict=False")
    root = Path(root)
    if not root.is_dir():
        raise KitFormatError("dataset root is not a folder", file=str(root))
    keys = list_recordings(root)
    if not keys:
        raise KitFormatError(
            f"no recordings under this dataset root; expected <root>/{DERIVED_DIR}/subject_<s>/<task>/take_<k>/"
            f"3d_objects/ (with {GROUND_TRUTH_DIR}/ and {RGBD_DIR}/ beside it); see 'bimanual-bench download'",
            file=str(root),
        )
    if not strict:
        return read_usable(root, keys, fixed_labels=fixed_labels, progress=progress, report=report)
    recordings = []
    for key in tqdm(keys, desc=f"reading {root.name or root}", unit="rec", disable=not progress):
        recording = read_recording(root, key, skip_bad_frames=skip_bad_frames)
        if fixed_labels:
            recording, _ = fix_labels(recording)
        recordings.append(recording)
    return recordings


__all__ = ["read_dataset"]
