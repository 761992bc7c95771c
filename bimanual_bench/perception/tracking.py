"""The tracker ("working memory") of stage 2: instance names, smoothed boxes and past boxes over time.

Per frame, given the frame's observations (detections with a 3D box; hands included):

1. **Forget.** Stored observations older than 2000 ms are dropped; an instance with none left is deleted.
2. **Match.** Known instances are visited in creation order; each takes, greedily, the unassigned observation whose
   candidates include the instance's class (the class it was created with) and whose 2D box centre (normalised
   image coordinates) is nearest to the centre of the instance's last observation. No distance gate, no
   Hungarian assignment; equal distances go to the earlier observation.
3. **Create.** Each observation still unassigned, in list order, starts a new instance if its top certainty is at
   least 0.06. The instance is named ``<class>_<n>`` after its top candidate's class and a counter global to the
   tracker (0, 1, 2, ...), and keeps that name and class for life.
4. **Smooth.** Each matched instance's box is smoothed over its stored observations
   (:func:`~bimanual_bench.perception.smoothing.smooth_box`), its past box taken
   (:func:`~bimanual_bench.perception.smoothing.past_box`), and the smoothed box stored with the time and 2D centre.

The frame's output lists the instances observed in it, in creation order; an instance not observed is not output.
Each output row carries the *observation's* top candidate (class, certainty, detector class index, colour), which
is why an instance's current ``class_name`` can disagree with the class in its ``instance_name``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .. import vocab
from .smoothing import (
    PAST_WINDOW_MS,
    SMOOTHING_SIGMA_MS,
    SMOOTHING_WINDOW_MS,
    TIME_EPS_MS,
    past_box,
    smooth_box,
)

MEMORY_MS: float = 2000.0
NEW_INSTANCE_CERTAINTY: float = 0.06
NUM_CLASSES: int = len(vocab.OBJECTS)


@dataclass(frozen=True, eq=False)
class Observations:
    """One frame's observations: detections (objects and hands) that got a 3D box. Row ``i`` is observation ``i``."""

    centres: np.ndarray  # float64 [n, 2], 2D box centre (x, y), image fractions
    boxes: np.ndarray  # float64 [n, 6], raw 3D box
    candidates: np.ndarray  # bool [n, 16], which classes are among the observation's candidates
    classes: np.ndarray  # int64 [n], the top candidate's dataset class id
    certainties: np.ndarray  # float64 [n], the top candidate's certainty
    detector_class: np.ndarray  # int16 [n], the top candidate's class_index
    colours: np.ndarray  # uint8 [n, 3], the top candidate's colour

    def __len__(self) -> int:
        return len(self.classes)

    @classmethod
    def empty(cls) -> Observations:
        return cls(
            centres=np.zeros((0, 2)),
            boxes=np.zeros((0, 6)),
            candidates=np.zeros((0, NUM_CLASSES), dtype=bool),
            classes=np.zeros(0, dtype=np.int64),
            certainties=np.zeros(0),
            detector_class=np.zeros(0, dtype=np.int16),
            colours=np.zeros((0, 3), dtype=np.uint8),
        )


@dataclass(eq=False)
class Instance:
    """One tracked instance and its stored observations (times in ms, smoothed boxes)."""

    name: str
    class_id: int
    centre: np.ndarray  # [2], the last observation's 2D centre
    times: np.ndarray = field(default_factory=lambda: np.zeros(0))
    boxes: np.ndarray = field(default_factory=lambda: np.zeros((0, 6)))


@dataclass(frozen=True, eq=False)
class TrackedFrame:
    """The output of one frame: the observed instances in creation order."""

    names: tuple[str, ...]
    observation: np.ndarray  # int64 [k], the row of Observations each instance took
    class_ids: np.ndarray  # int8 [k], the observation's top class
    certainties: np.ndarray  # float64 [k]
    detector_class: np.ndarray  # int16 [k]
    colours: np.ndarray  # uint8 [k, 3]
    boxes: np.ndarray  # float64 [k, 6], smoothed
    past_boxes: np.ndarray  # float64 [k, 6]

    def __len__(self) -> int:
        return len(self.names)


