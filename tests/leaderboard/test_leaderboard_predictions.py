"""The compact predictions format: top-3 reduction with the scorer's tie rule, exact re-scoring, coverage rules."""

from __future__ import annotations

import numpy as np
import pytest

from bimanual_bench.leaderboard import (
    FORMAT,
    SubmissionError,
    compact_from_scores,
    parse_compact,
    scores_from_top3,
    top3_from_scores,
)
from bimanual_bench.predictions import NO_ACTION
from bimanual_bench.scoring import score
from bimanual_bench.scoring.framewise import resolve_top_k, top1


def _random_scores(tiny, seed=0, ties=True):
    rng = np.random.default_rng(seed)
    out = {}
    for k in tiny.keys:
        n = tiny[k].num_frames
        s = rng.integers(0, 4, size=(n, 2, 14)) if ties else rng.random((n, 2, 14))
        out[k] = s.astype(np.float32)
    return out


def test_top3_reduction_keeps_the_scorers_ranking():
    rng = np.random.default_rng(1)
    scores = rng.integers(0, 3, size=(500, 14)).astype(np.float32)  # many ties
    top3 = top3_from_scores(scores)
    assert top3.dtype == np.uint8 and top3.shape == (500, 3)
    rebuilt = scores_from_top3(top3)
    assert np.array_equal(top1(rebuilt), top1(scores))
    for c in range(14):
        truth = np.full(500, c)
        assert np.array_equal(resolve_top_k(truth, scores, 3), resolve_top_k(truth, rebuilt, 3))
    assert np.array_equal(top3_from_scores(rebuilt), top3)
    assert (top3 == NO_ACTION).any()  # ties across the 3rd and 4th place happened, and scored alike


def test_top3_reduction_by_hand():
    scores = np.full((3, 14), -1.0, dtype=np.float32)
    scores[0, :5] = [5, 4, 3, 3, 0]  # 3rd place tied with the 4th: not safely in the top 3
    scores[1, :5] = [5, 4, 4, 4, 0]  # 2nd to 4th tied
    scores[2, :5] = [5, 4, 4, 3, 0]  # 2nd and 3rd tied, above the 4th: both safe
    assert top3_from_scores(scores).tolist() == [[0, 1, NO_ACTION], [0, NO_ACTION, NO_ACTION], [0, 1, 2]]
    assert scores_from_top3(np.array([[0, NO_ACTION, NO_ACTION]], np.uint8))[0].tolist() == [3.0] + [0.0] * 13


def test_compact_scores_exactly_like_the_full_scores(tiny):
    preds = _random_scores(tiny)
    compact = compact_from_scores(preds, tiny)
    labelled = sum(int((tiny[k].labels >= 0).any(axis=0).sum()) for k in tiny.keys)
    assert len(compact) == labelled < sum(tiny[k].num_frames for k in tiny.keys)
    assert compact.top3.dtype == np.uint8 and compact.frame.dtype == np.uint32 and compact.recording.dtype == np.uint16
    assert score(compact.scores(tiny), tiny).to_dict() == score(preds, tiny).to_dict()


def test_rows_in_any_order_and_unlabelled_rows_are_accepted(tiny):
    preds = _random_scores(tiny, seed=3)
    canonical = compact_from_scores(preds, tiny)
    keys = list(tiny.keys)[::-1]
    rows_r, rows_f, rows_s = [], [], []
    for i, k in enumerate(keys):
        n = tiny[k].num_frames
        rows_r.append(np.full(n, i, np.uint16))
        rows_f.append(np.arange(n, dtype=np.uint32))
        rows_s.append(preds[k].astype(np.float16))
    perm = np.random.default_rng(0).permutation(sum(len(f) for f in rows_f))
    arrays = {
        "format": np.array(FORMAT),
        "dataset": np.array(tiny.id),
        "content_hash": np.array(tiny.content_hash),
        "keys": np.array(keys),
        "recording": np.concatenate(rows_r)[perm],
        "frame": np.concatenate(rows_f)[perm],
        "scores": np.concatenate(rows_s)[perm],
    }
    parsed = parse_compact(arrays, tiny)
    assert parsed.keys == canonical.keys
    assert np.array_equal(parsed.frame, canonical.frame) and np.array_equal(parsed.recording, canonical.recording)
    assert np.array_equal(parsed.top3, canonical.top3)  # integer scores are exact in float16


