"""A whole KIT dataset folder → its recordings (the real dataset ``bimacs-v1``).

:func:`read_dataset` reads every recording found under a dataset root (in any of its stores, see
:func:`~bimanual_bench.kit.paths.list_recordings`), sorted by (subject, task id, take), with a progress bar over
recordings. A recording found in one store but lacking its ``3d_objects`` or ``spatial_relations`` folder is an
error naming it: a partly downloaded dataset is never silently read as a smaller one.
"""

from __future__ import annotations

import os
from pathlib import Path

from tqdm import tqdm

from ..errors import KitFormatError
from ..recording import Recording
from .paths import DERIVED_DIR, GROUND_TRUTH_DIR, RGBD_DIR, list_recordings
from .recording_io import read_recording


def read_dataset(root: str | os.PathLike, *, progress: bool = True, skip_bad_frames: bool = False) -> list[Recording]:
    """Read every recording under a KIT dataset root, in sorted key order.

    Parameters
    ----------
    root
        The dataset root holding ``bimacs_derived_data/`` (and usually ``bimacs_rgbd_data_ground_truth/`` and the
        ``metadata.csv`` files of ``bimacs_rgbd_data/``, which give each recording's frame rate).
    progress
        Show a progress bar over recordings.
    skip_bad_frames
        Passed to :func:`~bimanual_bench.kit.read_recording`: frames with missing or bad files become empty frames
        listed in ``Recording.skipped`` instead of stopping the read.

    Raises
    ------
    KitFormatError
        When ``root`` is not a folder or holds no recordings, or naming the file, frame and field of the first
        problem in a recording.
    """
    root = Path(root)
    if not root.is_dir():
        raise KitFormatError("dataset root is not a folder", file=str(root))
    keys = list_recordings(root)
    if not keys:
        raise KitFormatError(
            f"no recordings under this dataset root; expected <root>/{DERIVED_DIR}/subject_<s>/<task>/take_<k>/"
            f"3d_objects/ (with {GROUND_TRUTH_DIR}/ and {RGBD_DIR}/ beside it)",
            file=str(root),
        )
    recordings = []
    for key in tqdm(keys, desc=f"reading {root.name or root}", unit="rec", disable=not progress):
        recordings.append(read_recording(root, key, skip_bad_frames=skip_bad_frames))
    return recordings


__all__ = ["read_dataset"]
