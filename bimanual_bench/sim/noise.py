"""Perception noise like the real pipeline's, and the pipeline's own tracking, smoothing and past boxes.

The simulator does not render images; it turns the true boxes of :mod:`.motion` into what the dataset's stage 2
would have written, with each known failure of the real pipeline modelled by one term of :class:`NoiseParams`.
The pipeline mechanics are applied exactly as pipeline.md describes them, whatever the noise:

- an instance keeps its ``instance_name`` (``<class at first detection>_<global counter>``) while it is seen at
  least every 2000 ms; after a longer gap the working memory has forgotten it and it comes back as a new instance;
- each box parameter is smoothed by the causal Gaussian filter over the instance's stored observations of the
  last 250 ms (weights ``N(dt; 0, 250/3 ms)``, the current raw box at weight 1, smoothed values stored back, so it
  is partly recursive);
- the past box is the smoothed box of the oldest observation within the last 333 ms (the current one if none);
- an instance not observed in a frame is not output in that frame; boxes are written with 2 decimals (mm) and
  certainties with 4, like the released files.

:data:`DEFAULT_NOISE` is the one documented parameter set of the v1 datasets; :data:`NOISE_FREE` turns every noise
term off (the pipeline mechanics stay) for debugging.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields, replace

import numpy as np
from scipy.signal import lfilter

from .. import vocab
from ..perception.clustering import CLUSTER_TOLERANCE_MM
from ..perception.smoothing import PAST_WINDOW_MS, frame_weights
from .motion import Trajectories
from .subjects import Subject
from .world import CLASS_COLOUR, DETECTOR_CLASS, OBJECT_SIZE, THIN_OBJECTS, Body

FORGET_S = 2.0
"""The working memory forgets observations older than this; an instance unseen for longer is deleted."""

CONFUSABLE: dict[str, tuple[str, ...]] = {
    "bowl": ("cup",),
    "cup": ("bowl", "bottle"),
    "bottle": ("cup",),
    "knife": ("screwdriver", "whisk"),
    "screwdriver": ("knife",),
    "whisk": ("knife",),
    "hammer": ("saw", "screwdriver"),
    "saw": ("hammer",),
    "banana": ("sponge",),
    "sponge": ("banana", "cereals"),
    "cereals": ("sponge",),
    "cuttingboard": ("harddrive",),
    "woodenwedge": ("harddrive", "sponge"),
    "harddrive": ("woodenwedge",),
}
"""Classes the detector mistakes each class for (similar shape or colour)."""


def _default_miss() -> dict[str, float]:
    rate = {c: 0.04 for c in OBJECT_SIZE}
    rate.update(knife=0.12, screwdriver=0.10, whisk=0.08, banana=0.06, sponge=0.06, saw=0.08, hammer=0.06)
    return rate


@dataclass(frozen=True)
class NoiseParams:
    """The perception and annotation noise of a simulated dataset; each term models one real difficulty.

    All rates are multiplied by the subject's ``noise`` factor (:mod:`.subjects`).
    """

    jitter_mm: tuple[float, float, float] = (5.0, 5.0, 9.0)
    """Per-frame noise on each face of an object's raw box (x, y, z): the depth sensor's high-frequency noise,
    strongest along the viewing axis; the pipeline's Gaussian filter then smooths it as it smoothed the real one."""
    hand_jitter_mm: tuple[float, float, float] = (9.0, 9.0, 14.0)
    """The same for hands, whose boxes come from OpenPose keypoints (fingers appear and vanish)."""
    drift_mm: float = 7.0
    drift_tau_s: float = 0.8
    """Slow change of a box's faces (AR(1) with this sd and time constant): partial views and occlusion make
    an object's visible point cluster shrink and grow as the hands move around it."""
    miss_rate: dict[str, float] = field(default_factory=_default_miss)
    miss_burst_s: float = 0.25
    """Fraction of frames per class in which an object is not detected (in bursts of about this length): detector
    certainty below threshold, or no depth cluster. Small and thin objects are missed most."""
    grasp_miss_rate: float = 0.12
    """Extra missed fraction while an object is in a hand: the grasping hand occludes it."""
    hand_miss_rate: float = 0.03
    hand_miss_burst_s: float = 0.3
    """Fraction of frames a hand is missing: OpenPose loses the hand (motion blur, occlusion by the other hand)."""
    spurious_per_s: float = 0.35
    spurious_life_s: float = 0.3
    """Rate of false-positive detections that start an instance (top certainty >= 0.06 at the detector's 0.02
    threshold) and their median lifetime: on the subject's body, on the table, or far behind (depth noise, z below
    -3000 mm)."""
    duplicate_hand_share: float = 0.1
    """Share of the false positives that are a duplicate hand (OpenPose labels one hand as both left and right)."""
    confusion_rate: float = 0.03
    confusion_burst_s: float = 0.4
    first_confusion_prob: float = 0.05
    """Fraction of an object's frames with the wrong class (bursts), and the chance that its first detection is
    already wrong, so its ``instance_name`` disagrees with its usual ``class_name`` for its whole life."""
    thin_swallow_rate: float = 0.05
    thin_swallow_held_rate: float = 0.3
    swallow_burst_s: float = 0.5
    """Fraction of frames in which a thin object's box (hammer, saw) is the subject's abdomen instead, on the table
    and in the hand: the box comes from the largest depth cluster in the detection, and behind a thin object that
    is the abdomen (the paper's main failure, the source of its *place* confusions)."""
    green_bottle_prob: float = 0.5
    green_bottle_miss: float = 0.9
    """Chance that a recording's bottle is the green one, and the fraction of frames it then lacks: it absorbs the
    infrared pattern, yields no depth, so no 3D box (the paper: it "consistently did not yield useful depth")."""
    label_jitter_s: float = 0.07
    """Standard deviation of the shift between a labelled boundary and the motion's own boundary: annotators mark
    the start of a lift or an approach a few frames away from where the hand starts to move."""

    # --- geometry: what stage 2 does to every box in a given state (no chance involved; 0 or 1 in v1) ---------------
    table_crop_mm: float = 0.0
    """The bottom slice an object standing on the table loses: stage 2 zeroes the object cloud's points inside the
    table crop box (pipeline.md), whose top lies 10 mm above the table top; the voxel grid and the clusters leave
    less of a loss on average (measured on rendered frames, :mod:`.box_stats`)."""
    hold_merge: tuple[float, ...] = (0.0,) * 6
    """How far each face of a held object's box (x0, x1, y0, y1, z0, z1) moves toward the face of its union with
    the holding hand's box (0 = its own box, 1 = the union): hand and object touch, so they are one depth cluster
    (25 mm), and the object's 2D patch holds the part of the hand above, in front of and behind it — stage 2's
    largest-cluster rule."""
    contact_merge: tuple[float, ...] = (0.0,) * 6
    """The same for an object that touches other objects (within 25 mm) and is not held, toward the union with
    them: a cup on a board, a spoon in a bowl, the second bowl poured into."""
    hand_visible: tuple[float, float, float] = (1.0, 1.0, 1.0)
    """Share of a hand's true extent per axis (x, y, z) that its box covers: the camera sees the back of the hand
    from above and in front, the palm and what the hand holds hide the rest, so the box keeps the faces the camera
    sees (top, front) and loses the far ones (in x, both sides alike)."""

    # --- the pipeline's set-up: what the robustness track's validation corruptions change (no effect in v1, v2) -------
    camera_tilt_deg: float = 0.0
    """An error of the camera calibration (the cam-norm tilt): every raw box is rotated by this many degrees about
    the camera's x axis (y toward z; each box then the bounding box of its rotated corners) before smoothing.
    Relations are computed in the camera frame, so "above", "below", "in front of" and "behind" change."""
    perception_every: int = 1
    """Stage 2 runs on every k-th frame only and its output is held until the next run (a slower pipeline): the
    instances, classes and boxes of frame ``t`` are those of frame ``k * (t // k)``."""

    def __post_init__(self) -> None:
        if not 0.0 <= float(self.camera_tilt_deg) <= 45.0:
            raise ValueError(f"NoiseParams.camera_tilt_deg: {self.camera_tilt_deg!r}; expected 0..45 degrees")
        every = self.perception_every
        if isinstance(every, bool) or float(every) != int(every) or not 1 <= int(every) <= 300:
            raise ValueError(f"NoiseParams.perception_every: {every!r}; expected a whole number of frames, 1..300")
        object.__setattr__(self, "perception_every", int(every))
        for name, n, lo in (("hold_merge", 6, 0.0), ("contact_merge", 6, 0.0), ("hand_visible", 3, 1e-9)):
            v = getattr(self, name)
            if len(v) != n or not all(lo <= float(x) <= 1.0 for x in v):
                raise ValueError(f"NoiseParams.{name}: {v!r}; expected {n} fractions in [{lo:g}, 1]")
        if not 0.0 <= float(self.table_crop_mm) <= 50.0:
            raise ValueError(f"NoiseParams.table_crop_mm: {self.table_crop_mm!r}; expected 0..50 mm")

    def scaled(self, factor: float) -> NoiseParams:
        """These parameters with every noise amplitude and rate multiplied by ``factor`` (the geometry terms,
        :data:`SYSTEMATIC_TERMS`, and the set-up, :data:`PIPELINE_TERMS`, stay: they are not chance)."""
        out = {}
        for f in fields(self):
            v = getattr(self, f.name)
            if f.name in SYSTEMATIC_TERMS or f.name in PIPELINE_TERMS:
                continue
            if f.name in (
                "drift_tau_s",
                "miss_burst_s",
                "hand_miss_burst_s",
                "spurious_life_s",
                "confusion_burst_s",
                "swallow_burst_s",
                "duplicate_hand_share",
            ):
                out[f.name] = v
            elif isinstance(v, dict):
                out[f.name] = {k: x * factor for k, x in v.items()}
            elif isinstance(v, tuple):
                out[f.name] = tuple(x * factor for x in v)
            else:
                out[f.name] = v * factor
        return replace(self, **out)

    def merged(self, factor: float) -> NoiseParams:
        """These parameters with the merge fractions (:attr:`hold_merge`, :attr:`contact_merge`) multiplied by
        ``factor`` (clipped to 0..1): one knob for how much of what touches an object its cluster takes in."""

        def f(v: tuple[float, ...]) -> tuple[float, ...]:
            return tuple(float(min(1.0, max(0.0, x * factor))) for x in v)

        return replace(self, hold_merge=f(self.hold_merge), contact_merge=f(self.contact_merge))

    @property
    def has_geometry(self) -> bool:
        """Whether any geometry term changes a box (none does in v1)."""
        return (
            self.table_crop_mm != 0
            or any(self.hold_merge)
            or any(self.contact_merge)
            or tuple(self.hand_visible) != (1.0, 1.0, 1.0)
        )


