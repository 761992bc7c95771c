"""The fixed leave-one-subject-out folds."""

from __future__ import annotations

import pytest

from bimanual_bench import vocab
from bimanual_bench.splits import FOLDS, SplitError, make_fold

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
    assert list(f.train) == [k for k in ALL_KEYS if k in set(f.train)]


@pytest.mark.parametrize("bad", [0, 7, "1", True, 1.0])
def test_unknown_fold(bad):
    with pytest.raises(SplitError, match="unknown fold"):
        make_fold(ALL_KEYS, bad)


def test_unknown_split_name():
    with pytest.raises(SplitError, match="unknown split"):
        make_fold(ALL_KEYS, 1).split("val")
