"""Ground-truth action labels: the key-frame arrays of ``bimacs_rgbd_data_ground_truth`` and per-frame labels.

A ground-truth file is ``{"right_hand": [...], "left_hand": [...]}`` (the subject's own hands). Each array is
``[k0, a0, k1, a1, ..., kn]``: key frames ``k`` at even positions, strictly increasing from 0; at odd positions an
action id 0..13 (:data:`bimanual_bench.vocab.ACTIONS`) or ``null`` ("no action associated"). Segment ``i`` covers
frames ``[k_i, k_{i+1})``.

The off-by-one: the labelling tool writes the last key frame as frameCount − 1, not frameCount. So decoding expands
the segments, gives frame ``k_n`` the last segment's label, and checks ``k_n + 1`` against the recording's frame
count (a mismatch is a data error, reported, never hidden).

Examples from the dataset's manual:

>>> decode_labels([0, 0, 1015], 1016).tolist() == [0] * 1016
True
>>> labels = decode_labels([0, 0, 500, 5, 1015], 1016)
>>> int(labels[499]), int(labels[500]), int(labels[1015])
(0, 5, 5)
>>> encode_labels(labels)
[0, 0, 500, 5, 1015]
"""

from __future__ import annotations

import json
import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from .. import vocab
from ..vocab import NUM_ACTIONS
from .jsonfiles import KIND_BAD_VALUE, KIND_MISSING_FIELD, KIND_WRONG_TYPE, kit_error, load_json, write_text

UNLABELLED = -1
"""The per-frame label of a frame whose segment carries ``null``."""


def _is_int(x: object) -> bool:
    return isinstance(x, int) and not isinstance(x, bool)


def validate_keyframes(
    keyframes: Sequence,
    *,
    num_frames: int | None = None,
    file: str | os.PathLike | None = None,
    hand: str | None = None,
) -> None:
    """Check one hand's key-frame array; raise :class:`KitFormatError` naming the file and hand if it is bad.

    With ``num_frames``, also check that the last key frame is ``num_frames - 1``.
    """

    def fail(message: str, kind: str = KIND_BAD_VALUE) -> None:
        raise kit_error(kind, message, file=file, field=hand)

    if not isinstance(keyframes, (list, tuple)):
        fail(f"expected a key-frame array [k0, a0, k1, ..., kn], got {type(keyframes).__name__}", KIND_WRONG_TYPE)
    n = len(keyframes)
    if n % 2 == 0:
        fail(f"expected an odd-length array [k0, a0, k1, a1, ..., kn], got an array of even length {n}")
    if n < 3:
        fail(f"array too short: expected at least [k0, a0, k1] (3 entries), got {n}")
    keys = keyframes[0::2]
    for i, k in enumerate(keys):
        if not _is_int(k):
            fail(f"key frame at position {2 * i} is {k!r}; expected an integer frame number", KIND_WRONG_TYPE)
    if keys[0] != 0:
        fail(f"first key frame is {keys[0]}; expected 0")
    for i in range(1, len(keys)):
        if keys[i] <= keys[i - 1]:
            fail(
                f"key frames must strictly increase, but position {2 * i - 2} is {keys[i - 1]} "
                f"and position {2 * i} is {keys[i]}"
            )
    for i, a in enumerate(keyframes[1::2]):
        if a is None:
            continue
        if not _is_int(a) or not 0 <= a < NUM_ACTIONS:
            fail(
                f"action id at position {2 * i + 1} is {a!r}; expected an integer 0..{NUM_ACTIONS - 1} or null",
                KIND_BAD_VALUE if _is_int(a) else KIND_WRONG_TYPE,
            )
    if num_frames is not None and keys[-1] + 1 != num_frames:
        fail(
            f"last key frame is {keys[-1]}, so the labels cover {keys[-1] + 1} frames; the recording has "
            f"{num_frames} frames, so expected a last key frame of {num_frames - 1} (frameCount - 1)"
        )


