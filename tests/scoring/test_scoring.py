"""The official scorer: hand-computed examples, scikit-learn parity, both segmental conventions, input checks."""

from __future__ import annotations

import numpy as np
import pytest
from sklearn.metrics import precision_recall_fscore_support

from bimanual_bench import vocab
from bimanual_bench.scoring import (
    ScoringError,
    classification_report,
    confusion_matrix,
    edit_score,
    resolve_top_k,
    segmental_f1,
    segments,
)
from bimanual_bench.scoring.framewise import true_class_rank


def _scores(rows):
    out = np.zeros((len(rows), 14))
    for i, row in enumerate(rows):
        for cls, value in row.items():
            out[i, cls] = value
    return out


HAND = _scores(
    [
        {0: 0.9, 1: 0.1},  # true idle, top-1 idle
        {3: 0.5, 1: 0.3, 2: 0.1},  # true approach: top-1 lift, approach ranks 2nd -> top-3 hit
        {4: 0.4, 5: 0.3, 6: 0.2, 7: 0.1, 8: 0.05},  # true retreat (0.0) ranks after 5 -> top-1 place
        {9: 1.0},  # unlabelled: skipped
    ]
)
TRUE = np.array([0, 1, 2, -1])


def test_hand_computed_top1_and_top3():
    r1 = classification_report(TRUE, HAND, top_k=1, all_classes=True)  # the paper's 14-class macro average
    assert r1["frames"] == 3
    assert r1["per_class"]["idle"] == {"precision": 1.0, "recall": 1.0, "f1": 1.0, "support": 1}
    assert r1["per_class"]["approach"] == {"precision": 0.0, "recall": 0.0, "f1": 0.0, "support": 1}
    assert r1["per_class"]["lift"]["precision"] == 0.0 and r1["per_class"]["lift"]["support"] == 0
    assert r1["micro"]["f1"] == pytest.approx(1 / 3)
    assert r1["macro"]["f1"] == pytest.approx(1 / 14)
    assert r1["weighted"]["f1"] == pytest.approx(1 / 3)
    r3 = classification_report(TRUE, HAND, top_k=3, all_classes=True)
    assert r3["per_class"]["approach"]["f1"] == 1.0
    assert r3["per_class"]["retreat"]["recall"] == 0.0
    assert r3["micro"]["f1"] == pytest.approx(2 / 3)
    assert r3["macro"]["f1"] == pytest.approx(2 / 14)
    assert resolve_top_k(TRUE[:3], HAND[:3], 3).tolist() == [0, 1, 4]
    # by default the macro average runs over the three classes with support (idle, approach, retreat), and says so
    d1, d3 = classification_report(TRUE, HAND, top_k=1), classification_report(TRUE, HAND, top_k=3)
    assert d1["macro"]["f1"] == pytest.approx(1 / 3) and d3["macro"]["f1"] == pytest.approx(2 / 3)
    assert d1["macro"]["precision"] == pytest.approx(1 / 3) and d3["macro"]["recall"] == pytest.approx(2 / 3)
    assert d1["micro"] == r1["micro"] and d1["weighted"] == r1["weighted"] and d1["per_class"] == r1["per_class"]
    assert d1["macro_averaging"] == "supported-classes" and r1["macro_averaging"] == "all-classes"
    assert d1["classes_without_support"] == [a for a in vocab.ACTIONS if a not in ("idle", "approach", "retreat")]


def test_macro_average_over_absent_classes():
    """Perfect predictions on frames where some classes never occur score 1 (not the share of present classes)."""
    y_true = np.repeat(np.arange(11), 5)  # screw, drink and wipe never occur
    perfect = np.eye(14)[y_true]
    report = classification_report(y_true, perfect)
    assert report["macro"] == {"precision": 1.0, "recall": 1.0, "f1": 1.0}
    assert report["classes_without_support"] == list(vocab.ACTIONS[11:])
    assert report["macro_averaging"] == "supported-classes"
    assert classification_report(y_true, perfect, all_classes=True)["macro"]["f1"] == pytest.approx(11 / 14)
    every = np.arange(14 * 3) % 14  # all classes present: the paper's average, named as such
    full = classification_report(every, np.eye(14)[every])
    assert full["macro_averaging"] == "all-classes" and full["classes_without_support"] == []
    assert full["macro"]["f1"] == 1.0