SYSTEMATIC_TERMS: tuple[str, ...] = ("table_crop_mm", "hold_merge", "contact_merge", "hand_visible")
"""The terms of :class:`NoiseParams` that are geometry, not chance: what stage 2 does to every box in a state."""
PIPELINE_TERMS: tuple[str, ...] = ("camera_tilt_deg", "perception_every")
"""The terms of :class:`NoiseParams` that are the pipeline's set-up (calibration, rate), not chance."""

DEFAULT_NOISE = NoiseParams()
"""The noise of bimacs-sim-v1 and bimacs-sim-mini-v1."""
NOISE_FREE = DEFAULT_NOISE.scaled(0.0)
"""No perception or annotation noise (smoothing, past boxes and naming still as the pipeline does them)."""


def v2_noise(perception: float | None = None, merge: float | None = None) -> NoiseParams:
    """The noise of bimacs-sim-v2: v1's chance terms times ``perception``, stage 2's geometry with its merge
    fractions times ``merge`` (both default to the fitted values of :mod:`.perception_fit`).

    What is not perception stays v1's: the annotation noise (``label_jitter_s``) and the world's properties (the
    chance that a recording's bottle is the green one, and that it then yields no depth).
    """
    from . import perception_fit as fit

    perception = fit.PERCEPTION_FACTOR if perception is None else float(perception)
    merge = fit.MERGE_FACTOR if merge is None else float(merge)
    d = DEFAULT_NOISE
    out = replace(
        d.scaled(perception),
        label_jitter_s=d.label_jitter_s,
        green_bottle_prob=d.green_bottle_prob,
        green_bottle_miss=d.green_bottle_miss,
        **fit.GEOMETRY,
    )
    return out.merged(merge)


