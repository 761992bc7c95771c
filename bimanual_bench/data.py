"""Datasets by versioned id (:mod:`bimanual_bench.registry`): the simulated ones (the default, generated on first use)
and the real KIT one.

``load_dataset(name)`` returns a :class:`Dataset`: its recordings as arrays, their fps, frame counts and labels,
its fixed folds, and a content hash that identifies exactly what a score was computed on; it carries its
:class:`~bimanual_bench.registry.DatasetSpec` and, for the KIT ids, the ``root`` it was read from, so nothing
downstream needs the root again. Arrays are cached (see :mod:`bimanual_bench.cache`); a stale, corrupted or
foreign cache file is rebuilt, never used. :func:`prepare` is ``bimanual-bench prepare``: a KIT root into the
cache, with its anomaly report.
"""

from __future__ import annotations

import hashlib
import os
import warnings
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path

import numpy as np

from . import cache, kit
from .context_boxes import context_provider
from .graphs import SceneGraphs, check_context
from .kit.prepare import PREPARE_VERSION, PrepareReport, tree_fingerprint
from .recording import Recording
from .registry import (
    DATASETS,
    DEFAULT_DATASET,
    FIXED_LABELS_DATASET,
    KIT,
    REAL_DATASET,
    REAL_DATASETS,
    SIM_DATASETS,
    SPECS,
    DatasetError,
    DatasetSpec,
    check_severity,
    get_corruption,
    get_spec,
    real_dataset_id,
)
from .splits import Fold, make_fold


@dataclass(frozen=True, eq=False)
class Dataset:
    """A versioned dataset: recordings in a fixed order, with their folds and a content hash."""

    id: str
    recordings: tuple[Recording, ...]
    content_hash: str
    source: str = ""
    spec: DatasetSpec | None = None
    """The registered spec of ``id`` (filled from the registry when not given; None for an unregistered id)."""
    root: Path | None = None
    """The KIT folder the recordings were read from (the KIT ids), else None."""
    corruption: tuple[str, int] | None = None
    """``(corruption, severity)`` of a robustness-track version of a simulated id (:func:`load_dataset`), else None:
    its labels and keys are the id's own, its perception (and :attr:`content_hash`) differ."""
    _index: dict = field(default_factory=dict, repr=False)
    _keys: tuple = field(default=(), repr=False, compare=False)

    def __post_init__(self) -> None:
        if self.spec is None:
            object.__setattr__(self, "spec", SPECS.get(self.id))
        elif self.spec.id != self.id:
            raise DatasetError(f"dataset {self.id!r} given the spec of {self.spec.id!r}")
        if self.root is not None:
            object.__setattr__(self, "root", Path(self.root))
        self._index.update({r.key: i for i, r in enumerate(self.recordings)})
        object.__setattr__(self, "_keys", tuple(r.key for r in self.recordings))  # read in every scoring loop

    def __len__(self) -> int:
        return len(self.recordings)

    def __iter__(self) -> Iterator[Recording]:
        return iter(self.recordings)

    def __contains__(self, key: object) -> bool:
        return key in self._index

    def __getitem__(self, key: str) -> Recording:
        return self.recordings[self.index(key)]

    def index(self, key: str) -> int:
        """Position of a recording key in the dataset's order."""
        try:
            return self._index[key]
        except KeyError:
            raise DatasetError(f"{self.id}: no recording {key!r}") from None

    @property
    def keys(self) -> tuple[str, ...]:
        return self._keys

    @property
    def fps(self) -> np.ndarray:
        return np.array([r.fps for r in self.recordings])

    @property
    def num_frames(self) -> np.ndarray:
        return np.array([r.num_frames for r in self.recordings], dtype=np.int64)

    def labels(self, key: str) -> np.ndarray:
        """Labels ``[2, T]`` (right, left; −1 = unlabelled) of one recording."""
        rec = self[key]
        if rec.labels is None:
            raise DatasetError(f"{self.id}: recording {key} has no ground-truth labels")
        return rec.labels

    def fold(self, fold: int) -> Fold:
        """The fixed leave-one-subject-out split ``fold`` (1..6) of this dataset's recordings."""
        return make_fold(self.keys, fold)

    @cached_property
    def scene_graphs(self) -> SceneGraphs:
        """Scene-graph tables of every recording, in dataset order (recording ``i`` is ``SceneGraphs`` number i)."""
        return SceneGraphs(self.recordings)

    def context_scene_graphs(self, context: Sequence[str] = (), *, root: str | Path | None = None) -> SceneGraphs:
        """:attr:`scene_graphs` with the context nodes ``context`` (``"table"``, ``"head"``) added to every frame.

        The boxes are computed on first use (:func:`bimanual_bench.context_boxes.context_provider`; the real ids
        read their KIT folder, :attr:`root`, which ``root=`` overrides for a dataset built by hand) and the tables
        are kept per ``(context, root)``; the recordings, the cache and :attr:`content_hash` are untouched. No
        context gives :attr:`scene_graphs` itself.
        """
        names = check_context(context)
        if not names:
            return self.scene_graphs
        root = self.root if root is None else root
        memo = self.__dict__.setdefault("_context_graphs", {})
        key = (names, None if root is None else str(Path(root).resolve()))
        if root is None:  # graphs built earlier with a root serve later calls without one (trainers pass none)
            key = next((k for k in memo if k[0] == names), key)
        if key not in memo:
            memo[key] = SceneGraphs(
                self.recordings, context=names, context_boxes=context_provider(self, names, root=root)
            )
        return memo[key]