class Tracker:
    """The working memory; call :meth:`update` once per frame with non-decreasing times (see the module docstring)."""

    def __init__(
        self,
        *,
        memory_ms: float = MEMORY_MS,
        new_certainty: float = NEW_INSTANCE_CERTAINTY,
        smoothing_window_ms: float = SMOOTHING_WINDOW_MS,
        sigma_ms: float = SMOOTHING_SIGMA_MS,
        past_window_ms: float = PAST_WINDOW_MS,
    ) -> None:
        self.memory_ms = float(memory_ms)
        self.new_certainty = float(new_certainty)
        self.smoothing_window_ms = float(smoothing_window_ms)
        self.sigma_ms = float(sigma_ms)
        self.past_window_ms = float(past_window_ms)
        self.instances: list[Instance] = []
        self.counter = 0
        self.last_time: float | None = None

    def _forget(self, t_ms: float) -> None:
        keep = []
        for inst in self.instances:
            recent = t_ms - inst.times <= self.memory_ms + TIME_EPS_MS
            if not recent.all():
                inst.times, inst.boxes = inst.times[recent], inst.boxes[recent]
            if len(inst.times):
                keep.append(inst)
        self.instances = keep

    def update(self, t_ms: float, obs: Observations) -> TrackedFrame:
        """Track one frame at time ``t_ms`` (ms); returns the observed instances, smoothed."""
        t_ms = float(t_ms)
        if self.last_time is not None and t_ms < self.last_time:
            raise ValueError(f"frame times must not decrease: {t_ms} ms after {self.last_time} ms")
        self.last_time = t_ms
        self._forget(t_ms)

        n = len(obs)
        taken = np.zeros(n, dtype=bool)
        matches: list[tuple[Instance, int]] = []
        if n and self.instances:
            last = np.array([inst.centre for inst in self.instances])
            diff = last[:, None, :] - obs.centres[None, :, :]
            dist = np.sqrt((diff * diff).sum(axis=-1))  # [instances, observations]
            eligible = obs.candidates.T[[inst.class_id for inst in self.instances]]  # [instances, observations]
            for k, inst in enumerate(self.instances):
                ok = eligible[k] & ~taken
                if ok.any():
                    j = int(np.argmin(np.where(ok, dist[k], np.inf)))
                    taken[j] = True
                    matches.append((inst, j))
        for j in np.flatnonzero(~taken).tolist():
            if obs.certainties[j] >= self.new_certainty:
                cls = int(obs.classes[j])
                inst = Instance(name=f"{vocab.OBJECTS[cls]}_{self.counter}", class_id=cls, centre=obs.centres[j])
                self.counter += 1
                self.instances.append(inst)
                matches.append((inst, j))

        k = len(matches)  # known instances in creation order, then the new ones: creation order
        rows = np.array([j for _, j in matches], dtype=np.int64)
        boxes = np.empty((k, 6))
        past = np.empty((k, 6))
        for i, (inst, j) in enumerate(matches):
            box = smooth_box(
                obs.boxes[j], inst.times, inst.boxes, t_ms, window_ms=self.smoothing_window_ms, sigma_ms=self.sigma_ms
            )
            boxes[i] = box
            past[i] = past_box(inst.times, inst.boxes, t_ms, box, window_ms=self.past_window_ms)
            inst.times = np.append(inst.times, t_ms)
            inst.boxes = np.concatenate([inst.boxes, box[None]])
            inst.centre = obs.centres[j]
        return TrackedFrame(
            names=tuple(inst.name for inst, _ in matches),
            observation=rows,
            class_ids=obs.classes[rows].astype(np.int8),
            certainties=obs.certainties[rows].astype(np.float64),
            detector_class=obs.detector_class[rows].astype(np.int16),
            colours=obs.colours[rows].astype(np.uint8).reshape(-1, 3),
            boxes=boxes,
            past_boxes=past,
        )