V2_NOISE = v2_noise()
"""The noise of bimacs-sim-v2 and bimacs-sim-mini-v2."""
NOISE_PRESETS: dict[str, NoiseParams] = {"default": DEFAULT_NOISE, "noise_free": NOISE_FREE, "v2": V2_NOISE}


@dataclass(frozen=True)
class Observed:
    """What stage 2 writes for one recording, as flat per-instance-per-frame arrays in file order."""

    frame_offsets: np.ndarray
    class_ids: np.ndarray
    instance_ids: np.ndarray
    instance_names: tuple[str, ...]
    boxes: np.ndarray
    past_boxes: np.ndarray
    certainties: np.ndarray
    detector_class: np.ndarray
    colours: np.ndarray


def _bursts(rng: np.random.Generator, allowed: np.ndarray, fraction: float, mean_len: float) -> np.ndarray:
    """A bool mask covering about ``fraction`` of the ``allowed`` frames in bursts of mean length ``mean_len``."""
    T = len(allowed)
    out = np.zeros(T, dtype=bool)
    if fraction <= 0 or T == 0:
        return out
    fraction = min(fraction, 0.98)
    mean_len = max(1.0, mean_len)
    p = min(1.0, -np.log1p(-fraction) / mean_len)
    starts = np.flatnonzero((rng.random(T) < p) & allowed)
    if len(starts) == 0:
        return out
    ends = np.minimum(starts + rng.geometric(1.0 / mean_len, size=len(starts)), T)
    diff = np.zeros(T + 1, dtype=np.int64)
    np.add.at(diff, starts, 1)
    np.add.at(diff, ends, -1)
    return np.cumsum(diff[:T]) > 0


