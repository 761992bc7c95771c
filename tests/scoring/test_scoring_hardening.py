"""The official scorer against the plain computation (issue 18, items 13 and 14): macro F1 over the classes with
support, named in the report; score()'s top-3 resolution (with ties), per-fold mean ± std and both segmental
conventions checked against ``reference_scoring`` (argsort, scikit-learn, sequence-by-sequence loops)."""

from __future__ import annotations

import json

import numpy as np
import pytest
import reference_scoring as reference

from bimanual_bench import vocab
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


def _tied_scores(dataset, seed: int) -> dict[str, np.ndarray]:
    """Integer scores 0..3: most frames have ties, many of them at the top-3 boundary."""
    rng = np.random.default_rng(seed)
    return {k: rng.integers(0, 4, size=(dataset[k].num_frames, 2, 14)).astype(np.float32) for k in dataset.keys}


@pytest.mark.parametrize("seed", range(3))
def test_score_matches_the_plain_computation(tiny, seed):
    preds = _tied_scores(tiny, seed)
    report = score(preds, tiny)
    y_true, y_score = reference.labelled_pairs(tiny, preds, tiny.keys)
    for k, ours in ((1, report.top1), (3, report.top3)):
        ref = reference.framewise(y_true, reference.resolve(y_true, y_score, k))
        for m in ("precision", "recall", "f1", "support"):
            assert [ours["per_class"][a][m] for a in vocab.ACTIONS] == pytest.approx(ref["per_class"][m], abs=1e-12)
        for avg in ("micro", "macro", "weighted"):
            assert [ours[avg][m] for m in ("precision", "recall", "f1")] == pytest.approx(
                [ref[avg][m] for m in ("precision", "recall", "f1")], abs=1e-12
            )
        assert ours["classes_without_support"] == [vocab.ACTIONS[c] for c in ref["absent"]]
        # per fold, and the population std over the folds
        mean, std, values = reference.fold_mean_std(tiny, preds, range(1, 7), k)
        metric = f"top{k}_macro_f1"
        assert [report.per_fold[f][metric] for f in range(1, 7)] == pytest.approx(values, abs=1e-12)
        summary = report.summary()
        assert summary[f"{metric}_fold_mean"] == pytest.approx(mean, abs=1e-12)
        assert summary[f"{metric}_fold_std"] == pytest.approx(std, abs=1e-12)
        assert std > 0
    segmental = reference.segmental(tiny, preds, tiny.keys)
    for convention in ("per-sequence", "pooled"):
        assert report.segmental[convention] == pytest.approx(segmental[convention], abs=1e-12), convention
    assert report.segmental["per-sequence"]["f1@10"] != pytest.approx(report.segmental["pooled"]["f1@10"])


def _constant(tiny, row) -> dict:
    return {k: np.broadcast_to(np.float32(row), (tiny[k].num_frames, 2, 14)).copy() for k in tiny.keys}


def test_top3_of_constant_scores_credits_only_the_top1_class(tiny):
    """Every score tied: approach and retreat are in the top 3 only under some orderings of the ties, so no top-3
    credit; idle, the top-1 class (ties to the lower id), is right at top-1 and so at top-3."""
    report = score(_constant(tiny, np.zeros(14)), tiny)
    only_idle = {a: 1.0 if a == "idle" else 0.0 for a in vocab.ACTIONS}
    assert {a: v["recall"] for a, v in report.top3["per_class"].items()} == only_idle
    assert {a: v["recall"] for a, v in report.top1["per_class"].items()} == only_idle


def test_the_always_idle_agent_gets_top3_credit_only_where_deserved(tiny):
    """The README's agent (one-hot idle): P@3 = R@3 = 0 on approach and retreat (eleven classes tie behind idle);
    an agent that really ranks idle, approach, retreat first (3, 2, 1) gets top-3 recall 1 on exactly those three."""
    one_hot = score(_constant(tiny, np.eye(14)[vocab.ACTION_ID["idle"]]), tiny).top3["per_class"]
    for action in ("approach", "retreat"):
        assert (one_hot[action]["precision"], one_hot[action]["recall"]) == (0.0, 0.0)
    assert one_hot["idle"]["recall"] == 1.0
    ranked = score(_constant(tiny, [3, 2, 1] + [0] * 11), tiny).top3["per_class"]
    assert {a: v["recall"] for a, v in ranked.items()} == {
        a: 1.0 if a in ("idle", "approach", "retreat") else 0.0 for a in vocab.ACTIONS
    }
    assert ranked["approach"]["precision"] == 1.0 and ranked["approach"]["support"] > 0


def test_the_per_sequence_convention_averages_sequences_not_segments(tiny):
    """Two perfect sequences (the first recording's hands) among 46 wrong ones: per-sequence F1@k is the mean of
    the sequences' F1 (2 / 48), whatever their number of segments; the pooled figure sums segments instead."""
    preds = _perfect(tiny)
    keys = list(tiny.keys)
    for k in keys[1:]:
        preds[k] = np.roll(preds[k], 1, axis=-1)  # every frame wrong (shifted class), every sequence F1 0
    seg = score(preds, tiny).segmental
    ref = reference.segmental(tiny, preds, keys)
    n_sequences = 2 * len(keys)
    assert seg["per-sequence"]["f1@50"] == pytest.approx(ref["per-sequence"]["f1@50"], abs=1e-12)
    assert seg["per-sequence"]["f1@50"] == pytest.approx(2 / n_sequences, abs=1e-12)
    assert seg["pooled"]["f1@50"] == pytest.approx(ref["pooled"]["f1@50"], abs=1e-12)
    assert seg["pooled"]["f1@50"] != pytest.approx(seg["per-sequence"]["f1@50"])


def test_the_report_document_names_its_dataset_folds_and_conventions(tiny):
    """``Report.to_dict`` (what ``scores.json`` and ``bimanual-bench score --out`` hold): every field by name, and
    the note of a run where every class has support."""
    preds = {k: v for k, v in _perfect(tiny).items() if k.startswith(("subject_2/", "subject_5/"))}
    report = score(preds, tiny, folds=[2, 5])
    doc = json.loads(json.dumps(report.to_dict()))
    assert list(doc)[len(report.summary()) :] == [
        "macro_averaging",
        "classes_without_support",
        "dataset",
        "content_hash",
        "folds",
        "segmental_conventions",
        "top1",
        "top3",
        "per_fold",
        "segmental",
        "confusion_top1",
        "confusion_top3",
    ]
    assert doc["dataset"] == "tiny-test" and doc["content_hash"] == tiny.content_hash and doc["folds"] == [2, 5]
    assert doc["segmental_conventions"] == {
        "per-sequence": "F1@k per (recording, hand) sequence, averaged; every class counts",
        "pooled": "TP/FP/FN summed over sequences; idle excluded as background",
    }
    assert list(doc["per_fold"]) == ["2", "5"]
    assert report.top1["macro_averaging"] == "all-classes" and doc["classes_without_support"] == []
    assert report.macro_note() == "macro averages over all 14 classes (every class has support)"


def test_the_report_document_rounds_the_confusion_rates_to_six_places(tiny):
    report = score(_tied_scores(tiny, 0), tiny)
    doc = report.to_dict()
    for name, matrix in (("confusion_top1", report.confusion_top1), ("confusion_top3", report.confusion_top3)):
        assert doc[name] == matrix.round(6).tolist()
        assert matrix.round(6).tolist() != matrix.round(7).tolist()  # rates such as 1/3: the places show