def _cache_path(name: str, root: Path | None) -> Path:
    if root is None:
        return cache.cache_dir() / f"{name}.npz"
    tag = hashlib.sha256(str(Path(root).resolve()).encode()).hexdigest()[:12]
    return cache.cache_dir() / f"{name}-{tag}.npz"


def _real_expected(spec: DatasetSpec, root: Path) -> dict:
    return {
        "dataset": spec.id,
        "root": str(Path(root).resolve()),
        "reader": PREPARE_VERSION,
        "label_fixes": kit.LABEL_FIXES_VERSION if spec.label_fixes else None,
        "fingerprint": tree_fingerprint(root),
    }


def _build_real(spec: DatasetSpec, root: Path, progress: bool, expect: dict):
    report = PrepareReport(dataset=spec.id)
    recordings = kit.read_dataset(root, strict=False, progress=progress, fixed_labels=spec.label_fixes, report=report)
    report.dataset = spec.id
    return recordings, {**expect, "report": report.to_dict()}, report


# The simulator is imported where it is used: it loads scipy (about 1.5 s), which ``import bimanual_bench`` and the
# KIT ids do not need.


def _build(name: str, progress: bool) -> tuple[list[Recording], dict]:
    from . import sim

    recordings = sim.generate_dataset(name, progress=progress)
    return recordings, {"dataset": name, "generator": sim.GENERATOR_VERSION}


def _expected(name: str) -> dict:
    from . import sim

    return {"dataset": name, "generator": sim.GENERATOR_VERSION}


def _check_root(spec: DatasetSpec, root: str | os.PathLike | None) -> Path | None:
    if spec.needs_root:
        if root is None:
            raise DatasetError(
                f"{spec.id} is read from a KIT folder: pass root=<folder> (see 'bimanual-bench download')"
            )
        root = Path(root)
        if not root.is_dir():
            raise DatasetError(f"{spec.id}: root {root} is not a folder")
        return root
    if root is not None:
        raise DatasetError(f"{spec.id} is simulated and takes no root (got {root})")
    return None