def test_top1_ties_go_to_the_lower_id_and_top3_ties_give_no_credit():
    flat = np.zeros((3, 14))
    assert resolve_top_k(np.array([0, 2, 5]), flat, 1).tolist() == [0, 0, 0]
    # all 14 tied: retreat (2) is in the top 3 only under some orderings, so no credit; idle is the top-1 class
    assert resolve_top_k(np.array([0, 2, 5]), flat, 3).tolist() == [0, 0, 0]


@pytest.mark.parametrize(
    ("row", "truth", "expected"),
    [
        # scores of ids 0..4 (the rest -1); truth; top-3 resolved prediction, by hand:
        ([5, 4, 3, 3, 0], 2, 0),  # id 2: 2 higher + 1 tied (id 3) = 3, not < 3: no credit, top-1 is 0
        ([5, 4, 3, 3, 0], 3, 0),  # id 3: the same, whichever of the tied two has the lower id
        ([5, 4, 3, 2, 0], 2, 2),  # id 2: 2 higher, no tie: credit
        ([5, 4, 4, 3, 0], 2, 2),  # id 2: 1 higher + 1 tied = 2 < 3: both tied ones are in under every order
        ([5, 4, 4, 4, 0], 1, 0),  # id 1: 1 higher + 2 tied = 3: no credit
        ([5, 5, 5, 5, 0], 0, 0),  # id 0 is the top-1 class (lower id): correct at top-1, hence at top-3
        ([5, 5, 5, 5, 0], 1, 0),  # id 1: 0 higher + 3 tied = 3: no credit
        ([5, 5, 5, 0, 0], 2, 2),  # id 2: 0 higher + 2 tied = 2 < 3: credit
    ],
)
def test_top3_tie_rule_by_hand(row, truth, expected):
    scores = np.full((1, 14), -1.0)
    scores[0, : len(row)] = row
    assert resolve_top_k(np.array([truth]), scores, 3).tolist() == [expected]
    assert true_class_rank(np.array([truth]), scores).tolist() == [
        sum(v > row[truth] for v in row) + row.count(row[truth]) - 1
    ]


@pytest.mark.parametrize("top_k", [1, 3])
@pytest.mark.parametrize("seed", range(4))
def test_parity_with_scikit_learn(top_k, seed):
    rng = np.random.default_rng(seed)
    n = 3000
    y_true = rng.integers(-1, 14, size=n)
    y_true[y_true == 12] = 11  # a class without support
    y_score = rng.random((n, 14)).round(1)  # many ties
    report = classification_report(y_true, y_score, top_k=top_k)
    keep = y_true >= 0
    pred = resolve_top_k(y_true[keep], y_score[keep], top_k)
    report_all = classification_report(y_true, y_score, top_k=top_k, all_classes=True)
    present = sorted(set(y_true[keep].tolist()))  # the classes with support: 12 never occurs
    assert len(present) == 13 and report["classes_without_support"] == [vocab.ACTIONS[12]]
    for average in ("micro", "macro", "weighted"):
        p, r, f, _ = precision_recall_fscore_support(
            y_true[keep], pred, labels=list(range(14)), average=average, zero_division=0
        )
        assert report_all[average]["precision"] == pytest.approx(p, abs=1e-12)
        assert report_all[average]["recall"] == pytest.approx(r, abs=1e-12)
        assert report_all[average]["f1"] == pytest.approx(f, abs=1e-12)
        labels = present if average == "macro" else list(range(14))  # micro and weighted: the same either way
        p, r, f, _ = precision_recall_fscore_support(
            y_true[keep], pred, labels=labels, average=average, zero_division=0
        )
        assert report[average]["precision"] == pytest.approx(p, abs=1e-12)
        assert report[average]["recall"] == pytest.approx(r, abs=1e-12)
        assert report[average]["f1"] == pytest.approx(f, abs=1e-12)
    p, r, f, s = precision_recall_fscore_support(y_true[keep], pred, labels=list(range(14)), zero_division=0)
    per = report["per_class"]
    assert [c["f1"] for c in per.values()] == pytest.approx(f.tolist(), abs=1e-12)
    assert [c["support"] for c in per.values()] == s.tolist()