def test_partly_covered_recording_is_named(tiny):
    arrays = {k: v for k, v in compact_from_scores(_random_scores(tiny), tiny).arrays().items()}
    keep = np.ones(len(arrays["frame"]), dtype=bool)
    keep[np.flatnonzero(arrays["recording"] == 2)[1]] = False
    arrays = {k: (v[keep] if v.ndim and len(v) == len(keep) else v) for k, v in arrays.items()}
    with pytest.raises(SubmissionError, match=r"labelled frame\(s\) have no predictions"):
        parse_compact(arrays, tiny)


@pytest.mark.parametrize(
    "change, message",
    [
        (lambda a: a.update(frame=a["frame"] + np.uint32(1000)), "out of range"),
        (lambda a: a["top3"].__setitem__((0, 0), [1, 1, 2]), "repeat an action"),
        (lambda a: a.update(keys=np.array(["subject_9/task_1_k_cooking/take_0", *a["keys"][1:]])), "not a recording"),
        (lambda a: a.update(format=np.array("bimanual-bench-submission/9")), "not supported"),
        (lambda a: a.update(extra=np.zeros(1)), "unknown array"),
        (lambda a: a.pop("frame"), "missing array"),
        (lambda a: a.update(dataset=np.array("bimacs-sim-v1")), "not 'tiny-test'"),
    ],
)
def test_malformed_arrays_are_rejected(tiny, change, message):
    arrays = {k: v.copy() for k, v in compact_from_scores(_random_scores(tiny), tiny).arrays().items()}
    change(arrays)
    with pytest.raises(SubmissionError, match=message):
        parse_compact(arrays, tiny)


@pytest.mark.parametrize("top3", [[1, 2, 2], [2, 1, 2], [2, 2, 1]], ids=["2nd-3rd", "1st-3rd", "1st-2nd"])
def test_a_repeat_in_any_two_top3_places_is_named(tiny, top3):
    """Every pair of places is checked: 1st and 2nd, 1st and 3rd, 2nd and 3rd; the error names the row."""
    arrays = {k: v.copy() for k, v in compact_from_scores(_random_scores(tiny), tiny).arrays().items()}
    arrays["top3"][5, 1] = top3  # the left hand of row 5
    key, frame = arrays["keys"][arrays["recording"][5]], int(arrays["frame"][5])
    with pytest.raises(SubmissionError, match=rf"top-3 action ids of frame {frame} of {key} repeat an action$"):
        parse_compact(arrays, tiny)


@pytest.mark.parametrize("position", [0, -1], ids=["next-recording-frame-0", "past-the-last"])
def test_a_frame_equal_to_the_recording_length_is_out_of_range(tiny, position):
    """``frame == num_frames`` is one past the end: refused, not read as frame 0 of the next recording (here the
    next recording's frame 0 is left out of the file, so the alias would cover it) nor an IndexError past the last."""
    arrays = {k: v.copy() for k, v in compact_from_scores(_random_scores(tiny), tiny).arrays().items()}
    keys = [str(k) for k in arrays["keys"]]
    key = tiny.keys[position]
    n = tiny[key].num_frames
    keep = np.ones(len(arrays["frame"]), dtype=bool)
    if position == 0:  # drop the next recording's frame 0
        keep &= ~((arrays["recording"] == keys.index(tiny.keys[1])) & (arrays["frame"] == 0))
    rows = {k: v[keep] for k, v in arrays.items() if k in ("recording", "frame", "top3")}
    arrays.update(
        recording=np.append(rows["recording"], np.uint16(keys.index(key))),
        frame=np.append(rows["frame"], np.uint32(n)),
        top3=np.concatenate([rows["top3"], np.array([[[0, 1, 2], [0, 1, 2]]], dtype=np.uint8)]),
    )
    row = len(arrays["frame"]) - 1
    message = rf"row {row}: frame {n} of {key} is out of range \(the recording has {n} frames\)"
    with pytest.raises(SubmissionError, match=message):
        parse_compact(arrays, tiny)
