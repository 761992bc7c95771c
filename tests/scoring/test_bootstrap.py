"""The recording bootstrap: equal to a plain resampling loop over the official scorer, exact on the full sample."""

from __future__ import annotations

import numpy as np
import pytest

from bimanual_bench.leaderboard import compact_from_scores
from bimanual_bench.scoring import bootstrap as bs
from bimanual_bench.scoring import classification_report, score


def _example(seed: int = 3, rare: bool = True):
    """Ten recordings of three subjects: labels -1..5 (class 5 in one recording only), noisy predictions."""
    rng = np.random.default_rng(seed)
    subjects = np.array([1, 1, 1, 2, 2, 2, 2, 4, 4, 4])
    y_true, y_score = [], []
    for r in range(len(subjects)):
        n = int(rng.integers(5, 40))
        t = rng.integers(-1, 5, size=n)
        if rare and r == 8:
            t[:3] = 5
        s = rng.random((n, 14))
        s[np.arange(n), np.maximum(t, 0)] += rng.random(n) * 1.2  # right more often than not
        y_true.append(t)
        y_score.append(s)
    return subjects, y_true, y_score


def _plain(subjects, y_true, y_score, resamples, seed):
    """The straightforward bootstrap: concatenate the drawn recordings, call the official scorer."""
    out = []
    for idx in bs.draws(subjects, resamples, seed):
        t = np.concatenate([y_true[i] for i in idx])
        s = np.concatenate([y_score[i] for i in idx])
        out.append(classification_report(t, s, top_k=1)["macro"]["f1"])
    return np.array(out)


def _counts(y_true, y_score):
    return bs.counts_from_predictions(y_true, [np.argmax(s, axis=1) for s in y_score])


def test_replicates_equal_a_plain_resampling_loop_with_the_same_draws():
    subjects, y_true, y_score = _example()
    fast = bs.replicates(_counts(y_true, y_score), subjects, resamples=300, seed=7)
    plain = _plain(subjects, y_true, y_score, 300, 7)
    assert np.array_equal(fast, plain)
    # the rare class is missing from some resamples: the supported-classes rule was exercised both ways
    has_rare = (bs.weights(bs.draws(subjects, 300, 7), len(subjects))[:, 8] > 0).mean()
    assert 0.2 < has_rare < 0.9


def test_several_runs_average_per_resample():
    subjects, y_true, _ = _example()
    rng = np.random.default_rng(11)
    runs = [[rng.random((len(t), 14)) for t in y_true] for _ in range(3)]
    counts = np.stack([_counts(y_true, s) for s in runs])
    fast = bs.replicates(counts, subjects, resamples=200, seed=1)
    plain = np.mean([_plain(subjects, y_true, s, 200, 1) for s in runs], axis=0)
    assert np.array_equal(fast, plain)


def test_full_sample_is_the_official_macro_f1_exactly():
    subjects, y_true, y_score = _example()
    counts = _counts(y_true, y_score)
    official = classification_report(np.concatenate(y_true), np.concatenate(y_score))["macro"]["f1"]
    assert bs.macro_f1(counts.sum(axis=0)) == official


def test_hand_computed_macro_f1():
    # class 0: tp 2, predicted 3, support 4 -> p 2/3, r 1/2, f1 4/7; class 1: tp 1, pred 2, support 1 -> 2/3
    # class 2: predicted once, no support -> left out (supported-classes rule)
    counts = np.zeros((3, 14), np.int64)
    counts[:, 0] = (2, 3, 4)
    counts[:, 1] = (1, 2, 1)
    counts[:, 2] = (0, 1, 0)
    assert bs.macro_f1(counts) == pytest.approx((4 / 7 + 2 / 3) / 2, abs=1e-15)


def test_draws_are_stratified_seeded_and_reproducible():
    subjects = np.array([2, 1, 2, 1, 1, 3])
    d = bs.draws(subjects, 50, seed=5)
    assert d.shape == (50, 6)
    assert np.array_equal(d, bs.draws(subjects, 50, seed=5)) and not np.array_equal(d, bs.draws(subjects, 50, 6))
    # every resample keeps each subject's number of recordings, drawn from that subject only
    assert np.array_equal(np.sort(subjects[d], axis=1), np.tile(np.sort(subjects), (50, 1)))
    w = bs.weights(d, 6)
    assert (w.sum(axis=1) == 6).all() and (w[:, 5] == 1).all()  # subject 3's only recording, always once