def _drift(rng: np.random.Generator, shape: tuple[int, ...], sd: float, tau_frames: float) -> np.ndarray:
    """AR(1) noise along the last axis with stationary sd ``sd`` and time constant ``tau_frames``."""
    if sd <= 0:
        return np.zeros(shape)
    a = float(np.exp(-1.0 / max(tau_frames, 1.0)))
    white = rng.standard_normal(shape) * sd * np.sqrt(1 - a * a)
    white[..., 0] = rng.standard_normal(shape[:-1]) * sd
    return lfilter([1.0], [1.0, -a], white, axis=-1)


def _runs(mask: np.ndarray, gap: int) -> list[tuple[int, int]]:
    """``[first, last]`` frame spans of ``mask``, split wherever it is false for more than ``gap`` frames."""
    idx = np.flatnonzero(mask)
    if len(idx) == 0:
        return []
    cut = np.flatnonzero(np.diff(idx) > gap + 1)
    firsts = np.concatenate(([idx[0]], idx[cut + 1]))
    lasts = np.concatenate((idx[cut], [idx[-1]]))
    return list(zip(firsts.tolist(), lasts.tolist()))


def observe(
    traj: Trajectories,
    body: Body,
    subject: Subject,
    fps: int,
    params: NoiseParams,
    rng: np.random.Generator,
    *,
    context: tuple[str, ...],
) -> Observed:
    """Stage 2's output for the true boxes ``traj`` (see the module docstring): the tracked instances of the true
    objects, then the false positives (in that order of random draws), then the pipeline's timing, smoothing and
    file order (:func:`_observed`)."""
    nz = subject.noise
    raw_all = stage2_geometry(traj, body, params)
    cols = _true_instances(traj, body, raw_all, fps, params, nz, rng)
    cols += _false_positives(traj.boxes.shape[1], body, raw_all, fps, params, nz, rng, context)
    return _observed(cols, traj.boxes.shape[1], fps, params, nz, rng)


_HAND_IDS = (vocab.OBJECT_ID["RightHand"], vocab.OBJECT_ID["LeftHand"])


