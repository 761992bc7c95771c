"""One recording as a handful of flat arrays (the fast in-memory form of a KIT recording).

A recording of ``T`` frames holds, per frame, the tracked instances present in that frame (hands included) in the
frame's list order. All per-instance arrays are concatenated over frames: the instances of frame ``t`` are rows
``frame_offsets[t]:frame_offsets[t + 1]``. Relations are a bit mask per *ordered pair* of a frame's instances,
also concatenated: the ``n_t * n_t`` masks of frame ``t`` (row-major, subject-major) start at ``pair_offsets[t]``;
bit ``r`` of ``relations[pair_offsets[t] + i * n_t + j]`` is set iff "instance i *r* instance j".

Labels are per hand (index 0 = the subject's right hand, 1 = left, see :data:`bimanual_bench.vocab.HANDS`),
``-1`` where a frame has no label. The raw key-frame arrays of the ground-truth file are kept beside them because
consecutive segments may carry the same action id, which the per-frame labels cannot express.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field

import numpy as np

from . import vocab

_KEY = re.compile(r"^subject_([1-9]\d*)/(task_\d+_[a-z_]+)/take_(\d+)$")


def parse_key(key: str) -> tuple[int, str, int]:
    """Split ``"subject_<s>/<task>/take_<k>"`` into ``(subject, task, take)``; raises ``ValueError`` if malformed."""
    m = _KEY.match(key)
    if m is None or m.group(2) not in vocab.TASK_ID:
        raise ValueError(
            f"malformed recording key {key!r}; expected 'subject_<1..6>/<task folder>/take_<0..9>' "
            f"with a task among {list(vocab.TASKS)}"
        )
    return int(m.group(1)), m.group(2), int(m.group(3))


def recording_number(key: str) -> int:
    """The KIT tools' recording number ``(subject - 1) * 90 + (task - 1) * 10 + take`` (used by cam_norm.json)."""
    subject, task, take = parse_key(key)
    return (subject - 1) * 90 + (vocab.TASK_ID[task] - 1) * 10 + take


@dataclass(frozen=True)
class SkippedFrame:
    """A frame the reader left empty because its files were bad (only when asked to skip bad frames)."""

    frame: int
    file: str
    reason: str


ARRAY_FIELDS: tuple[str, ...] = (
    "frame_offsets",
    "class_ids",
    "instance_ids",
    "boxes",
    "past_boxes",
    "certainties",
    "detector_class",
    "colours",
    "relations",
    "labels",
)
"""The fields of :class:`Recording` that are numpy arrays, in field order (the cache stores them in this order,
``frame_offsets`` as per-frame counts)."""


@dataclass(frozen=True, eq=False)
class Recording:
    """One recording's tracked instances, relations and labels as flat arrays (see the module docstring)."""

    key: str
    fps: float
    frame_offsets: np.ndarray  # int64 [T + 1]
    class_ids: np.ndarray  # int8 [M], dataset object ids (vocab.OBJECTS)
    instance_ids: np.ndarray  # int32 [M], index into instance_names
    instance_names: tuple[str, ...]
    boxes: np.ndarray  # float64 [M, 6] (x0, x1, y0, y1, z0, z1) in mm, NaN = no box
    past_boxes: np.ndarray  # float64 [M, 6], the same instance about 333 ms earlier
    certainties: np.ndarray  # float64 [M]
    detector_class: np.ndarray  # int16 [M], the file's class_index (kept for a faithful write)
    colours: np.ndarray  # uint8 [M, 3]
    relations: np.ndarray  # uint16 [sum n_t^2], bit r = relation r (vocab.RELATIONS)
    labels: np.ndarray | None = None  # int16 [2, T] (right, left), -1 = unlabelled
    label_keyframes: tuple[tuple, tuple] | None = None  # raw ground-truth arrays (right, left)
    metadata: dict = field(default_factory=dict)  # metadata.csv values, name -> value
    skipped: tuple[SkippedFrame, ...] = ()

    def __post_init__(self) -> None:
        t = self.num_frames
        m = int(self.frame_offsets[-1]) if len(self.frame_offsets) else 0
        if len(self.frame_offsets) < 1 or self.frame_offsets[0] != 0 or np.any(np.diff(self.frame_offsets) < 0):
            raise ValueError(f"{self.key}: frame_offsets must start at 0 and be non-decreasing")
        for name, arr, shape in (
            ("class_ids", self.class_ids, (m,)),
            ("instance_ids", self.instance_ids, (m,)),
            ("boxes", self.boxes, (m, 6)),
            ("past_boxes", self.past_boxes, (m, 6)),
            ("certainties", self.certainties, (m,)),
            ("detector_class", self.detector_class, (m,)),
            ("colours", self.colours, (m, 3)),
            ("relations", self.relations, (int(self.pair_offsets[-1]),)),
        ):
            if arr.shape != shape:
                raise ValueError(f"{self.key}: {name} has shape {arr.shape}, expected {shape}")
        if self.labels is not None and self.labels.shape != (2, t):
            raise ValueError(f"{self.key}: labels have shape {self.labels.shape}, expected (2, {t})")
        if m and (self.instance_ids.min() < 0 or self.instance_ids.max() >= len(self.instance_names)):
            raise ValueError(f"{self.key}: instance_ids out of range of instance_names")

    @property
    def num_frames(self) -> int:
        return len(self.frame_offsets) - 1

    @property
    def counts(self) -> np.ndarray:
        """Number of instances per frame, int64 ``[T]``."""
        return np.diff(self.frame_offsets)

    @property
    def pair_offsets(self) -> np.ndarray:
        """Start of each frame's ``n_t * n_t`` relation masks in :attr:`relations`, int64 ``[T + 1]``."""
        out = np.zeros(self.num_frames + 1, dtype=np.int64)
        np.cumsum(self.counts**2, out=out[1:])
        return out

    def frame_slice(self, t: int) -> slice:
        """Rows of frame ``t`` in the per-instance arrays."""
        if not 0 <= t < self.num_frames:
            raise IndexError(f"{self.key}: frame {t} out of range 0..{self.num_frames - 1}")
        return slice(int(self.frame_offsets[t]), int(self.frame_offsets[t + 1]))

    def frame_relations(self, t: int) -> np.ndarray:
        """Relation masks of frame ``t`` as uint16 ``[n_t, n_t]``."""
        n = int(self.counts[t])
        start = int(self.pair_offsets[t])
        return self.relations[start : start + n * n].reshape(n, n)

    def equals(self, other: Recording) -> bool:
        """True iff both recordings hold identical arrays and metadata (NaN boxes compare equal)."""
        if not isinstance(other, Recording):
            return False
        arrays = ("frame_offsets", "class_ids", "instance_ids", "certainties", "detector_class", "colours")
        same = (
            self.key == other.key
            and self.fps == other.fps
            and self.instance_names == other.instance_names
            and all(np.array_equal(getattr(self, a), getattr(other, a)) for a in arrays)
            and np.array_equal(self.boxes, other.boxes, equal_nan=True)
            and np.array_equal(self.past_boxes, other.past_boxes, equal_nan=True)
            and np.array_equal(self.relations, other.relations)
            and self.label_keyframes == other.label_keyframes
            and self.metadata == other.metadata
        )
        if not same:
            return False
        if self.labels is None or other.labels is None:
            return self.labels is None and other.labels is None
        return np.array_equal(self.labels, other.labels)