def test_top_k_rank_matches_argsort():
    rng = np.random.default_rng(7)
    y_score = rng.random((500, 14)).round(1)
    y_true = rng.integers(0, 14, size=500)
    order = np.argsort(-y_score, axis=1, kind="stable")
    fourth = -np.sort(-y_score, axis=1)[:, 3]  # credit: the top-1 class, or strictly above the 4th-best score
    own = y_score[np.arange(500), y_true]
    expected = np.where((order[:, 0] == y_true) | (own > fourth), y_true, order[:, 0])
    assert resolve_top_k(y_true, y_score, 3).tolist() == expected.tolist()
    lenient = np.where((order[:, :3] == y_true[:, None]).any(axis=1), y_true, order[:, 0])
    assert (expected != lenient).sum() > 20  # the ties of rounded scores: the old rule credited these


def test_confusion_matrix_rows_normalised():
    cm = confusion_matrix(TRUE, HAND, top_k=1)
    assert cm.shape == (14, 14)
    assert cm[0, 0] == 1.0 and cm[1, 3] == 1.0 and cm[2, 4] == 1.0
    assert cm[5].sum() == 0.0  # no support
    counts = confusion_matrix(TRUE, HAND, top_k=3, normalize=False)
    assert counts.sum() == 3 and counts[1, 1] == 1


def test_confusion_matrix_defaults_to_top1_rates():
    """Without arguments: top-1 predictions (approach is read as lift, not as its top-3 hit), rows as rates."""
    rows = np.array([0, 0, 1, 1, 2])  # true idle twice, approach twice, retreat once
    scores = _scores([{0: 0.9}, {1: 0.8, 0: 0.1}, {3: 0.5, 1: 0.3}, {1: 0.7}, {4: 0.6, 2: 0.3}])
    cm = confusion_matrix(rows, scores)
    assert cm[0, 0] == 0.5 and cm[0, 1] == 0.5  # counts 1 and 1 of 2: rates, not counts
    assert cm[1, 3] == 0.5 and cm[1, 1] == 0.5  # top-1: the first approach frame is lift (top-2 would credit it)
    assert cm[2, 4] == 1.0 and cm[2, 2] == 0.0
    assert cm.sum() == 3.0


@pytest.mark.parametrize(
    "y_true, y_score, message",
    [
        (np.array([0, 1]), np.zeros((2, 13)), "shape"),
        (np.array([0, 1]), np.array([[np.nan] * 14, [0] * 14]), "NaN or infinite"),
        (np.array([0, 14]), np.zeros((2, 14)), "label 14 at frame 1"),
        (np.array([0.0, 1.0]), np.zeros((2, 14)), "integer"),
    ],
)
def test_bad_input_is_rejected(y_true, y_score, message):
    with pytest.raises(ScoringError, match=message):
        classification_report(y_true, y_score)


def test_segments():
    labels, starts, ends = segments(np.array([0, 0, 3, 3, 3, 0]))
    assert (labels.tolist(), starts.tolist(), ends.tolist()) == ([0, 3, 0], [0, 2, 5], [2, 5, 6])
    assert segments(np.array([0, 0, 3, 3, 3, 0]), background=0)[0].tolist() == [3]


SEQ_TRUE = [np.array([0, 0, 0, 0, 1, 1]), np.array([2, 2, 2, 2])]
SEQ_PRED = [np.array([0, 0, 0, 0, 0, 0]), np.array([2, 2, 3, 3])]


def test_segmental_f1_conventions_hand_computed():
    # sequence A: idle matched (IoU 4/6), approach missed: P 1, R 1/2, F1 2/3
    # sequence B: retreat matched (IoU 1/2), a spurious lift: P 1/2, R 1, F1 2/3
    assert segmental_f1(SEQ_TRUE, SEQ_PRED, overlap=0.5, convention="per-sequence") == pytest.approx(2 / 3)
    # pooled, idle excluded: tp 1 (B), fp 1 (B's lift), fn 1 (A's approach) -> F1 1/2
    assert segmental_f1(SEQ_TRUE, SEQ_PRED, overlap=0.5, convention="pooled") == pytest.approx(1 / 2)
    # pooled with every class: tp 2, fp 1, fn 1 -> 2/3
    assert segmental_f1(SEQ_TRUE, SEQ_PRED, overlap=0.5, convention="pooled", background=None) == pytest.approx(2 / 3)
    # at IoU 0.6 only sequence A's idle still matches
    assert segmental_f1(SEQ_TRUE, SEQ_PRED, overlap=0.6, convention="per-sequence") == pytest.approx((2 / 3 + 0) / 2)


