"""Checkpoints: a plain ``state_dict`` (``weights.pt``) beside a JSON description (``checkpoint.json``).

The weights load with ``torch.load(weights_only=True)``, so loading never runs pickled code. The JSON holds the
full experiment configuration, the dataset id and content hash, the preset, the fold, the seed, the training summary
and the SHA-256 of ``weights.pt`` (which ties the two files together). :func:`load_checkpoint` checks all of it
against what the caller expects and refuses a mismatch with a :class:`CheckpointError`.
"""

from __future__ import annotations

import hashlib
import io
from collections.abc import Callable
from pathlib import Path

import torch

from bimanual_bench.atomic import write_bytes_atomic, write_json_atomic
from bimanual_bench.errors import BimanualBenchError
from bimanual_bench.jsonread import open_regular_file, read_json_file

from ..experiment import ExperimentConfig
from .training import build_model

FORMAT = "bimanual-bench-baselines/graph-network"
FORMAT_VERSION = 1
WEIGHTS, META = "weights.pt", "checkpoint.json"


class CheckpointError(BimanualBenchError, ValueError):
    """A checkpoint that is missing, damaged, or made for another dataset, preset, model or fold."""


def sha256_file(path: str | Path, *, what: str = "checkpoint") -> str:
    """Hex SHA-256 of a regular file (a FIFO or device is a :class:`CheckpointError`: it would block or never end)."""
    h = hashlib.sha256()
    with open_regular_file(path, what=what, error=CheckpointError) as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def save_checkpoint(directory: str | Path, model: torch.nn.Module, meta: dict) -> Path:
    """Write ``weights.pt`` then ``checkpoint.json`` (``meta`` plus format and weights hash) into ``directory``."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    buf = io.BytesIO()
    torch.save({k: v.detach().cpu() for k, v in model.state_dict().items()}, buf)
    write_bytes_atomic(directory / WEIGHTS, buf.getvalue())
    record = {"format": FORMAT, "format_version": FORMAT_VERSION, **meta}
    record["weights_sha256"] = sha256_file(directory / WEIGHTS)
    write_json_atomic(directory / META, record)
    return directory


MAX_META_BYTES = 1 << 20
"""Upper bound of a ``checkpoint.json`` (a real one holds a few KB)."""

REQUIRED_FIELDS: dict[str, type | tuple[type, ...]] = {
    "config": dict,
    "dataset": dict,
    "dataset.id": str,
    "dataset.content_hash": str,
    "fold": int,
    "seed": int,
    "weights_sha256": str,
}
"""The fields of ``checkpoint.json`` that loading needs (dotted: nested), with their JSON types."""


_MISSING = object()
_TYPE_NAMES = {dict: "an object", str: "a string", int: "an integer", list: "a list", (int, float): "a number"}


def field_problems(record: dict, required: dict[str, type | tuple[type, ...]]) -> list[str]:
    """``field 'a.b' missing`` or ``field 'a.b' must be <type>`` for each required (dotted) field of a JSON object
    that is absent or of another JSON type; a field under a parent that is not an object is the parent's problem."""
    out = []
    for dotted in required:
        *parents, last = dotted.split(".")
        value = record
        for part in parents:
            value = value.get(part) if isinstance(value, dict) else None
        if not isinstance(value, dict):
            continue
        value = value.get(last, _MISSING)
        kind = required[dotted]
        if value is _MISSING:
            out.append(f"field {dotted!r} missing")
        elif isinstance(value, bool) or not isinstance(value, kind):
            out.append(f"field {dotted!r} must be {_TYPE_NAMES.get(kind, kind)}, got {type(value).__name__}")
    return out


def read_meta(directory: str | Path) -> dict:
    """``checkpoint.json`` of a checkpoint folder, with the fields loading needs; any problem (missing, not UTF-8
    JSON, another format, a missing or mistyped field) is a :class:`CheckpointError` naming the file and field."""
    path = Path(directory) / META
    if not path.exists():
        raise CheckpointError(f"{path}: no checkpoint description (not a checkpoint folder?)")
    meta = read_json_file(path, what="checkpoint description", max_bytes=MAX_META_BYTES, error=CheckpointError)
    if not isinstance(meta, dict) or meta.get("format") != FORMAT or meta.get("format_version") != FORMAT_VERSION:
        raise CheckpointError(f"{path}: not a {FORMAT} checkpoint of format version {FORMAT_VERSION}")
    problems = field_problems(meta, REQUIRED_FIELDS)
    if problems:
        raise CheckpointError(f"{path}: {'; '.join(problems)}")
    return meta


def check_meta(meta: dict, where: str, **expected) -> None:
    """Compare checkpoint fields (``dataset_id``, ``content_hash``, ``preset``, ``model_name``, ``fold``, ``seed``)."""
    actual = {
        "dataset_id": meta.get("dataset", {}).get("id"),
        "content_hash": meta.get("dataset", {}).get("content_hash"),
        "preset": meta.get("config", {}).get("preset"),
        "model_name": meta.get("config", {}).get("model_name"),
        "fold": meta.get("fold"),
        "seed": meta.get("seed"),
        "config": meta.get("config"),
    }
    for name, want in expected.items():
        if want is None:
            continue
        if name not in actual:
            raise TypeError(f"unknown checkpoint field {name!r}")
        if actual[name] != want:
            if name == "config":
                raise CheckpointError(f"{where}: the checkpoint was trained with another configuration")
            what = {"content_hash": "dataset content hash"}.get(name, name.replace("_", " "))
            raise CheckpointError(f"{where}: checkpoint {what} is {actual[name]!r}, expected {want!r}")


def load_checkpoint(
    directory: str | Path,
    *,
    dataset=None,
    preset: str | None = None,
    model_name: str | None = None,
    fold: int | None = None,
    map_location: str | torch.device = "cpu",
    build: Callable[[ExperimentConfig], torch.nn.Module] | None = None,
):
    """Load ``(model, meta)`` from a checkpoint folder, checking it against the expectations given.

    ``dataset`` (a :class:`bimanual_bench.Dataset`) checks the dataset id and content hash. ``build`` makes the model
    the weights go into (default: the graph network); :func:`baselines.registry.load_checkpoint` passes the builder
    of the checkpoint's model family (this package does not know the models built on it).
    """
    directory = Path(directory)
    meta = read_meta(directory)
    check_meta(
        meta,
        str(directory),
        dataset_id=None if dataset is None else dataset.id,
        content_hash=None if dataset is None else dataset.content_hash,
        preset=preset,
        model_name=model_name,
        fold=fold,
    )
    weights = directory / WEIGHTS
    if not weights.exists():
        raise CheckpointError(f"{weights}: missing weights file")
    if sha256_file(weights, what="weights.pt") != meta.get("weights_sha256"):
        raise CheckpointError(f"{weights}: does not match its checkpoint.json (hash differs: damaged or replaced)")
    try:
        config = ExperimentConfig.from_dict(meta["config"])
    except BimanualBenchError as exc:
        raise CheckpointError(f"{directory / META}: field 'config': {exc}") from None
    model = (build or build_model)(config)
    try:
        with open_regular_file(weights, what="weights.pt", error=CheckpointError) as fh:
            state = torch.load(fh, map_location=map_location, weights_only=True)
        model.load_state_dict(state, strict=True)
    except CheckpointError:
        raise
    except Exception as exc:
        hint = "" if build is not None else "; a checkpoint of another model family: baselines.registry.load_checkpoint"
        raise CheckpointError(f"{weights}: cannot load the weights ({type(exc).__name__}: {exc}){hint}") from None
    model.to(map_location).eval()
    return model, meta
