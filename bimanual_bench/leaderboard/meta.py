"""The metadata of a submission (``meta.json``): what the method is, what it uses, how it was run and selected.

Required fields (``validate_meta`` rejects a missing, mistyped or unknown field by name)::

    method             str    the method's name, e.g. "Graph network (Dreher et al.)"
    description        str    one or two sentences
    code               str    http(s) link to the code that produced the predictions, or for code kept in this
                              repository a path inside it, e.g. "baselines/graph_network" (linked relatively)
    inputs             dict   bool for each of INPUTS: what the method reads
    parameters         int    trainable parameter count (0 for a method without any)
    seeds              list   training seeds (ints), one per run; [] for a method with no randomness
    latency_ms_median  float  per-frame latency of the package's runner (``evaluate``), median ...
    latency_ms_p95     float  ... and 95th percentile, in milliseconds
    hardware           str    where the latency was measured, e.g. "1 core of a Xeon 8375C, no GPU"
    package_version    str    bimanual-bench version that ran the evaluation
    dataset            str    dataset id, e.g. "bimacs-sim-v2"
    content_hash       str    that dataset's content hash (64 hex digits)
    validation         dict   per fold "1".."6": {metric name: number} on that fold's validation take

Optional: ``paper`` (http(s) link or null), ``authors`` (str), ``notes`` (str), ``latency_batched`` (bool: latency
from ``evaluate(..., batched=True)``), ``preset`` (str: the named training recipe, e.g. the baselines' ``quick``,
shown in the table), ``mirroring`` (how the left hand's view was made, one of
:data:`bimanual_bench.graphs.MIRRORINGS`: ``"mirror-image"``, or ``"lateral-bits"``, v1's rule and the meaning of an
entry without the field: :func:`mirroring_of`), ``augmentation`` (str: what of the simulator's noise model the method
trained with, "none" for none; required of an entry on the robustness track, :mod:`.robustness`).
"""

from __future__ import annotations

import json
import math
import re
import reprlib
from collections.abc import Mapping
from pathlib import Path

from ..graphs import LEGACY_MIRRORING, MIRRORINGS
from ..jsonread import read_json_file
from ..predictions import SubmissionError
from ..splits import FOLDS

INPUTS: tuple[str, ...] = ("symbolic_relations", "boxes_3d", "poses", "rgb", "external_pretrained")
"""The inputs a method may declare; ``symbolic_relations`` and ``boxes_3d`` are what the environment provides."""

INPUT_LABELS: dict[str, str] = {
    "symbolic_relations": "relations",
    "boxes_3d": "3D boxes",
    "poses": "poses",
    "rgb": "RGB",
    "external_pretrained": "pretrained",
}

REQUIRED: dict[str, str] = {
    "method": "str",
    "description": "str",
    "code": "code",
    "inputs": "inputs",
    "parameters": "count",
    "seeds": "seeds",
    "latency_ms_median": "latency",
    "latency_ms_p95": "latency",
    "hardware": "str",
    "package_version": "str",
    "dataset": "str",
    "content_hash": "hash",
    "validation": "validation",
}
OPTIONAL: dict[str, str] = {
    "paper": "url-or-null",
    "authors": "str",
    "notes": "str",
    "latency_batched": "bool",
    "preset": "str",
    "mirroring": "mirroring",
    "augmentation": "str",
}

# whole-string patterns, always applied with ``fullmatch`` (``$`` would also match before a final newline)
_URL = re.compile(r"https?://\S+")
_HASH = re.compile(r"[0-9a-f]{64}")
_REPO_PATH = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_.\-]*(/[A-Za-z0-9_][A-Za-z0-9_.\-]*)*/?")


def is_url(value) -> bool:
    """An http(s) link: the whole string, no whitespace anywhere (a trailing newline included)."""
    return isinstance(value, str) and _URL.fullmatch(value) is not None


def is_repository_path(value: str) -> bool:
    """A relative path inside this repository (no ``..``, no leading ``/``): code kept next to the leaderboard."""
    return _REPO_PATH.fullmatch(value) is not None and ".." not in value.split("/")


class MetadataError(SubmissionError):
    """Metadata with a missing, unknown or malformed field."""


MAX_COUNT = 10**15
"""The largest ``parameters`` count accepted (far above any model; 10^400 was accepted and shown in the tables)."""


def _number(value) -> bool:
    """A finite JSON number that a float holds (an integer of 401 digits overflowed ``math.isfinite``)."""
    if not isinstance(value, int | float) or isinstance(value, bool):
        return False
    try:
        return math.isfinite(value)
    except OverflowError:
        return False


_SHOWN = reprlib.Repr()  # a value in a message: long strings, lists and objects shortened with "..."
_SHOWN.maxstring = _SHOWN.maxother = 80
_SHOWN.maxlevel = 2