def _true_instances(
    traj: Trajectories, body: Body, raw_all: np.ndarray, fps: int, p: NoiseParams, nz: float, rng: np.random.Generator
) -> list[dict]:
    """Which true entity is seen when, and as what: one column per tracked instance (entity, frames mask, class per
    frame, raw boxes, hand or not, base certainty); an entity lost for longer than :data:`FORGET_S` comes back as a
    new instance."""
    E, T = traj.boxes.shape[:2]
    hand_ids = _HAND_IDS
    gap = int(np.floor(FORGET_S * fps))
    cols: list[dict] = []
    for e in range(E):
        cid = int(traj.class_ids[e])
        name = vocab.OBJECTS[cid]
        is_hand = cid in hand_ids
        raw = raw_all[e]
        if is_hand:
            missing = _bursts(rng, np.ones(T, bool), p.hand_miss_rate * nz, p.hand_miss_burst_s * fps)
            jitter = np.array(p.hand_jitter_mm)
        else:
            missing = _bursts(rng, np.ones(T, bool), p.miss_rate.get(name, 0.0) * nz, p.miss_burst_s * fps)
            missing |= _bursts(rng, traj.held[e], p.grasp_miss_rate * nz, p.miss_burst_s * fps)
            if name == "bottle" and rng.random() < p.green_bottle_prob:
                missing |= _bursts(rng, np.ones(T, bool), p.green_bottle_miss, 2.0 * fps)
            jitter = np.array(p.jitter_mm)
        raw = raw + _drift(rng, (6, T), p.drift_mm * nz, p.drift_tau_s * fps).T
        raw = raw + rng.standard_normal((T, 6)) * np.repeat(jitter * nz, 2)
        if name in THIN_OBJECTS:
            sw = _bursts(rng, ~traj.held[e], p.thin_swallow_rate * nz, p.swallow_burst_s * fps)
            sw |= _bursts(rng, traj.held[e], p.thin_swallow_held_rate * nz, p.swallow_burst_s * fps)
            x0 = np.maximum(raw[:, 0] - 60.0, body.torso[0])
            x1 = np.minimum(raw[:, 1] + 60.0, body.torso[1])
            sw &= x1 - x0 > 20.0
            if sw.any():
                n = int(sw.sum())
                top = body.torso[2] + rng.uniform(150.0, 350.0)
                torso = np.empty((n, 6))
                torso[:, 0], torso[:, 1] = x0[sw], x1[sw]
                torso[:, 2], torso[:, 3] = body.torso[2], top
                torso[:, 4], torso[:, 5] = body.torso[4], body.torso[5]
                raw[sw] = torso + rng.standard_normal((n, 6)) * 8.0 * nz
        raw = np.concatenate([np.sort(raw[:, 0:2], 1), np.sort(raw[:, 2:4], 1), np.sort(raw[:, 4:6], 1)], axis=1)
        classes = np.full(T, cid, dtype=np.int8)
        if not is_hand and CONFUSABLE.get(name):
            conf = _bursts(rng, np.ones(T, bool), p.confusion_rate * nz, p.confusion_burst_s * fps)
            alt = vocab.OBJECT_ID[CONFUSABLE[name][int(rng.integers(len(CONFUSABLE[name])))]]
            classes[conf] = alt
        else:
            alt = cid
        for first, last in _runs(~missing, gap):
            mask = np.zeros(T, dtype=bool)
            mask[first : last + 1] = ~missing[first : last + 1]
            cls = classes.copy()
            if not is_hand and rng.random() < p.first_confusion_prob * nz:
                n = max(1, int(rng.geometric(1.0 / max(1.0, p.confusion_burst_s * fps))))
                cls[first : first + n] = alt
            base = 1.0 if is_hand else rng.uniform(0.5, 0.995)
            cols.append(dict(entity=e, mask=mask, cls=cls, raw=raw, hand=is_hand, base=base, spurious=False))
    return cols


