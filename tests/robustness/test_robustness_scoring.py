"""The robustness track's metrics and predictions file (issue 27): CE and mCE against hand-computed values, the
cells scored as the official scorer scores, and a file that names what is wrong with it."""

from __future__ import annotations

import io

import numpy as np
import pytest

from bimanual_bench import load_dataset
from bimanual_bench import robustness as rb
from bimanual_bench.registry import CORRUPTIONS, SEVERITIES, TEST_CORRUPTIONS, VALIDATION_CORRUPTIONS
from bimanual_bench.scoring import score
from bimanual_bench.scoring.report import PredictionsError
from bimanual_bench.scoring.robustness import ALL_CELLS, CLEAN, cell_name, cell_scores, corruption_errors

MINI = "bimacs-sim-mini-v2"


def _cells(clean: float, per: dict[str, list[float]]) -> dict:
    out = {CLEAN: {"top1_macro_f1": clean, "f1@50": 0.0}}
    for c in CORRUPTIONS:
        for s, v in zip(SEVERITIES, per[c]):
            out[cell_name(c, s)] = {"top1_macro_f1": v, "f1@50": 0.0}
    return out


def test_ce_and_mce_by_hand():
    ref_f1 = [0.7, 0.6, 0.5, 0.4, 0.3]  # sum(1 - f) = 2.5; clean 0.8: sum(0.8 - f) = 1.5
    ent_f1 = [0.6, 0.5, 0.4, 0.3, 0.2]  # sum(1 - f) = 3.0 -> CE 1.2; clean 0.7: sum(0.7 - f) = 1.5 -> rCE 1.0
    better = [0.8, 0.7, 0.6, 0.5, 0.4]  # sum(1 - f) = 2.0 -> CE 0.8; sum(0.7 - f) = 0.5 -> rCE 1/3
    ref = _cells(0.8, {c: ref_f1 for c in CORRUPTIONS})
    per = {c: ent_f1 for c in CORRUPTIONS}
    per[TEST_CORRUPTIONS[0]] = better
    per[VALIDATION_CORRUPTIONS[0]] = better
    errs = corruption_errors(_cells(0.7, per), ref)
    assert errs["per_corruption"][TEST_CORRUPTIONS[1]]["ce"] == pytest.approx(1.2)
    assert errs["per_corruption"][TEST_CORRUPTIONS[1]]["relative_ce"] == pytest.approx(1.0)
    assert errs["per_corruption"][TEST_CORRUPTIONS[0]]["ce"] == pytest.approx(0.8)
    assert errs["per_corruption"][TEST_CORRUPTIONS[0]]["relative_ce"] == pytest.approx(1 / 3)
    assert errs["mce"] == pytest.approx(100 * (0.8 + 7 * 1.2) / 8)
    assert errs["relative_mce"] == pytest.approx(100 * (1 / 3 + 7 * 1.0) / 8)
    assert errs["validation_mce"] == pytest.approx(100 * (0.8 + 1.2) / 2)  # apart from the test corruptions
    assert corruption_errors(ref, ref)["mce"] == pytest.approx(100.0)


def test_a_normaliser_that_does_not_degrade_leaves_relative_ce_undefined():
    flat = _cells(0.5, {c: [0.5] * 5 for c in CORRUPTIONS})
    errs = corruption_errors(_cells(0.6, {c: [0.4] * 5 for c in CORRUPTIONS}), flat)
    assert errs["relative_mce"] is None and errs["mce"] == pytest.approx(120.0)


def test_missing_cells_are_named():
    ref = _cells(0.8, {c: [0.5] * 5 for c in CORRUPTIONS})
    partial = dict(ref)
    del partial["lost-hands/s4"]
    with pytest.raises(Exception, match="lack 1 cell.*lost-hands/s4"):
        corruption_errors(partial, ref)


@pytest.fixture(scope="module")
def mini():
    return load_dataset(MINI, progress=False)


def _random_scores(dataset, seed=0):
    rng = np.random.default_rng(seed)
    return {k: rng.random((dataset[k].num_frames, 2, 14)).astype(np.float32) for k in dataset.keys}


