"""The official scorer on subsets where some classes never occur (issue 18, item 13): macro F1 over the classes
with support, named in the report."""

from __future__ import annotations

import json

import numpy as np

from bimanual_bench.scoring import score


def _perfect(dataset) -> dict[str, np.ndarray]:
    out = {}
    for k in dataset.keys:
        labels = np.clip(dataset[k].labels.T, 0, None)  # [T, 2]
        out[k] = np.eye(14, dtype=np.float32)[labels]
    return out


def test_perfect_predictions_on_a_subset_without_some_classes_score_one(sim_mini):
    """bimacs-sim-mini-v1 has no cut, hammer or wipe: they do not pull the macro F1 of perfect predictions to 11/14."""
    report = score(_perfect(sim_mini), sim_mini)
    absent = ["cut", "hammer", "wipe"]
    for part in (report.top1, report.top3):
        assert part["macro"] == {"precision": 1.0, "recall": 1.0, "f1": 1.0}
        assert part["macro_averaging"] == "supported-classes" and part["classes_without_support"] == absent
    assert all(v["top1_macro_f1"] == v["top3_macro_f1"] == 1.0 for v in report.per_fold.values())
    assert all(v["classes_without_support"] == absent for v in report.per_fold.values())
    doc = json.loads(json.dumps(report.to_dict()))
    assert doc["top1_macro_f1"] == 1.0 and doc["top1_macro_f1_fold_std"] == 0.0
    assert doc["macro_averaging"] == "supported-classes" and doc["classes_without_support"] == absent
    assert report.macro_note() == (
        "macro averages over the 11 classes with support; no support: cut, hammer, wipe (averaging: supported-classes)"
    )