def _check_field(name: str, kind: str, value, where: str) -> None:
    def bad(expected: str):
        raise MetadataError(f"{where}: field {name!r} must be {expected}, got {_SHOWN.repr(value)}")

    if kind == "str":
        if not isinstance(value, str) or not value.strip():
            bad("a non-empty string")
    elif kind == "url":
        if not is_url(value):
            bad("an http(s):// link")
    elif kind == "code":
        if not isinstance(value, str) or not (is_url(value) or is_repository_path(value)):
            bad("an http(s):// link or a path inside this repository such as 'baselines/graph_network'")
    elif kind == "url-or-null":
        if value is not None and not is_url(value):
            bad("an http(s):// link or null")
    elif kind == "mirroring":
        if value not in MIRRORINGS:
            bad(f"one of {list(MIRRORINGS)}")
    elif kind == "bool":
        if not isinstance(value, bool):
            bad("true or false")
    elif kind == "count":
        if isinstance(value, bool) or not isinstance(value, int) or value < 0:
            bad("a non-negative integer")
        if value > MAX_COUNT:
            bad(f"at most {MAX_COUNT:.0e}")
    elif kind == "latency":
        if not _number(value) or value <= 0:
            bad("a positive number of milliseconds")
    elif kind == "hash":
        if not isinstance(value, str) or not _HASH.fullmatch(value):
            bad("a content hash of 64 lowercase hex digits")
    elif kind == "seeds":
        if not isinstance(value, list) or not all(isinstance(s, int) and not isinstance(s, bool) for s in value):
            bad("a list of integer seeds ([] for a method without randomness)")
    elif kind == "inputs":
        if not isinstance(value, dict):
            bad(f"an object with true/false for each of {list(INPUTS)}")
        missing = [k for k in INPUTS if k not in value]
        if missing:
            raise MetadataError(
                f"{where}: field 'inputs' lacks {missing}; declare true/false for each of {list(INPUTS)}"
            )
        unknown = sorted(set(value) - set(INPUTS))
        if unknown:
            raise MetadataError(f"{where}: field 'inputs' has unknown input(s) {unknown}; known: {list(INPUTS)}")
        for k in INPUTS:
            if not isinstance(value[k], bool):
                raise MetadataError(f"{where}: field 'inputs.{k}' must be true or false, got {value[k]!r}")
    elif kind == "validation":
        if not isinstance(value, dict):
            bad('an object {"1": {metric: number}, ..., "6": {...}} of validation scores per fold')
        wanted = [str(f) for f in FOLDS]
        missing = [f for f in wanted if f not in value]
        if missing:
            raise MetadataError(f"{where}: field 'validation' lacks fold(s) {missing}; give scores for folds 1..6")
        unknown = sorted(set(value) - set(wanted))
        if unknown:
            raise MetadataError(f"{where}: field 'validation' has unknown fold(s) {unknown}; folds are 1..6")
        for f in wanted:
            scores = value[f]
            if not isinstance(scores, dict) or not scores:
                raise MetadataError(f"{where}: field 'validation.{f}' must be a non-empty {{metric: number}} object")
            for metric, v in scores.items():
                if not _number(v):
                    raise MetadataError(
                        f"{where}: field 'validation.{f}.{metric}' must be a finite number, got {_SHOWN.repr(v)}"
                    )
    else:  # pragma: no cover - a schema typo
        raise AssertionError(kind)


def mirroring_of(meta: Mapping) -> str:
    """The entry's mirroring rule: its ``mirroring`` field, ``"lateral-bits"`` (v1's) where it has none (every entry
    made before the field existed)."""
    return meta.get("mirroring", LEGACY_MIRRORING)


def meta_problems(meta, *, dataset=None, where: str = "meta") -> list[str]:
    """Every problem of ``meta``, one message per field, each starting with ``where``; empty when it is valid.

    Given ``dataset``, the dataset id and content hash must be its own. ``leaderboard verify`` reports them all.
    """
    if not isinstance(meta, Mapping):
        return [f"{where}: metadata must be a JSON object, got {type(meta).__name__}"]
    problems = []
    missing = [k for k in REQUIRED if k not in meta]
    if missing:
        problems.append(f"{where}: missing metadata field(s) {missing}")
    unknown = sorted(str(k) for k in set(meta) - set(REQUIRED) - set(OPTIONAL))
    if unknown:
        problems.append(
            f"{where}: unknown metadata field(s) {unknown}; fields are {list(REQUIRED)} and optionally {list(OPTIONAL)}"
        )
    valid = set()
    for name, kind in {**REQUIRED, **OPTIONAL}.items():
        if name in meta:
            try:
                _check_field(name, kind, meta[name], where)
                valid.add(name)
            except MetadataError as exc:
                problems.append(str(exc))
    if {"latency_ms_median", "latency_ms_p95"} <= valid and meta["latency_ms_p95"] < meta["latency_ms_median"]:
        problems.append(
            f"{where}: latency_ms_p95 ({meta['latency_ms_p95']}) is below "
            f"latency_ms_median ({meta['latency_ms_median']})"
        )
    if dataset is not None:
        if "dataset" in valid and meta["dataset"] != dataset.id:
            problems.append(f"{where}: field 'dataset' is {meta['dataset']!r}, the predictions are for {dataset.id!r}")
        if "content_hash" in valid and meta["content_hash"] != dataset.content_hash:
            problems.append(
                f"{where}: foreign dataset hash {meta['content_hash'][:16]}…: {dataset.id} has content hash "
                f"{dataset.content_hash[:16]}… (results on another version of the data cannot be compared)"
            )
    return problems


def validate_meta(meta: Mapping, *, dataset=None, where: str = "meta") -> dict:
    """A copy of ``meta`` after checking every field (and, given ``dataset``, its id and content hash); every
    problem found (:func:`meta_problems`) is in the :class:`MetadataError`'s message."""
    problems = meta_problems(meta, dataset=dataset, where=where)
    if problems:
        raise MetadataError("; ".join(problems))
    return json.loads(json.dumps(dict(meta)))


MAX_META_BYTES = 1 << 20
"""Upper bound of a ``meta.json`` (a real one holds a few KB)."""


def read_meta(path: str | Path) -> dict:
    """Parse a ``meta.json`` (not yet validated); a missing, oversized or malformed file raises
    :class:`MetadataError`."""
    return read_json_file(path, what="meta.json", max_bytes=MAX_META_BYTES, error=MetadataError)


__all__ = [
    "INPUTS",
    "INPUT_LABELS",
    "MAX_META_BYTES",
    "OPTIONAL",
    "REQUIRED",
    "MetadataError",
    "is_url",
    "meta_problems",
    "mirroring_of",
    "read_meta",
    "validate_meta",
]