def test_cell_scores_equal_the_official_scorers(mini):
    preds = _random_scores(mini)
    for k in list(preds)[::3]:  # long runs of one action, so that segments are more than noise
        preds[k][:, :, 3] += 2.0
    report = score(preds, mini)
    rp = rb.from_predictions(preds, mini)
    mine = cell_scores(mini, rp.top1(CLEAN))
    assert mine["top1_macro_f1"] == pytest.approx(report.top1["macro"]["f1"], abs=1e-12)
    assert mine["f1@50"] == pytest.approx(report.segmental["per-sequence"]["f1@50"], abs=1e-12)


def test_the_file_round_trips_and_merges(mini, tmp_path):
    clean = rb.from_predictions(_random_scores(mini, 1), mini)
    path = rb.save(rb.cell_file(tmp_path, CLEAN), clean)
    assert path.name == "clean.npz" and rb.cell_file(tmp_path, "lost-hands/s2").name == "lost-hands_s2.npz"
    back = rb.load(path)
    rb.check_base(back, mini, where="test")
    assert back.cells[CLEAN][0] == mini.content_hash
    np.testing.assert_array_equal(back.cells[CLEAN][1], clean.cells[CLEAN][1])
    other = rb.RobustnessPredictions(
        clean.dataset,
        clean.content_hash,
        clean.keys,
        clean.num_frames,
        {"lost-hands/s2": ("f" * 64, back.cells[CLEAN][1])},
    )
    rb.save(rb.cell_file(tmp_path, "lost-hands/s2"), other)
    merged = rb.load_folder(tmp_path)
    assert list(merged.cells) == [CLEAN, "lost-hands/s2"]
    with pytest.raises(rb.RobustnessError, match="cell clean given twice"):
        rb.merge([clean, back])


def _tampered(rp, **change) -> bytes:
    arrays = rp.arrays()
    arrays.update(change)
    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays)
    return buf.getvalue()


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"format": np.array("other/1")}, "format 'other/1'"),
        ({"top1": None}, "'top1' is int16 .*, expected uint8"),
        ({"top1": "high"}, "action ids above 13"),
        ({"cells": np.array(["lost-hands/s9"])}, "unknown robustness cell 'lost-hands/s9'"),
        ({"num_frames": "short"}, "'top1' is uint8 .*, expected uint8 \\(1, \\d+, 2\\)"),
        ({"extra": np.zeros(2)}, "unexpected \\['extra'\\]"),
    ],
)
def test_a_bad_file_is_refused_naming_the_field(mini, tmp_path, change, message):
    rp = rb.from_predictions(_random_scores(mini, 2), mini)
    top1 = rp.arrays()["top1"]
    if change.get("top1") is None and "top1" in change:
        change["top1"] = top1.astype(np.int16)
    elif change.get("top1") == "high":
        t = top1.copy()
        t[0, 5, 1] = 14
        change["top1"] = t
    if change.get("num_frames") == "short":
        n = rp.arrays()["num_frames"].copy()
        n[0] -= 1
        change["num_frames"] = n
    path = tmp_path / "bad.npz"
    path.write_bytes(_tampered(rp, **change))
    with pytest.raises(rb.RobustnessError, match=message) as info:
        rb.load(path)
    assert str(path) in str(info.value)


def test_a_file_of_another_dataset_is_refused(mini, tmp_path):
    rp = rb.from_predictions(_random_scores(mini, 3), mini)
    fake = rb.RobustnessPredictions(rp.dataset, "0" * 64, rp.keys, rp.num_frames, rp.cells)
    with pytest.raises(rb.RobustnessError, match="content_hash 0000000000000000… is not bimacs-sim-mini-v2's"):
        rb.check_base(fake, mini, where="x.npz")
    with pytest.raises(rb.RobustnessError, match="no predictions for recording"):
        rb.from_predictions({}, mini)


def test_every_cell_is_named_once():
    assert len(ALL_CELLS) == 1 + 10 * 5 and len(set(ALL_CELLS)) == len(ALL_CELLS) and ALL_CELLS[0] == CLEAN


def test_a_cell_is_named_only_for_a_known_corruption_and_severity():
    assert cell_name("camera-tilt", 5) == "camera-tilt/s5" and cell_name("depth-jitter", 1) == "depth-jitter/s1"
    with pytest.raises(PredictionsError, match="unknown corruption 'blur'"):
        cell_name("blur", 1)
    for severity in (0, 6):
        with pytest.raises(PredictionsError, match=f"severity must be one of \\[1, 2, 3, 4, 5\\], got {severity}"):
            cell_name("camera-tilt", severity)
