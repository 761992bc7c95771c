"""Where the scene graphs' optional context nodes get their boxes: the table and the subject's head.

Both are static per recording and are computed lazily from what identifies a recording (its key and its dataset's
spec: the simulator's seed, or for real data the KIT folder the dataset was read from), never stored in the
recordings: the cached datasets and their content hashes stay what they are whether the options are used or not.

- Simulated datasets: the simulator knows both (:func:`bimanual_bench.sim.static_boxes.context_boxes`, from the key and
  the dataset's seed): the world's table slab (what the objects stand on) and the rendered head.
- Real data (a KIT folder): the table is the cam-norm crop box (:func:`table_from_cam_norm`, centred at the
  ``(offset_rl, offset_h, offset_d)`` offsets with the pipeline's half-extents (350, 20, 350) mm); the head is
  estimated from the ``body_pose`` face keypoints and the depth frames
  (:func:`bimanual_bench.perception.head.estimate_recording_head`), so it needs the RGB-D store.

:func:`context_provider` gives the ``recording -> {name: box}`` function :class:`bimanual_bench.graphs.SceneGraphs`
takes; :meth:`bimanual_bench.data.Dataset.context_scene_graphs` uses it.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path

import numpy as np

from .errors import BimanualBenchError
from .graphs import check_context
from .kit.metadata import cam_norm_for, read_cam_norm, read_metadata
from .kit.paths import cam_norm_path, metadata_path
from .perception.cloud import TableCrop
from .perception.head import estimate_recording_head
from .perception.inputs import camera_for_size
from .recording import Recording
from .registry import KIT, SIM, SPECS, DatasetSpec


class ContextError(BimanualBenchError, ValueError):
    """Context boxes that cannot be had: an unknown dataset, or a real dataset without its KIT folder."""


def table_from_cam_norm(entry: Mapping) -> np.ndarray:
    """The table box ``(x0, x1, y0, y1, z0, z1)`` (mm) of a cam-norm entry: the stage-2 table crop box."""
    crop = TableCrop.from_cam_norm(entry)
    lo, hi = crop.lower, crop.upper
    return np.array([lo[0], hi[0], lo[1], hi[1], lo[2], hi[2]])


def _sim_spec(dataset_id: str) -> DatasetSpec:
    spec = SPECS.get(dataset_id)
    if spec is None or spec.kind != SIM:
        sims = [i for i, s in SPECS.items() if s.kind == SIM]
        raise ContextError(f"{dataset_id!r} is not a simulated dataset id; expected one of {sims}")
    return spec


def sim_context_boxes(dataset_id: str, key: str, context: Sequence[str]) -> dict[str, np.ndarray]:
    """The context boxes of a simulated recording (its dataset's default seed)."""
    from .sim.static_boxes import context_boxes  # here: the simulator (and scipy) loads only when boxes are asked for

    boxes = context_boxes(key, seed=_sim_spec(dataset_id).sim.seed)
    return {name: boxes[name] for name in check_context(context)}


def kit_context_boxes(
    root: str | os.PathLike, key: str, context: Sequence[str], *, cam_norm: Mapping | None = None
) -> dict[str, np.ndarray]:
    """The context boxes of a recording of a KIT folder: the table from cam-norm, the head from pose and depth.

    ``cam_norm`` is the already-read cam-norm object (default: ``ROOT``'s file). Only the boxes named in ``context``
    are computed (the head reads a few body-pose and depth frames).
    """
    root = Path(root)
    names = check_context(context)
    cam = cam_norm if cam_norm is not None else read_cam_norm(cam_norm_path(root))
    entry = cam_norm_for(cam, key)
    out: dict[str, np.ndarray] = {}
    if "table" in names:
        out["table"] = table_from_cam_norm(entry)
    if "head" in names:
        meta = read_metadata(metadata_path(root, key, "depth"))
        camera = camera_for_size(entry["angle"], meta.get("frameWidth", 640), meta.get("frameHeight", 480))
        out["head"] = estimate_recording_head(root, key, camera, metadata=meta)
    return out


def context_provider(
    dataset, context: Sequence[str], *, root: str | os.PathLike | None = None
) -> Callable[[Recording], dict[str, np.ndarray]]:
    """``recording -> {name: box}`` for the recordings of ``dataset`` (a :class:`~bimanual_bench.data.Dataset`).

    What is known comes from the dataset's spec (:mod:`bimanual_bench.registry`): a simulated id needs nothing
    else; a KIT id reads its KIT folder, the dataset's own ``root`` (``root=`` overrides it, e.g. for a dataset
    built by hand). Other datasets (hand-built ones of no registered id) have no known context: build
    ``SceneGraphs(..., context_boxes=...)`` with your own boxes.
    """
    names = check_context(context)
    spec = getattr(dataset, "spec", None)
    if spec is not None and spec.kind == SIM:
        return lambda rec: sim_context_boxes(spec.id, rec.key, names)
    if spec is not None and spec.kind == KIT:
        root = root if root is not None else getattr(dataset, "root", None)
        if root is None:
            raise ContextError(
                f"{dataset.id}: context nodes {list(names)} are read from the KIT folder: pass root=<folder> "
                "(the table from its cam-norm file, the head from body_pose and depth)"
            )
        cam = read_cam_norm(cam_norm_path(root))
        return lambda rec: kit_context_boxes(root, rec.key, names, cam_norm=cam)
    sims = [i for i, s in SPECS.items() if s.kind == SIM]
    kits = [i for i, s in SPECS.items() if s.kind == KIT]
    raise ContextError(
        f"{dataset.id}: no context boxes are known for this dataset (only for {sims} and, with their "
        f"KIT folder, {kits}); pass SceneGraphs(..., context_boxes=...) instead"
    )