def _false_positives(
    T: int,
    body: Body,
    raw_all: np.ndarray,
    fps: int,
    p: NoiseParams,
    nz: float,
    rng: np.random.Generator,
    context: tuple[str, ...],
) -> list[dict]:
    """Spurious instances: a duplicate of a hand, or an object of ``context`` on the body, the table or far behind."""
    hand_ids = _HAND_IDS
    cols: list[dict] = []
    n_fp = int(rng.poisson(p.spurious_per_s * nz * T / fps))
    for _ in range(n_fp):
        start = int(rng.integers(T))
        life = int(np.clip(round(p.spurious_life_s * fps * np.exp(rng.normal(0.0, 1.0))), 1, 3 * fps))
        mask = np.zeros(T, dtype=bool)
        mask[start : start + life] = rng.random(min(life, T - start)) < 0.85
        mask[start] = True
        if rng.random() < p.duplicate_hand_share:
            h = int(rng.integers(2))
            raw = raw_all[h] + rng.standard_normal((T, 6)) * 10.0
            cls = np.full(T, hand_ids[1 - h], dtype=np.int8)
            cols.append(dict(entity=-1, mask=mask, cls=cls, raw=raw, hand=True, base=1.0, spurious=True))
            continue
        name = context[int(rng.integers(len(context)))]
        size = np.array(OBJECT_SIZE[name]) * rng.uniform(0.6, 1.4, 3)
        where = rng.random()
        if where < 0.5:  # on the body
            t = body.torso
            c = np.array([rng.uniform(t[0], t[1]), rng.uniform(t[2], t[3] + 250.0), t[5] - rng.uniform(0, 60)])
        elif where < 0.85:  # on the table
            c = np.array([body.table_x + rng.uniform(-450, 450), body.table_y + size[1] / 2, rng.uniform(-1600, -980)])
        else:  # depth noise far behind
            c = np.array([rng.uniform(-1500, 1500), rng.uniform(-1200, 600), rng.uniform(-4500, -3000)])
        box = np.repeat(c, 2) + np.tile([-0.5, 0.5], 3) * np.repeat(size, 2)
        raw = np.tile(box, (T, 1)) + rng.standard_normal((T, 6)) * 6.0
        raw = np.concatenate([np.sort(raw[:, 0:2], 1), np.sort(raw[:, 2:4], 1), np.sort(raw[:, 4:6], 1)], axis=1)
        cls = np.full(T, vocab.OBJECT_ID[name], dtype=np.int8)
        cols.append(
            dict(entity=-1, mask=mask, cls=cls, raw=raw, hand=False, base=rng.uniform(0.06, 0.45), spurious=True)
        )
    return cols


def _observed(cols: list[dict], T: int, fps: int, p: NoiseParams, nz: float, rng: np.random.Generator) -> Observed:
    """The instances as the pipeline writes them: held frames of a slower pipeline, creation order and names, the
    camera tilt, the smoothing and past boxes, then flat in file order with the certainties."""
    # --- a slower pipeline: every frame shows the last frame stage 2 ran on ---------------------------------------
    held = held_frames(T, p.perception_every)
    if held is not None:
        cols = [dict(c, mask=c["mask"][held], cls=c["cls"][held], raw=c["raw"][held]) for c in cols]
        cols = [c for c in cols if c["mask"].any()]

    # --- creation order, names ----------------------------------------------------------------------------------
    firsts = [int(np.argmax(c["mask"])) for c in cols]
    order = sorted(range(len(cols)), key=lambda k: (firsts[k], k))
    cols = [cols[k] for k in order]
    K = len(cols)
    names = tuple(f"{vocab.OBJECTS[int(c['cls'][int(np.argmax(c['mask']))])]}_{i}" for i, c in enumerate(cols))
    present = np.stack([c["mask"] for c in cols], axis=1) if K else np.zeros((T, 0), bool)  # [T, K]
    raw = np.stack([c["raw"] for c in cols], axis=1) if K else np.zeros((T, 0, 6))  # [T, K, 6]
    if p.camera_tilt_deg:
        raw = tilt_boxes(raw, p.camera_tilt_deg)
    raw = np.where(present[..., None], raw, 0.0)

    # --- the pipeline's smoothing and past boxes ------------------------------------------------------------------
    smoothed = smooth_boxes(raw, present, fps)
    boxes = np.round(smoothed, 2)
    past = past_boxes(boxes, present, fps)
    if held is not None:
        boxes, past = boxes[held], past[held]

    # --- flatten in file order: frame by frame, instances in creation order -------------------------------------
    t_idx, k_idx = np.nonzero(present)
    counts = present.sum(axis=1)
    frame_offsets = np.zeros(T + 1, dtype=np.int64)
    np.cumsum(counts, out=frame_offsets[1:])
    classes = np.stack([c["cls"] for c in cols], axis=1)[t_idx, k_idx] if K else np.zeros(0, np.int8)
    base = np.array([c["base"] for c in cols])[k_idx] if K else np.zeros(0)
    is_hand = np.array([c["hand"] for c in cols], dtype=bool)[k_idx] if K else np.zeros(0, bool)
    cert = base + rng.normal(0.0, 0.03, size=len(base)) * (nz > 0) * (p.jitter_mm[0] > 0)
    cert = np.where(is_hand, 1.0, np.round(np.clip(cert, 0.06, 0.9999), 4))
    return Observed(
        frame_offsets=frame_offsets,
        class_ids=classes.astype(np.int8),
        instance_ids=k_idx.astype(np.int32),
        instance_names=names,
        boxes=boxes[t_idx, k_idx],
        past_boxes=past[t_idx, k_idx],
        certainties=cert.astype(np.float64),
        detector_class=DETECTOR_CLASS[classes],
        colours=CLASS_COLOUR[classes],
    )