def test_paired_test():
    rng = np.random.default_rng(0)
    a = 0.6 + 0.01 * rng.standard_normal(1000)
    same = bs.paired_test(a, a)
    assert same == {"interval": [0.0, 0.0], "significant": False, "p_value": 1.0}
    shifted = bs.paired_test(a + 0.003, a)  # the same draws: the shift is the whole difference
    assert shifted["significant"] and shifted["interval"] == pytest.approx([0.003, 0.003]) and shifted["p_value"] == 0
    noisy = bs.paired_test(a, 0.6 + 0.01 * rng.standard_normal(1000))
    assert not noisy["significant"] and noisy["interval"][0] < 0 < noisy["interval"][1]
    with pytest.raises(bs.BootstrapError, match="equal 1-D"):
        bs.paired_test(a, a[:10])


def test_bad_input_is_named():
    with pytest.raises(bs.BootstrapError, match=r"shape \[runs, 2, 3, 14\]"):
        bs.replicates(np.zeros((3, 3, 14)), [1, 2])
    with pytest.raises(bs.BootstrapError, match="at least one recording"):
        bs.draws([], 10)
    with pytest.raises(bs.BootstrapError, match="positive integer"):
        bs.draws([1], 0)


def test_entry_counts_match_the_official_scorer_on_the_mini_dataset(sim_mini):
    rng = np.random.default_rng(0)
    preds = {k: rng.random((sim_mini[k].num_frames, 2, 14)).astype(np.float32) for k in sim_mini.keys}
    compact = compact_from_scores(preds, sim_mini)
    counts, subjects = bs.recording_counts(compact, sim_mini)
    assert counts.shape == (len(compact.keys), 3, 14) and sorted(set(subjects)) == [1, 2, 3, 4, 5, 6]
    official = score(compact.scores(sim_mini), sim_mini).summary()["top1_macro_f1"]
    assert bs.macro_f1(counts.sum(axis=0)) == official
    block = bs.bootstrap_block(counts, subjects, resamples=200)
    lo, hi = block["interval"]
    assert lo < official < hi and block["replicates"] == list(bs.replicates(counts, subjects, resamples=200))


def test_percentile_interval_is_the_central_level_interval():
    values = np.arange(101)  # integers: the percentiles are computed on floats
    assert bs.percentile_interval(values) == pytest.approx((2.5, 97.5))  # 95 % by default: 2.5 % in each tail
    assert bs.percentile_interval(values, 0.9) == pytest.approx((5.0, 95.0))
    lo, hi = bs.percentile_interval(np.array([0, 1]), 0.5)  # linear interpolation between the two
    assert (lo, hi) == (0.25, 0.75) and all(type(x) is float for x in (lo, hi))


def test_bootstrap_block_records_its_method_and_parameters():
    subjects, y_true, y_score = _example()
    counts = _counts(y_true, y_score)
    block = bs.bootstrap_block(counts, subjects, resamples=50, seed=7)
    rep = bs.replicates(counts, subjects, resamples=50, seed=7)
    assert block == {
        "method": "stratified-recordings/1",
        "metric": "top1_macro_f1",
        "strata": "test subject",
        "recordings": 10,
        "runs": 1,
        "resamples": 50,
        "seed": 7,
        "level": 0.95,
        "interval": list(bs.percentile_interval(rep)),
        "replicates": [float(x) for x in rep],
    }
    assert block["replicates"] != [float(x) for x in bs.replicates(counts, subjects, resamples=50)]  # seed 0
    three = bs.bootstrap_block(np.stack([counts, counts, counts]), subjects, resamples=50, seed=7)
    assert three["runs"] == 3 and three["replicates"] == pytest.approx(block["replicates"])  # mean of 3 equal runs


def test_paired_test_p_value_and_level():
    a = np.array([1.0, 2.0, 3.0, 4.0])
    b = np.array([2.0, 1.0, 1.0, 1.0])  # d = -1, 1, 2, 3: one of four at or below 0
    result = bs.paired_test(a, b)
    assert result["interval"] == pytest.approx([-0.85, 2.925]) and not result["significant"]
    assert result["p_value"] == 0.5  # 2 * min(1/4 at or below 0, 3/4 at or above)
    assert bs.paired_test(a, b, 0.5)["interval"] == pytest.approx([0.5, 2.25])
    with pytest.raises(bs.BootstrapError, match="equal 1-D"):
        bs.paired_test([], [])  # equal shapes and 1-D, but empty
    ints = bs.paired_test([1, 2, 3, 4], [2, 1, 1, 1])
    assert ints == bs.paired_test(a, b)
