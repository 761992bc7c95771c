"""The scorer's smaller public parts, each against a hand-computed value or an independent implementation: the
one-sequence Levenshtein distance, Table I's agreement figures, ``recording_scores`` (the figures of any recordings,
e.g. a validation take) and the corruptions' table."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
import reference_scoring as ref
from builders import tiny_dataset

from bimanual_bench import registry
from bimanual_bench.predictions import PredictionsError
from bimanual_bench.scoring import recording_scores, score
from bimanual_bench.scoring.report import PAPER_TABLE_I_F1, table_i_agreement
from bimanual_bench.scoring.robustness_cli import corruptions_table
from bimanual_bench.scoring.segmental import _levenshtein


@pytest.mark.parametrize(
    "a, b, distance",
    [
        ("kitten", "sitting", 3),
        ("sitting", "kitten", 3),
        ("", "abc", 3),
        ("abc", "", 3),
        ("", "", 0),
        ("abc", "abc", 0),
        ("abcd", "bcda", 2),
        ("a", "b", 1),
        ("ab", "ba", 2),
        ("flaw", "lawn", 2),
    ],
)
def test_levenshtein_of_hand_computed_pairs(a, b, distance):
    assert _levenshtein(np.array([ord(c) for c in a]), np.array([ord(c) for c in b])) == distance


def test_levenshtein_equals_the_reference_on_random_sequences():
    rng = np.random.default_rng(7)
    for _ in range(300):
        a = rng.integers(0, 4, size=int(rng.integers(0, 12)))
        b = rng.integers(0, 4, size=int(rng.integers(0, 12)))
        assert _levenshtein(a, b) == ref._levenshtein(a.tolist(), b.tolist()), (a, b)


def _report(top1: dict[str, tuple[float, int]], top3: dict[str, tuple[float, int]]):
    """A stand-in Report: per class (F1, support) of top-1 and top-3."""

    def part(values):
        return {"per_class": {c: {"f1": f, "support": n} for c, (f, n) in values.items()}}

    return SimpleNamespace(top1=part(top1), top3=part(top3))


def test_table_i_agreement_by_hand():
    """Three classes with support, the rest without (they are left out): Pearson and mean absolute difference."""
    classes = list(PAPER_TABLE_I_F1)
    top1 = {c: (0.0, 0) for c in classes}
    top3 = {c: (0.0, 0) for c in classes}
    # idle 0.78, approach 0.35, hold 0.72 in the paper's top-1; 0.96, 0.86, 0.90 in its top-3
    top1.update(idle=(0.88, 10), approach=(0.45, 5), hold=(0.82, 7))  # the paper's + 0.10: r = 1, mad = 0.10
    top3.update(idle=(0.90, 10), approach=(0.86, 5), hold=(0.96, 7))  # idle and hold swapped
    out = table_i_agreement(_report(top1, top3))
    assert out["top1_classes"] == 3 and out["top3_classes"] == 3
    assert out["top1_pearson"] == pytest.approx(1.0) and out["top1_mad"] == pytest.approx(0.10)
    ours, paper = np.array([0.90, 0.86, 0.96]), np.array([0.96, 0.86, 0.90])
    d_ours, d_paper = ours - ours.mean(), paper - paper.mean()
    r = (d_ours * d_paper).sum() / np.sqrt((d_ours**2).sum() * (d_paper**2).sum())
    assert out["top3_pearson"] == pytest.approx(r) and 0 < r < 0.5
    assert out["top3_mad"] == pytest.approx((0.06 + 0.0 + 0.06) / 3)


def test_table_i_agreement_with_one_or_no_class_has_no_correlation():
    classes = list(PAPER_TABLE_I_F1)
    one = {c: (0.5, 1 if c == "idle" else 0) for c in classes}
    out = table_i_agreement(_report(one, {c: (0.5, 0) for c in classes}))
    assert np.isnan(out["top1_pearson"]) and out["top1_mad"] == pytest.approx(abs(0.5 - 0.78))
    assert out["top1_classes"] == 1
    assert np.isnan(out["top3_pearson"]) and np.isnan(out["top3_mad"]) and out["top3_classes"] == 0
    # two classes are the fewest with a correlation: +-1 (idle 0.78 > approach 0.35 in the paper's top-1)
    two = {c: ((0.9 if c == "idle" else 0.1), 1 if c in ("idle", "approach") else 0) for c in classes}
    reversed_two = {c: ((0.1 if c == "idle" else 0.9), n) for c, (_, n) in two.items()}
    assert table_i_agreement(_report(two, two))["top1_pearson"] == pytest.approx(1.0)
    assert table_i_agreement(_report(reversed_two, two))["top1_pearson"] == pytest.approx(-1.0)


@pytest.fixture(scope="module")
def scored():
    ds = tiny_dataset()
    rng = np.random.default_rng(3)
    preds = {k: rng.random((ds[k].num_frames, 2, 14)).astype(np.float32) for k in ds.keys}
    return ds, preds


@pytest.mark.parametrize("fold", [1, 4])
def test_recording_scores_of_a_fold_equal_the_scorers_figures_of_that_fold(scored, fold):
    ds, preds = scored
    keys = ds.fold(fold).test
    got = recording_scores(preds, ds, keys)
    report = score({k: preds[k] for k in keys}, ds, folds=[fold])  # the scorer takes exactly the fold's test set
    assert set(got) == {"top1_macro_f1", "top3_macro_f1", "f1@10", "f1@25", "f1@50"}
    assert got["top1_macro_f1"] == pytest.approx(report.top1["macro"]["f1"], abs=1e-12)
    assert got["top3_macro_f1"] == pytest.approx(report.top3["macro"]["f1"], abs=1e-12)
    for k in ("f1@10", "f1@25", "f1@50"):
        assert got[k] == pytest.approx(report.segmental["per-sequence"][k], abs=1e-12)
    # and the independent reference scorer's
    assert got["top1_macro_f1"] == pytest.approx(ref.macro_f1(ds, preds, keys, 1), abs=1e-12)
    assert got["top3_macro_f1"] == pytest.approx(ref.macro_f1(ds, preds, keys, 3), abs=1e-12)


def test_recording_scores_of_any_recordings_a_part_of_a_fold(scored):
    """Two recordings that are no fold's whole test set: the reference scorer over exactly those."""
    ds, preds = scored
    keys = list(ds.fold(2).test)[:2]
    got = recording_scores(preds, ds, keys)
    assert got["top1_macro_f1"] == pytest.approx(ref.macro_f1(ds, preds, keys, 1), abs=1e-12)
    seq = ref.segmental(ds, preds, keys)["per-sequence"]
    assert got["f1@50"] == pytest.approx(seq["f1@50"], abs=1e-12)