def prepare_dataset(name: str, root: str | os.PathLike, *, progress: bool = True, force: bool = False):
    """A real dataset id from a KIT root: ``(dataset, report)``, from the cache when it is up to date.

    The cache of a root is keyed by the id and the root's path, and holds the tree's fingerprint
    (:func:`bimanual_bench.kit.prepare.tree_fingerprint`): a tree whose files changed is read again. The
    :class:`~bimanual_bench.kit.prepare.PrepareReport` is stored in the cache, so a cache hit returns it too.
    ``force`` rebuilds in any case.
    """
    spec = SPECS.get(name)
    if spec is None or spec.kind != KIT:
        raise DatasetError(f"{name!r} is not a real dataset id; expected one of {list(REAL_DATASETS)}")
    root = _check_root(spec, root)
    path = _cache_path(name, root)
    cache.check_location(path)
    expect = _real_expected(spec, root)
    if path.exists() and not force:
        try:
            recordings, digest, extra = cache.read(path, expect=expect)
            report = PrepareReport.from_dict(extra.get("report", {}))
            return Dataset(name, tuple(recordings), digest, source=str(path), spec=spec, root=root), report
        except cache.CacheError as exc:
            changed = isinstance(exc, cache.CacheMismatchError) and exc.field == "fingerprint"
            why = f"the KIT tree under {root} changed since it was prepared" if changed else exc
            warnings.warn(f"rebuilding the cache: {why}", stacklevel=3)
    recordings, extra, report = _build_real(spec, root, progress, expect)
    digest = cache.write(path, recordings, extra=extra)
    return Dataset(name, tuple(recordings), digest, source=str(path), spec=spec, root=root), report


def prepare(
    root: str | os.PathLike, *, fixed_labels: bool = False, progress: bool = True, force: bool = False
) -> tuple[PrepareReport, Dataset]:
    """``bimanual-bench prepare``: build (or find up to date) the cache of a KIT root; returns (report, dataset).

    The dataset id is the real one as published or, with ``fixed_labels``, the one with the known label fixes
    (:func:`bimanual_bench.registry.real_dataset_id`); the cache is the one :func:`load_dataset` reads. An
    up-to-date cache (same tree fingerprint) is not rebuilt unless ``force``; its stored report is returned.
    """
    dataset, report = prepare_dataset(real_dataset_id(fixed_labels=fixed_labels), root, progress=progress, force=force)
    return report, dataset


_CORRUPTED: dict[tuple[str, str, int], Dataset] = {}
"""The last corrupted dataset generated in this process (one: each holds about 0.5 GB)."""


def load_corrupted(
    name: str, corruption: str, severity: int, *, progress: bool = True, processes: int | None = None
) -> Dataset:
    """The version of simulated id ``name`` with ``corruption`` at ``severity`` (the robustness track,
    :data:`bimanual_bench.registry.CORRUPTIONS`), generated on demand and kept in memory until the next one.

    Deterministic: the same content hash every time, its own for each (corruption, severity). ``processes``
    generates in a process pool (default: up to 4, the machine's cores); the output is the same either way. Serial
    generation (``processes=1``) keeps each recording's noise-free stages (script, scene, motion: the same in every
    cell) in this process's memo for the next cell (:func:`bimanual_bench.sim.generate.staged`; about 70 MB for
    ``bimacs-sim-v2``, at most 256 MiB).
    """
    spec = get_spec(name)
    if not spec.corruptions:
        have = [i for i, s in SPECS.items() if s.corruptions]
        raise DatasetError(f"{name} has no corrupted versions (the robustness track's datasets: {have})")
    cspec = get_corruption(corruption)
    severity = check_severity(severity)
    key = (name, cspec.name, severity)
    if key in _CORRUPTED:
        return _CORRUPTED[key]
    from . import sim
    from .scoring.robustness import cell_name
    from .sim.corruptions import corrupt
    from .sim.noise import NOISE_PRESETS

    _CORRUPTED.clear()
    cell = cell_name(cspec.name, severity)
    params = corrupt(NOISE_PRESETS[spec.sim.noise], cspec, severity)
    if processes is None:
        processes = max(1, min(4, os.cpu_count() or 1))
    recordings = sim.generate_dataset(
        name, noise=params, progress=progress, processes=processes, desc=f"simulating {name} {cell}", reuse_stages=True
    )
    digest = cache.content_hash(*cache.pack(recordings))
    out = Dataset(name, tuple(recordings), digest, source=f"generated: {name} {cell}", spec=spec, corruption=key[1:])
    _CORRUPTED[key] = out
    return out