def test_segmental_f1_greedy_matching_and_unlabelled_frames():
    # one true segment; the second same-class prediction cannot match it again -> tp 1, fp 2: F1 = 2*(1/3)/(4/3) = 1/2
    true, pred = [np.array([1] * 6)], [np.array([1, 1, 1, 2, 1, 1])]
    assert segmental_f1(true, pred, overlap=0.1, convention="per-sequence") == pytest.approx(0.5)
    # unlabelled true frames are removed from both sequences before segmenting
    true, pred = [np.array([0, 0, -1, -1, 0, 0])], [np.array([0, 0, 3, 3, 0, 0])]
    assert segmental_f1(true, pred, overlap=0.5, convention="per-sequence") == 1.0


def test_edit_score_hand_computed():
    # A: pred [idle] vs true [idle, approach]: distance 1 of 2; B: [retreat, lift] vs [retreat]: 1 of 2
    assert edit_score(SEQ_TRUE, SEQ_PRED) == pytest.approx(0.5)
    # without idle: A: [] vs [approach] -> 0; B: 1/2
    assert edit_score(SEQ_TRUE, SEQ_PRED, background=0) == pytest.approx(0.25)
    assert edit_score([np.array([3, 3, 4])], [np.array([3, 4, 4])]) == 1.0


def test_segmental_bad_input():
    with pytest.raises(ScoringError, match="convention"):
        segmental_f1(SEQ_TRUE, SEQ_PRED, overlap=0.5, convention="mstcn")
    with pytest.raises(ScoringError, match="sequence 1"):
        segmental_f1(SEQ_TRUE, [SEQ_PRED[0], np.array([2, 2])], overlap=0.5, convention="pooled")
    with pytest.raises(ScoringError, match="2 true sequences but 1"):
        edit_score(SEQ_TRUE, SEQ_PRED[:1])


def _literal_greedy(t, p, overlap):
    """MS-TCN's f_score loop, written out literally."""
    pl, ps, pe = segments(p)
    tl, ts, te = segments(t)
    hits = np.zeros(len(tl), bool)
    tp = fp = 0
    for j in range(len(pl)):
        inter = np.minimum(pe[j], te) - np.maximum(ps[j], ts)
        union = np.maximum(pe[j], te) - np.minimum(ps[j], ts)
        iou = (inter / union) * (tl == pl[j])
        idx = iou.argmax()
        if iou[idx] >= overlap and not hits[idx]:
            tp, hits[idx] = tp + 1, True
        else:
            fp += 1
    return tp, fp, len(tl) - int(hits.sum())


def test_segment_counts_match_the_literal_greedy_loop():
    from bimanual_bench.scoring import segment_counts

    rng = np.random.default_rng(0)
    for _ in range(500):
        n = int(rng.integers(1, 40))
        t = rng.integers(0, 3, n)
        p = np.where(rng.random(n) < 0.3, rng.integers(0, 3, n), t)
        for overlap in (0.1, 0.25, 0.5):
            assert tuple(segment_counts(t, p, overlap)) == _literal_greedy(t, p, overlap)


def test_segments_of_no_frame_and_of_one_frame_are_integer_arrays():
    for labels, expected in (([], ([], [], [])), ([5], ([5], [0], [1])), ([2, 2, 7], ([2, 7], [0, 2], [2, 3]))):
        out = segments(np.array(labels, dtype=np.int64))
        assert [a.tolist() for a in out] == [list(e) for e in expected]
        assert [a.dtype for a in out] == [np.int64] * 3
    # labels of another integer type come back as int64 too (the scorer compares them with int64 classes)
    assert [a.dtype for a in segments(np.array([1, 1, 3], dtype=np.int16))] == [np.int64] * 3


def test_segmental_f1_overlap_bounds_and_edit_score_of_no_sequence():
    assert segmental_f1(SEQ_TRUE, SEQ_PRED, overlap=1.0, convention="per-sequence") == pytest.approx(0.0)
    for bad in (0.0, -0.1, 1.01, 1.5):
        with pytest.raises(ScoringError, match="overlap"):
            segmental_f1(SEQ_TRUE, SEQ_PRED, overlap=bad, convention="per-sequence")
    assert edit_score([], []) == 0.0