def held_frames(num_frames: int, every: int) -> np.ndarray | None:
    """The frame each frame shows when stage 2 runs on every ``every``-th frame (None: every frame is its own)."""
    if every <= 1:
        return None
    return (np.arange(num_frames) // every) * every


def tilt_boxes(boxes: np.ndarray, degrees: float) -> np.ndarray:
    """Boxes ``[..., 6]`` (x0, x1, y0, y1, z0, z1) rotated by ``degrees`` about the camera's x axis (y toward z),
    each the axis-aligned bounding box of its four rotated (y, z) corners; x is unchanged."""
    a = np.deg2rad(float(degrees))
    c, s = np.cos(a), np.sin(a)
    b = np.asarray(boxes, dtype=np.float64)
    ys = np.stack([b[..., 2], b[..., 2], b[..., 3], b[..., 3]], axis=-1)
    zs = np.stack([b[..., 4], b[..., 5], b[..., 4], b[..., 5]], axis=-1)
    y, z = c * ys - s * zs, s * ys + c * zs
    out = b.copy()
    out[..., 2], out[..., 3] = y.min(axis=-1), y.max(axis=-1)
    out[..., 4], out[..., 5] = z.min(axis=-1), z.max(axis=-1)
    return out


def box_gaps(boxes: np.ndarray) -> np.ndarray:
    """Euclidean gaps between axis-aligned boxes ``[N, ..., 6]`` as ``[N, N, ...]`` (0 where two touch or overlap;
    a box against itself infinite), for any trailing axes (frames)."""
    b = np.asarray(boxes, dtype=np.float64)
    lo, hi = b[..., 0::2], b[..., 1::2]
    d = np.maximum(0.0, np.maximum(lo[:, None] - hi[None], lo[None] - hi[:, None]))
    out = np.sqrt((d * d).sum(axis=-1))
    out[np.arange(len(b)), np.arange(len(b))] = np.inf
    return out


def _toward(own: np.ndarray, other: np.ndarray, frac: tuple[float, ...]) -> np.ndarray:
    """``own`` boxes ``[n, 6]`` with each face moved ``frac[face]`` of the way to their union with ``other``."""
    union = np.empty_like(own)
    union[:, 0::2] = np.minimum(own[:, 0::2], other[:, 0::2])
    union[:, 1::2] = np.maximum(own[:, 1::2], other[:, 1::2])
    return own + np.asarray(frac, dtype=np.float64) * (union - own)


def stage2_geometry(traj: Trajectories, body: Body, p: NoiseParams) -> np.ndarray:
    """The true boxes ``[E, T, 6]`` as stage 2's geometry makes them (the :data:`SYSTEMATIC_TERMS`), before chance.

    A held object grows toward its nearer hand (:attr:`~NoiseParams.hold_merge`), an object touching others
    toward their union (:attr:`~NoiseParams.contact_merge`), both from the true boxes; a hand keeps the visible
    share of its extent (:attr:`~NoiseParams.hand_visible`); then every object loses what lies below the table
    crop box's top (:attr:`~NoiseParams.table_crop_mm`). Without geometry terms (v1) the true boxes.
    """
    boxes = traj.boxes.copy()
    if not p.has_geometry:
        return boxes
    true = traj.boxes
    E, T = true.shape[:2]
    is_hand = np.isin(traj.class_ids, (vocab.OBJECT_ID["RightHand"], vocab.OBJECT_ID["LeftHand"]))
    hands, objects = np.flatnonzero(is_hand), np.flatnonzero(~is_hand)
    gaps = box_gaps(true)
    frames = np.arange(T)
    for o in objects:
        held = traj.held[o]
        if any(p.hold_merge) and held.any() and len(hands):
            nearer = hands[np.argmin(gaps[o][hands], axis=0)]  # [T]
            hand = true[nearer, frames]
            boxes[o, held] = _toward(true[o, held], hand[held], p.hold_merge)
        if any(p.contact_merge):
            others = objects[objects != o]
            touch = (gaps[o][others] <= CLUSTER_TOLERANCE_MM) & ~held[None]  # [n_others, T]
            frames_touching = touch.any(axis=0)
            if frames_touching.any():
                other = np.empty((T, 6))  # the bounding box of the objects it touches, frame by frame
                other[:, 0::2] = np.where(touch[..., None], true[others][..., 0::2], np.inf).min(axis=0)
                other[:, 1::2] = np.where(touch[..., None], true[others][..., 1::2], -np.inf).max(axis=0)
                m = frames_touching
                boxes[o, m] = _toward(true[o, m], other[m], p.contact_merge)
    if tuple(p.hand_visible) != (1.0, 1.0, 1.0):
        sx, sy, sz = p.hand_visible
        for h in hands:
            b = true[h]
            c, half = 0.5 * (b[:, 0] + b[:, 1]), 0.5 * sx * (b[:, 1] - b[:, 0])
            boxes[h, :, 0], boxes[h, :, 1] = c - half, c + half
            boxes[h, :, 2] = b[:, 3] - sy * (b[:, 3] - b[:, 2])  # the top stays
            boxes[h, :, 4] = b[:, 5] - sz * (b[:, 5] - b[:, 4])  # the face nearest the camera (larger z) stays
    if p.table_crop_mm:
        top = body.table_y + p.table_crop_mm
        ob = boxes[objects]
        cut = (ob[..., 2] < top) & (ob[..., 3] > top)
        ob[..., 2] = np.where(cut, top, ob[..., 2])
        boxes[objects] = ob
    return boxes


def smooth_boxes(raw: np.ndarray, present: np.ndarray, fps: float) -> np.ndarray:
    """The pipeline's causal, partly recursive Gaussian smoothing of ``raw`` boxes ``[T, K, 6]``.

    Each present instance's box at frame t is the weighted mean of its raw box (weight 1) and its stored smoothed
    boxes of the last 250 ms (weight ``exp(-dt^2 / 2 sigma^2)``, sigma = 250/3 ms): the definition and weights of
    :mod:`bimanual_bench.perception.smoothing`, vectorised over instances (one step per frame).
    """
    T, K = present.shape
    w = frame_weights(fps)[1:]  # lags 1..L frames within the window (lag 0, the raw box, has weight 1)
    lags = len(w)
    w_rev = w[::-1].copy()  # weight of lag lags, ..., 1
    out = np.zeros_like(raw)
    pres = present.astype(np.float64)
    for t in range(T):
        lo = max(0, t - lags)
        if t == lo:
            out[t] = raw[t]
            continue
        wts = w_rev[lags - (t - lo) :, None] * pres[lo:t]  # [n, K]
        num = raw[t] + np.einsum("nk,nkc->kc", wts, out[lo:t])
        out[t] = num / (1.0 + wts.sum(axis=0))[:, None]
    return out


def past_boxes(boxes: np.ndarray, present: np.ndarray, fps: float) -> np.ndarray:
    """The box of each instance's oldest observation within the last 333 ms (its current box if none).

    :func:`bimanual_bench.perception.smoothing.past_box` for every instance and frame at once.
    """
    lags = int(np.floor(PAST_WINDOW_MS * fps / 1000.0 + 1e-6))
    past = boxes.copy()
    found = np.zeros(present.shape, dtype=bool)
    for k in range(min(lags, len(boxes) - 1), 0, -1):
        cand = present[:-k] & ~found[k:]
        past[k:][cand] = boxes[:-k][cand]
        found[k:] |= cand
    return past