def test_recording_scores_refuse_missing_or_misshapen_predictions(scored):
    ds, preds = scored
    keys = list(ds.fold(2).test)
    partial = {k: v for k, v in preds.items() if k != keys[1]}
    with pytest.raises(PredictionsError, match=rf"no predictions for 1 recording\(s\), e\.g\. '{keys[1]}'"):
        recording_scores(partial, ds, keys)
    bad = dict(preds)
    bad[keys[0]] = preds[keys[0]][:, :, :13]
    n = ds[keys[0]].num_frames
    with pytest.raises(
        PredictionsError, match=rf"{keys[0]}: predictions of shape \({n}, 2, 13\), expected \({n}, 2, 14\)"
    ):
        recording_scores(bad, ds, keys)
    short = dict(preds)
    short[keys[0]] = preds[keys[0]][:-1]
    with pytest.raises(PredictionsError, match=rf"expected \({n}, 2, 14\)"):
        recording_scores(short, ds, keys)


def test_the_corruptions_table_lists_every_corruption_with_its_registry_values():
    lines = corruptions_table().splitlines()
    header = [cell.strip() for cell in lines[0].split("|")[1:-1]]
    assert header == ["corruption", "raises", "rule", "levels s1..s5", "failure"]
    body = [[cell.strip() for cell in line.split("|")[1:-1]] for line in lines[2:]]
    assert len(body) == len(registry.CORRUPTIONS)
    rules = {"scale": "x level", "toward_one": "f + level (1 - f)", "value": "= level"}
    for row, spec in zip(body, registry.CORRUPTIONS.values()):
        assert row[0] == spec.name + (" (validation)" if spec.validation else "")
        assert row[1] == ", ".join(f"`{t}`" for t in spec.terms)
        assert row[2] == rules[spec.rule]
        assert row[3] == " / ".join(f"{v:g}" for v in spec.levels) and row[3].count(" / ") == 4
        assert row[4] == spec.description
    assert body[0][:4] == ["depth-jitter", "`jitter_mm`", "x level", "1.5 / 2 / 3 / 4 / 6"]
    assert sum(r[0].endswith("(validation)") for r in body) == 2
