"""The fixed leave-one-subject-out splits (part of every dataset id: they never change without a new version).

Fold ``k`` (1..6) tests on every recording of subject ``k``; of the other five subjects, take 7 of every task is the
validation set (the paper's "1 out of the 10 repetitions for each task", used only for model selection) and the rest
is the training set.
"""

from __future__ import annotations

import numbers
from collections.abc import Iterable
from dataclasses import dataclass

from .errors import BimanualBenchError
from .recording import parse_key

FOLDS: tuple[int, ...] = (1, 2, 3, 4, 5, 6)
VALIDATION_TAKE: int = 7
SPLITS: tuple[str, ...] = ("train", "validation", "test")


class SplitError(BimanualBenchError, ValueError):
    """An unknown fold or split name."""


@dataclass(frozen=True)
class Fold:
    """The recording keys of one fold's three splits, each in the dataset's order."""

    fold: int
    train: tuple[str, ...]
    validation: tuple[str, ...]
    test: tuple[str, ...]

    def split(self, name: str) -> tuple[str, ...]:
        if name not in SPLITS:
            raise SplitError(f"unknown split {name!r}; expected one of {list(SPLITS)}")
        return getattr(self, name)


def check_fold(fold: int) -> int:
    """``fold`` as a Python int in 1..6 (NumPy integers accepted), or a :class:`SplitError`."""
    if isinstance(fold, bool) or not isinstance(fold, numbers.Integral) or int(fold) not in FOLDS:
        raise SplitError(f"unknown fold {fold!r}; expected one of {list(FOLDS)} (the test subject's number)")
    return int(fold)


def make_fold(keys: Iterable[str], fold: int) -> Fold:
    """Split recording keys for ``fold``; asserts that the three splits are disjoint as the protocol demands."""
    fold = check_fold(fold)
    train, validation, test = [], [], []
    for key in keys:
        subject, _, take = parse_key(key)
        if subject == fold:
            test.append(key)
        elif take == VALIDATION_TAKE:
            validation.append(key)
        else:
            train.append(key)
    result = Fold(fold, tuple(train), tuple(validation), tuple(test))
    _assert_disjoint(result)
    return result


def _assert_disjoint(f: Fold) -> None:
    test_subjects = {parse_key(k)[0] for k in f.test}
    assert test_subjects <= {f.fold}, f"fold {f.fold}: test holds other subjects {test_subjects}"
    for key in f.train:
        subject, _, take = parse_key(key)
        assert subject != f.fold, f"fold {f.fold}: training set holds the test subject ({key})"
        assert take != VALIDATION_TAKE, f"fold {f.fold}: training set holds a validation take ({key})"
    assert not set(f.train) & set(f.validation), f"fold {f.fold}: train and validation overlap"
    assert not (set(f.train) | set(f.validation)) & set(f.test), f"fold {f.fold}: test overlaps train/validation"
