"""Writing simulated recordings as a KIT Bimanual Actions folder, through the project's own KIT writer.

The tree is what a user who downloaded the real dataset would have (the parts the benchmark reads)::

    <out>/bimacs_derived_data/<key>/3d_objects/frame_<n>.json
    <out>/bimacs_derived_data/<key>/spatial_relations/frame_<n>.json
    <out>/bimacs_rgbd_data_ground_truth/<subject>/<task>/take_<k>.json
    <out>/bimacs_rgbd_data/<key>/{rgb,depth}/metadata.csv
    <out>/bimacs_rgbd_data_cam_norm.json

so reading it back with :func:`bimanual_bench.kit.read_recording` gives exactly the in-memory recordings.

:func:`generate_kit_tree` never leaves a half-written output: it writes into a hidden sibling folder and renames it
into place only once everything is written (:func:`bimanual_bench.atomic.install_folder`, the package's one folder
swap: the renames are fsync-ed, a replaced tree is put back if the new one cannot be renamed); on any failure (or
Ctrl-C) the partial folder is removed.
"""

from __future__ import annotations

import os
import shutil
from collections.abc import Iterable, Sequence
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

from ..atomic import install_folder, new_temp_folder
from ..errors import BimanualBenchError
from ..kit.metadata import write_cam_norm
from ..kit.paths import cam_norm_path
from ..kit.recording_io import write_recording
from ..recording import Recording
from ..registry import DEFAULT_DATASET, get_sim_spec
from .datasets import check_keys
from .generate import cam_norm, iter_dataset, simulate


class OutputFolderError(BimanualBenchError):
    """The output folder cannot be used: it exists and is not empty (without ``force``), or it is not writable."""


def write_kit_tree(out: str | os.PathLike, recordings: Iterable[Recording], *, seed: int | None = None) -> int:
    """Write recordings (any iterable; consumed one at a time) under ``out`` in the KIT layout.

    With ``seed`` the cam-norm file of that seed's camera setups is written too. Returns the number of recordings.
    """
    root = Path(out)
    root.mkdir(parents=True, exist_ok=True)
    n = 0
    for rec in recordings:
        write_recording(root, rec)
        n += 1
    if seed is not None:
        write_cam_norm(cam_norm_path(root), cam_norm(seed))
    return n


def _check_output(out: Path, force: bool) -> None:
    if out.exists() and not out.is_dir():
        raise OutputFolderError(f"output {out} exists and is not a folder")
    if out.is_dir() and any(out.iterdir()) and not force:
        raise OutputFolderError(
            f"output folder {out} exists and is not empty; choose another folder or pass --force to replace it"
        )


def _make_parent(parent: Path) -> list[Path]:
    """Create ``parent`` and its missing ancestors; returns the folders created (deepest last)."""
    missing = []
    p = parent
    while not p.exists():
        missing.append(p)
        p = p.parent
    if p.exists() and not p.is_dir():
        raise OutputFolderError(f"cannot write under {parent}: {p} is not a folder")
    created = []
    try:
        for q in reversed(missing):
            q.mkdir()
            created.append(q)
    except OSError as exc:
        for q in reversed(created):
            q.rmdir()
        raise OutputFolderError(f"cannot create output folder {parent}: {exc.strerror or exc}") from None
    return created


def _write_one(job: tuple[str, int, str, str]) -> str:
    key, seed, noise, root = job
    write_recording(root, simulate(key, seed=seed, noise=noise))
    return key


def _write_parallel(
    root: Path, dataset_id: str, seed: int, processes: int, progress: bool, keys: Sequence[str]
) -> None:
    """Generate and write each recording in a worker process (JSON encoding is most of the time)."""
    from tqdm import tqdm

    ds = get_sim_spec(dataset_id).sim
    jobs = [(k, seed, ds.noise, str(root)) for k in keys]
    with ProcessPoolExecutor(max_workers=processes) as pool:
        for _ in tqdm(
            pool.map(_write_one, jobs), total=len(jobs), desc=f"writing {dataset_id}", unit="rec", disable=not progress
        ):
            pass
    write_cam_norm(cam_norm_path(root), cam_norm(seed))


def default_processes() -> int:
    """The processes ``generate_kit_tree`` uses by default: one per CPU core."""
    return max(1, os.cpu_count() or 1)


def generate_kit_tree(
    out: str | os.PathLike,
    dataset_id: str = DEFAULT_DATASET,
    *,
    seed: int | None = None,
    force: bool = False,
    progress: bool = False,
    processes: int | None = None,
    keys: Sequence[str] | None = None,
) -> Path:
    """Simulate a dataset and write its KIT tree at ``out``, atomically (see the module docstring).

    Raises :class:`~bimanual_bench.registry.DatasetError` for an unknown id and :class:`OutputFolderError` when ``out``
    exists and is not empty (unless ``force``: it is then replaced once the new tree is complete) or cannot be
    written; in every error case nothing is left behind. ``processes`` (default: one per core) generate and write
    recordings in parallel; the files are the same whatever the number. ``keys`` restricts the tree to some of
    the dataset's recordings (a quick look; each is bit-identical to its copy in the full tree).
    """
    ds = get_sim_spec(dataset_id).sim
    seed = ds.seed if seed is None else int(seed)
    processes = default_processes() if processes is None else int(processes)
    keys = ds.keys if keys is None else tuple(keys)
    check_keys(dataset_id, keys)
    out = Path(out).absolute()
    _check_output(out, force)
    created = _make_parent(out.parent)
    tmp = None
    try:
        try:
            tmp = new_temp_folder(out.parent, out.name)
        except OSError as exc:
            raise OutputFolderError(f"cannot write to {out.parent}: {exc.strerror or exc}") from None
        try:
            if processes > 1:
                _write_parallel(tmp, dataset_id, seed, processes, progress, keys)
            else:
                write_kit_tree(tmp, iter_dataset(dataset_id, seed=seed, keys=keys, progress=progress), seed=seed)
            install_folder(tmp, out, overwrite=True)  # _check_output refused a folder that may not be replaced
        except OSError as exc:
            raise OutputFolderError(f"cannot write to {out}: {exc.strerror or exc}") from None
    except BaseException:
        if tmp is not None:
            shutil.rmtree(tmp, ignore_errors=True)
        for q in reversed(created):
            try:
                q.rmdir()
            except OSError:
                pass
        raise
    return out
