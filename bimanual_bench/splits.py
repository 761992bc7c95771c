"""The fixed leave-one-subject-out splits (part of every dataset id: they never change without a new version).

Fold ``k`` (1..6) tests on every recording of subject ``k``; of the other five subjects, take 7 of every task is the
validation set (the paper's "1 out of the 10 repetitions for each task", used only for model selection) and the rest
is the training set.
"""

from __future__ import annotations

import numbers
import operator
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


def parse_folds(folds: str | Iterable[int]) -> tuple[int, ...]:
    """Fold numbers, sorted, from ``"1-6"``, ``"1,3"``, ``"2"``, a mix (``"1-3,5"``) or an iterable of ints: the one
    reader of every ``--folds`` option and ``folds=`` argument.

    A fold given twice (``"1,1"``, ``"1-3,2"``) is an error naming it, as are unknown folds, malformed items and an
    empty list: a :class:`SplitError` that quotes the list.
    """
    if isinstance(folds, str):
        values: list[int] = []
        for part in folds.split(","):
            part = part.strip()
            lo, sep, hi = part.partition("-")
            try:
                a, b = (int(lo), int(hi)) if sep else (int(part), int(part))
            except ValueError:
                a, b = 1, 0
            if b < a:
                raise SplitError(
                    f"bad fold list {folds!r}: {part!r} is not a fold number or a range a-b with a <= b"
                    + (" (an empty item)" if not part else "")
                    + f"; expected e.g. '1-6', '1,3' or '2' (folds {FOLDS[0]}..{FOLDS[-1]})"
                )
            values.extend(range(a, b + 1) if a in FOLDS and b in FOLDS else (a, b))  # (a, b): one is unknown
    else:
        values = list(folds)
    seen: set[int] = set()
    for f in values:
        try:
            known = not isinstance(f, bool) and operator.index(f) in FOLDS  # numpy integers too
        except TypeError:
            known = False
        if not known:
            raise SplitError(
                f"unknown fold {f!r} in {_quoted(folds)}: there is no fold {f!r}; folds are {FOLDS[0]}..{FOLDS[-1]} "
                "(the test subject's number)"
            )
        f = operator.index(f)
        if f in seen:
            raise SplitError(f"fold list {_quoted(folds)}: fold {f} is given twice")
        seen.add(f)
    if not values:
        raise SplitError("no folds given")
    return tuple(sorted(seen))


def _quoted(folds) -> str:
    return repr(folds) if isinstance(folds, str) else repr(list(folds))


def make_fold(keys: Iterable[str], fold: int) -> Fold:
    """Split recording keys for ``fold``; checks that the three splits are apart as the protocol demands."""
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
    test_subjects = {parse_key(k)[0] for k in result.test}
    if not test_subjects <= {fold}:
        raise SplitError(f"fold {fold}: test holds other subjects {sorted(test_subjects)}")
    for key in result.train:
        subject, _, take = parse_key(key)
        if subject == fold or take == VALIDATION_TAKE:
            raise SplitError(f"fold {fold}: training set holds the test subject or a validation take ({key})")
    return check_disjoint(result)


def check_disjoint(fold: Fold) -> Fold:
    """``fold`` if its splits are apart (no recording in two of them; above all, none of the test subject's is
    trained or validated on), else a :class:`SplitError` naming one recording: every trainer checks the fold it is
    given (a hand-made one too)."""
    for a, b in (("train", "test"), ("validation", "test"), ("train", "validation")):
        both = set(fold.split(a)) & set(fold.split(b))
        if both:
            raise SplitError(f"fold {fold.fold}: {min(both)} is in both {a} and {b}")
    return fold