def resolve_dataset(
    dataset: str | Dataset,
    *,
    root: str | Path | None = None,
    corruption: str | None = None,
    severity: int | None = None,
    progress: bool = True,
) -> Dataset:
    """``dataset`` (an id or a loaded :class:`Dataset`) as a :class:`Dataset`, in its version with ``corruption``
    at ``severity`` if given: what the environment and :func:`bimanual_bench.evaluate` accept."""
    if not isinstance(dataset, Dataset):
        return load_dataset(dataset, root=root, corruption=corruption, severity=severity, progress=progress)
    if corruption is None and severity is None:
        return dataset
    wanted = (corruption, severity)
    if dataset.corruption is not None and dataset.corruption != wanted:
        raise DatasetError(f"{dataset.id} is already corrupted with {dataset.corruption}; asked for {wanted}")
    if dataset.corruption == wanted:
        return dataset
    return load_dataset(dataset.id, corruption=corruption, severity=severity, progress=progress)


def load_dataset(
    name: str = DEFAULT_DATASET,
    *,
    root: str | Path | None = None,
    progress: bool = True,
    corruption: str | None = None,
    severity: int | None = None,
) -> Dataset:
    """Load a dataset by id, from the cache when it holds a valid copy, else built and cached.

    The ids and what each is are :data:`bimanual_bench.registry.SPECS`. The simulated ones (``kind="sim"``:
    ``bimacs-sim-v1``, its mini subset, its noise-free twin) are generated by the simulator on first use; the KIT
    ones (``bimacs-v1``, labels as published, null frames skipped: the paper's protocol; ``bimacs-v1-fixed-labels``,
    the known null labels filled) are read from the KIT folder ``root`` (with a progress bar while its JSON is
    parsed; ``bimanual-bench prepare --root DIR`` does that ahead and prints the anomaly report). A partial tree
    loads: its complete recordings are used and a warning says what was left out, or which frame rates were
    inferred.

    ``corruption`` and ``severity`` (both or neither) give the robustness track's version of a v2 id
    (:func:`load_corrupted`; generated, not cached).
    """
    spec = get_spec(name)
    if corruption is not None or severity is not None:
        if corruption is None or severity is None:
            raise DatasetError(f"{name}: corruption and severity go together (got {corruption!r}, {severity!r})")
        if root is not None:
            raise DatasetError(f"{name}: corrupted versions are simulated and take no root (got {root})")
        return load_corrupted(name, corruption, severity, progress=progress)
    root = _check_root(spec, root)
    if spec.kind == KIT:
        dataset, report = prepare_dataset(name, root, progress=progress)
        for line in report.warnings():
            warnings.warn(line, stacklevel=2)
        return dataset
    path = _cache_path(name, root)
    cache.check_location(path)
    expect = _expected(name)
    if path.exists():
        try:
            recordings, digest, _ = cache.read(path, expect=expect)
            if spec.content_hash is None or digest == spec.content_hash:
                return Dataset(name, tuple(recordings), digest, source=str(path), spec=spec)
            warnings.warn(
                f"rebuilding the cache: {path}: content hash {digest[:16]}…, but bimanual_bench/registry.py pins "
                f"{spec.content_hash[:16]}… for {name} (the file was modified)",
                stacklevel=2,
            )
        except cache.CacheError as exc:
            warnings.warn(f"rebuilding the cache: {exc}", stacklevel=2)
    recordings, extra = _build(name, progress)
    try:
        digest = cache.write(path, recordings, extra=extra, pin=spec.content_hash)
    except cache.PinMismatchError as exc:
        raise DatasetError(
            f"{name}: the generator made content hash {exc.digest[:16]}…, but bimanual_bench/registry.py pins "
            f"{exc.pin[:16]}…: it no longer produces what this id always did (a change of the output needs a new id)"
        ) from None
    return Dataset(name, tuple(recordings), digest, source=str(path), spec=spec)


__all__ = [
    "DATASETS",
    "DEFAULT_DATASET",
    "FIXED_LABELS_DATASET",
    "REAL_DATASET",
    "REAL_DATASETS",
    "SIM_DATASETS",
    "Dataset",
    "DatasetError",
    "load_corrupted",
    "resolve_dataset",
    "load_dataset",
    "prepare",
    "prepare_dataset",
]
