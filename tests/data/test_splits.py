"""The fixed leave-one-subject-out folds."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from bimanual_bench import vocab
from bimanual_bench.splits import FOLDS, SplitError, check_disjoint, make_fold, parse_folds

ALL_KEYS = [f"{s}/{t}/{k}" for s in vocab.SUBJECTS for t in vocab.TASKS for k in vocab.TAKES]


@pytest.mark.parametrize("fold", FOLDS)
def test_folds_are_disjoint_and_complete(fold):
    f = make_fold(ALL_KEYS, fold)
    assert len(f.test) == 90 and len(f.validation) == 5 * 9 and len(f.train) == 5 * 9 * 9
    assert {k.split("/")[0] for k in f.test} == {f"subject_{fold}"}
    assert all(k.endswith("take_7") for k in f.validation)
    assert not any(k.endswith("take_7") or k.startswith(f"subject_{fold}/") for k in f.train)
    assert sorted(f.train + f.validation + f.test) == sorted(ALL_KEYS)
    assert not set(f.train) & set(f.validation) and not set(f.train) & set(f.test)


def test_fold_keeps_dataset_order():
    f = make_fold(ALL_KEYS, 2)
    assert f.fold == 2
    assert list(f.train) == [k for k in ALL_KEYS if k in set(f.train)]


@pytest.mark.parametrize("bad", [0, 7, "1", True, 1.0])
def test_unknown_fold(bad):
    with pytest.raises(SplitError, match="unknown fold"):
        make_fold(ALL_KEYS, bad)


def test_unknown_split_name():
    with pytest.raises(SplitError, match="unknown split"):
        make_fold(ALL_KEYS, 1).split("val")


def test_a_fold_whose_splits_overlap_is_refused_even_under_python_O():
    """The protocol's separation is an error, not an ``assert`` (which ``python -O`` removes)."""
    good = make_fold(ALL_KEYS, 3)
    assert check_disjoint(good) is good
    leaked = dataclasses.replace(good, train=good.train + good.test[:1])
    with pytest.raises(SplitError, match=f"{good.test[0]} is in both train and test"):
        check_disjoint(leaked)
    with pytest.raises(SplitError, match="in both validation and test"):
        check_disjoint(dataclasses.replace(good, validation=good.test[1:2]))


@pytest.mark.parametrize(
    ("text", "folds"),
    [("1-6", FOLDS), ("3,1", (1, 3)), (" 2 ", (2,)), ("1-2,5", (1, 2, 5)), ([2, 1], (1, 2)), (np.arange(4, 6), (4, 5))],
)
def test_parse_folds(text, folds):
    assert parse_folds(text) == folds


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("1,1", "fold 1 is given twice"),
        ("1-3,2", "fold 2 is given twice"),
        ([4, 4], "fold 4 is given twice"),
        ("7", "unknown fold 7"),
        ("1-100000000000", "unknown fold 100000000000"),  # refused before a range of that length is built
        ("a", "'a' is not a fold number"),
        ("1,,2", "an empty item"),
        ("3-1", "'3-1' is not a fold number or a range"),
        ("-1-3", "'-1-3' is not a fold number or a range"),  # split at the first '-': '' and '1-3', a bad item
        ([], "no folds given"),
        ([True], "unknown fold True"),
    ],
)
def test_parse_folds_refuses_duplicates_and_bad_items(text, message):
    with pytest.raises(SplitError, match=message):
        parse_folds(text)


def test_a_fold_that_is_no_integer_is_unknown_and_the_list_is_quoted_as_given():
    with pytest.raises(SplitError, match=r"^unknown fold 'x' in \['x'\]: there is no fold 'x'; folds are 1\.\.6 "):
        parse_folds(["x"])
    with pytest.raises(SplitError, match=r"^unknown fold 9 in '1,9': "):
        parse_folds("1,9")
    with pytest.raises(SplitError, match=r"^fold list \[2, 2\]: fold 2 is given twice$"):
        parse_folds((2, 2))