def decode_labels(
    keyframes: Sequence, num_frames: int, *, file: str | os.PathLike | None = None, hand: str | None = None
) -> np.ndarray:
    """Per-frame action ids (int16 ``[num_frames]``, ``-1`` for ``null``) from one hand's key-frame array.

    Segment ``i`` covers ``[k_i, k_{i+1})``; the last key frame ``k_n`` (= frameCount − 1) gets the last segment's
    label. Raises :class:`KitFormatError` naming ``file`` and ``hand`` when the array is malformed or
    ``k_n + 1 != num_frames``.
    """
    validate_keyframes(keyframes, num_frames=num_frames, file=file, hand=hand)
    keys = np.asarray(keyframes[0::2], dtype=np.int64)
    acts = np.asarray([UNLABELLED if a is None else a for a in keyframes[1::2]], dtype=np.int16)
    out = np.empty(num_frames, dtype=np.int16)
    out[:-1] = np.repeat(acts, np.diff(keys))
    out[-1] = acts[-1]
    return out


def encode_labels(labels: Sequence[int] | np.ndarray) -> list:
    """The key-frame array the labelling tool writes for per-frame ``labels`` (the inverse of decoding).

    Equal consecutive labels are merged into one segment, ``-1`` becomes ``None`` (``null``) and the last key frame
    is ``len(labels) - 1``. Raises ``ValueError`` when the labels cannot be represented: fewer than two frames, a
    label that is not an integer in -1..13, or a last frame whose label differs from the frame before it (the format
    always gives the last frame the last segment's label, so a run of length 1 at the very end is impossible).
    """
    arr = np.asarray(labels)
    if arr.ndim != 1:
        raise ValueError(f"expected a 1-D label array, got shape {arr.shape}")
    n = len(arr)
    if n < 2:
        raise ValueError(
            f"a label array of length {n} cannot be represented: the key-frame format needs at least 2 frames "
            "(the last key frame, frameCount - 1, must be greater than the first, 0)"
        )
    if not np.issubdtype(arr.dtype, np.integer):
        raise ValueError(f"labels must be integers, got dtype {arr.dtype}")
    bad = (arr < UNLABELLED) | (arr >= NUM_ACTIONS)
    if bad.any():
        t = int(np.argmax(bad))
        raise ValueError(f"label {int(arr[t])} at frame {t} is not an action id 0..{NUM_ACTIONS - 1} or -1")
    if arr[-1] != arr[-2]:
        raise ValueError(
            f"the last frame ({n - 1}) has label {int(arr[-1])} but frame {n - 2} has {int(arr[-2])}: the key-frame "
            "format gives the last frame the last segment's label, so a label run of length 1 at the very end "
            "cannot be represented"
        )
    body = arr[:-1]
    starts = np.flatnonzero(np.concatenate(([True], body[1:] != body[:-1])))
    out: list = []
    for s in starts.tolist():
        a = int(body[s])
        out += [s, None if a == UNLABELLED else a]
    out.append(n - 1)
    return out


def read_labels(path: str | os.PathLike, num_frames: int | None = None) -> tuple[list, list]:
    """The ``(right_hand, left_hand)`` key-frame arrays of a ground-truth file, validated.

    With ``num_frames``, also check both arrays against the recording's frame count. Raises
    :class:`KitFormatError` naming the file and hand (malformed JSON, a missing hand key, a malformed array).
    """
    data = load_json(path, what="ground-truth file")
    if not isinstance(data, dict):
        raise kit_error(
            KIND_WRONG_TYPE,
            f"expected an object with keys {list(vocab.HANDS)}, got {type(data).__name__}",
            file=path,
        )
    out = []
    for hand in vocab.HANDS:
        if hand not in data:
            raise kit_error(
                KIND_MISSING_FIELD,
                f"missing the {hand!r} key; expected keys {list(vocab.HANDS)}",
                file=path,
                field=hand,
            )
        validate_keyframes(data[hand], num_frames=num_frames, file=path, hand=hand)
        out.append(list(data[hand]))
    return out[0], out[1]


