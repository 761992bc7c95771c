"""Shared test helpers: small recordings built by hand."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np

from bimanual_bench import vocab
from bimanual_bench.recording import Recording

REPO = Path(__file__).resolve().parents[1]
FIXTURES = REPO / "tests" / "fixtures"

PRELOADED: dict[str, object] = {}
"""Session fixtures' values made once for many sessions: ``tools/mutate.py``'s fork server fills ``sim_mini`` before
it forks a pytest session per mutant (each would otherwise generate the mini dataset again, ~5 s). Empty otherwise.
Here, not in conftest.py: pytest replaces ``sys.modules["conftest"]`` with each conftest it imports."""


def make_recording(
    frames: list[list[str]],
    relations: list[dict[tuple[int, int], list[str]]],
    *,
    key: str = "subject_1/task_1_k_cooking/take_0",
    fps: float = 30.0,
    labels: np.ndarray | None = None,
    boxes: np.ndarray | None = None,
) -> Recording:
    """A recording from per-frame instance names (``<class>_<n>``) and per-frame relations by name."""
    names: list[str] = []
    class_ids, instance_ids, rel_bits = [], [], []
    for objects, frame_rel in zip(frames, relations):
        for inst in objects:
            if inst not in names:
                names.append(inst)
            instance_ids.append(names.index(inst))
            class_ids.append(vocab.OBJECT_ID[inst.rsplit("_", 1)[0]])
        n = len(objects)
        bits = np.zeros((n, n), dtype=np.uint16)
        for (i, j), rels in frame_rel.items():
            for r in rels:
                bits[i, j] |= np.uint16(1 << vocab.RELATION_ID[r])
        rel_bits.append(bits.ravel())
    counts = [len(f) for f in frames]
    m = sum(counts)
    offsets = np.zeros(len(frames) + 1, dtype=np.int64)
    np.cumsum(counts, out=offsets[1:])
    if boxes is None:
        boxes = np.tile(np.array([0.0, 10.0, 0.0, 10.0, -1010.0, -1000.0]), (m, 1))
    return Recording(
        key=key,
        fps=fps,
        frame_offsets=offsets,
        class_ids=np.array(class_ids, dtype=np.int8),
        instance_ids=np.array(instance_ids, dtype=np.int32),
        instance_names=tuple(names),
        boxes=boxes,
        past_boxes=boxes.copy(),
        certainties=np.ones(m),
        detector_class=np.array([vocab.DETECTOR_CLASS_INDEX[c] for c in class_ids], dtype=np.int16),
        colours=np.zeros((m, 3), dtype=np.uint8),
        relations=np.concatenate(rel_bits) if rel_bits else np.zeros(0, dtype=np.uint16),
        labels=labels,
    )


def tiny_dataset(*, subjects=range(1, 7), takes=(0, 7), tasks=("task_1_k_cooking", "task_8_w_hammering"), seed=0):
    """A small Dataset of random 5..12-frame recordings with labels, for environment, split and scoring tests."""
    from bimanual_bench.data import Dataset

    rng = np.random.default_rng(seed)
    recs = []
    for s in subjects:
        for task in tasks:
            for take in takes:
                n_frames = int(rng.integers(5, 13))
                frames, relations = [], []
                for _ in range(n_frames):
                    objs = ["RightHand_0", "LeftHand_1", "bowl_2", "whisk_3"][: int(rng.integers(2, 5))]
                    frames.append(objs)
                    rel = {}
                    for i in range(len(objs)):
                        for j in range(len(objs)):
                            if i != j and rng.random() < 0.5:
                                rel[(i, j)] = [str(rng.choice(vocab.RELATIONS))]
                    relations.append(rel)
                labels = rng.integers(-1, 14, size=(2, n_frames)).astype(np.int16)
                m = sum(len(f) for f in frames)
                boxes = np.sort(rng.normal(0, 300, size=(m, 3, 2)), axis=2).reshape(m, 6)
                recs.append(
                    make_recording(frames, relations, key=f"subject_{s}/{task}/take_{take}", labels=labels, boxes=boxes)
                )
    return Dataset("tiny-test", tuple(recs), content_hash="0" * 64)


def unpin_sim_datasets(monkeypatch) -> None:
    """Drop the registry's content-hash pins for this test: a stand-in generator's recordings under a real id do not
    hash to the pin (:attr:`bimanual_bench.registry.DatasetSpec.content_hash`)."""
    import dataclasses

    from bimanual_bench import registry

    for i in registry.SIM_DATASETS:
        monkeypatch.setitem(registry.SPECS, i, dataclasses.replace(registry.SPECS[i], content_hash=None))


class Spy:
    """Wraps a function and counts its calls (to see whether a cached path ran it)."""

    def __init__(self, func):
        self.func, self.calls = func, 0

    def __call__(self, *args, **kwargs):
        self.calls += 1
        return self.func(*args, **kwargs)


def submission_meta(method: str, description: str, code: str, **fields) -> dict:
    """A valid ``meta.json`` of a leaderboard submission (symbolic relations only, no parameters or seeds, a
    validation top-1 macro F1 of 0.05 on every fold); ``fields`` add or replace fields."""
    from bimanual_bench.leaderboard import INPUTS

    return {
        "method": method,
        "description": description,
        "code": code,
        "paper": None,
        "inputs": {k: k == "symbolic_relations" for k in INPUTS},
        "parameters": 0,
        "seeds": [],
        "validation": {str(k): {"top1_macro_f1": 0.05} for k in range(1, 7)},
        **fields,
    }


RELATION_BIT: dict[str, int] = {name: 1 << i for i, name in enumerate(vocab.RELATIONS)}
"""Each relation's bit of an edge mask, by name (bit ``r`` is ``vocab.RELATIONS[r]``), written here for the tests."""


def train_reading_recordings(train, monkeypatch, dataset, fold, config, **kwargs):
    """``train(dataset, fold, config, **kwargs)``, checking that it read only training and validation recordings
    (through :func:`bimanual_bench.samples.recording_frames`, the trainers' one reader of frames) and some."""
    from bimanual_bench import samples

    read = []
    original = samples.recording_frames
    monkeypatch.setattr(samples, "recording_frames", lambda ds, keys: read.extend(keys) or original(ds, keys))
    result = train(dataset, fold, config, **kwargs)
    assert read and not set(read) & set(fold.test)
    assert set(read) <= set(fold.train) | set(fold.validation)
    return result


def board_copy(template: Path, tmp_path: Path) -> Path:
    """A fresh copy (``tmp_path / "lb"``) of a leaderboard folder built once per module, for one test to change."""
    lb = tmp_path / "lb"
    shutil.copytree(template, lb)
    return lb