def labels_to_json(right_keyframes: Sequence, left_keyframes: Sequence) -> str:
    """The text of a ground-truth file, laid out like the manual's examples (right hand first)."""
    return json.dumps({"right_hand": list(right_keyframes), "left_hand": list(left_keyframes)})


def write_labels(path: str | os.PathLike, right_keyframes: Sequence, left_keyframes: Sequence) -> Path:
    """Write a ground-truth file (validating both arrays first); creates parent folders."""
    for hand, kf in zip(vocab.HANDS, (right_keyframes, left_keyframes)):
        validate_keyframes(kf, file=path, hand=hand)
    return write_text(path, labels_to_json(right_keyframes, left_keyframes))


LABEL_FIXES_VERSION = 1
"""Version of :data:`KNOWN_LABEL_FIXES`; bump it whenever the table changes (results cite it)."""

# fmt: off
KNOWN_LABEL_FIXES: dict[tuple[str, str], tuple[int, ...]] = {
    ("subject_6/task_4_k_wiping/take_1", "left_hand"):
        (0, 0, 91, 1, 114, 3, 129, 5, 150, 4, 165, 2, 189, 1, 209, 5, 357),
    ("subject_1/task_9_w_sawing/take_2", "right_hand"):
        (0, 0, 14, 1, 32, 3, 42, 9, 97, 9, 133),
    ("subject_1/task_7_w_free_hard_drive/take_7", "right_hand"):
        (0, 0, 13, 1, 28, 3, 36, 2, 39, 1, 44, 3, 56, 11, 135, 2, 138, 1, 142, 3, 154, 0, 181, 1, 207, 11, 285, 2,
         290, 1, 292, 3, 300, 4, 309, 4, 331, 2, 333, 1, 337, 4, 350, 2, 358, 0, 381),
    ("subject_3/task_2_k_cooking_with_bowls/take_1", "right_hand"):
        (0, 0, 61, 1, 85, 5, 194, 1, 199, 1, 206, 3, 241, 6, 339, 4, 366, 2, 371, 1, 376, 5, 475, 2, 521, 0, 542),
}
# fmt: on
"""The four ground-truth arrays known to hold ``null`` labels, as corrected by public loaders.

``(key, hand) -> corrected key-frame array``; the corrections fill the nulls and leave the key frames unchanged.
"""


def apply_label_fixes(key: str, hand: str, keyframes: Sequence, *, file: str | os.PathLike | None = None) -> list:
    """``keyframes`` with the :data:`KNOWN_LABEL_FIXES` correction of ``(key, hand)`` applied, if there is one.

    Only ``null`` action ids are replaced (by the fix's ids). The array must have the fix's key frames and agree
    with it on every non-null id, else :class:`KitFormatError` (the file is not the one the fix was made for).
    Recordings without a fix are returned unchanged (as a new list).
    """
    if hand not in vocab.HANDS:
        raise ValueError(f"unknown hand {hand!r}; expected one of {list(vocab.HANDS)}")
    fix = KNOWN_LABEL_FIXES.get((key, hand))
    out = list(keyframes)
    if fix is None:
        return out
    if len(out) != len(fix) or list(out[0::2]) != list(fix[0::2]):
        raise kit_error(
            KIND_BAD_VALUE,
            f"the known label fix for {key} expects key frames {list(fix[0::2])}, found {list(out[0::2])}",
            file=file,
            field=hand,
        )
    for i in range(1, len(out), 2):
        if out[i] is None:
            out[i] = fix[i]
        elif out[i] != fix[i]:
            raise kit_error(
                KIND_BAD_VALUE,
                f"the known label fix for {key} expects action {fix[i]} at position {i}, found {out[i]!r}",
                file=file,
                field=hand,
            )
    return out
