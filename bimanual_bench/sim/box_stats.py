"""Observed boxes against the true ones, by state: stage 2 on rendered frames beside the noise model.

The simulator's noise model (:mod:`.noise`) stands in for stage 2 of the real pipeline; its systematic terms are
fitted to what the project's own stage 2 (:func:`bimanual_bench.perception.pipeline.extract_recording`) measures on
rendered frames of the same scenes (:mod:`.render`). For each recording (a clip from its middle) both outputs are
matched to the true boxes (by class, one to one, maximising the 3D IoU, as :mod:`.render_check` does) and each
matched (entity, frame) is filed under the states it is in, read off the true boxes:

- ``object alone``: nothing (hand, object, torso) within the clustering tolerance (25 mm) of the object;
- ``object held``: in a hand (:attr:`~.motion.Trajectories.held`);
- ``object touching``: not held, another object within 25 mm (a hand does not count: it is approaching or leaving);
- ``thin object``: a hammer or saw, in any state;
- ``object moving fast``: its centre moves faster than :data:`FAST_MM_S`;
- ``hand alone``: nothing within 25 mm (the table counts: hands use the uncropped cloud);
- ``hand holding``: the hand holds an object.

Per state: the matched share (``found``), the median 3D IoU against the true solid, the median size ratio per axis
(observed extent / true extent) and the median centre shift per axis (observed - true, mm). Stage 2 runs on
:data:`~.render.CLEAN` frames (a perfect sensor and detector) and the noise model with its random terms off
(:func:`systematic`), so both show only the geometry of a box from a depth cluster: the table crop, the visible
surface and the merge with what touches the object inside its 2D patch. A statistic *agrees* when it lies within
10 % of stage 2's: relative for IoU and size ratios, and for a centre shift within 10 % of the true extent along
that axis (a shift of 0 has no relative error).

``bimanual-bench sim box-stats [--recordings N] [--frames F] [--noise PRESET]`` prints the table.
"""

from __future__ import annotations

import tempfile
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np

from .. import vocab
from ..perception.clustering import CLUSTER_TOLERANCE_MM
from .noise import NOISE_PRESETS, NoiseParams, Observed, box_gaps, observe
from .render import CLEAN, RenderParams, SimScene, sim_scene, table_box
from .render_check import clip, iou_3d, match
from .world import THIN_OBJECTS

STATES: tuple[str, ...] = (
    "object alone",
    "object held",
    "object touching",
    "thin object",
    "object moving fast",
    "hand alone",
    "hand holding",
)
"""The states the statistics are split by (an entity-frame can be in several)."""
FAST_MM_S = 400.0
"""Centre speed above which an object counts as moving fast (a transport or a tool stroke)."""
AGREE = 0.10
"""A noise-model statistic agrees with stage 2's within this fraction (see the module docstring)."""
HAND_IDS = (vocab.OBJECT_ID["RightHand"], vocab.OBJECT_ID["LeftHand"])


def systematic(params: NoiseParams) -> NoiseParams:
    """``params`` with every chance term off and its geometry terms kept (:meth:`NoiseParams.scaled` keeps them):
    what stage 2 on a perfect sensor and detector would show."""
    return params.scaled(0.0)


def entity_states(scene: SimScene, frames: Sequence[int]) -> dict[str, np.ndarray]:
    """``{state: bool [E, n]}`` for the clip ``frames`` of ``scene`` (see the module docstring)."""
    traj = scene.traj
    E = len(traj.class_ids)
    is_hand = np.isin(traj.class_ids, HAND_IDS)
    thin = np.array([scene.class_names[e] in THIN_OBJECTS for e in range(E)])
    torso, table = scene.body.torso, table_box(scene)
    t = np.asarray(frames, dtype=np.int64)
    true = traj.boxes[:, t]  # [E, n, 6]
    solids = np.broadcast_to(np.stack([torso, table])[:, None], (2, len(t), 6))
    gaps = box_gaps(np.concatenate([true, solids]))[:E]  # [E, E + 2, n]
    gaps[~is_hand, -1] = np.inf  # the table is cropped out of object clouds
    near = gaps <= CLUSTER_TOLERANCE_MM
    alone = ~near.any(axis=1)
    near_object = (near[:, :E] & ~is_hand[None, :, None]).any(axis=1)
    held = traj.held[:, t]
    speed = np.linalg.norm(_centre(true) - _centre(traj.boxes[:, np.maximum(t - 1, 0)]), axis=-1) * scene.fps
    obj = ~is_hand[:, None]
    return {
        "object alone": obj & alone,
        "object held": obj & held,
        "object touching": obj & ~held & near_object,
        "thin object": np.repeat(thin[:, None], len(t), axis=1),
        "object moving fast": obj & (speed > FAST_MM_S),
        "hand alone": ~obj & alone,
        "hand holding": ~obj & held,
    }


def _centre(b: np.ndarray) -> np.ndarray:
    return 0.5 * (b[..., 0::2] + b[..., 1::2])


@dataclass
class BoxTally:
    """Per state: the matched (observed, true) box pairs and the number of entity-frames."""

    pairs: dict[str, list[tuple[np.ndarray, np.ndarray]]]
    counts: dict[str, int]

    @classmethod
    def empty(cls) -> BoxTally:
        return cls({s: [] for s in STATES}, {s: 0 for s in STATES})

    def add(self, scene: SimScene, frames: Sequence[int], offsets, cls_ids, boxes, visible=None, states=None) -> None:
        """Add a clip: ``offsets``/``cls_ids``/``boxes`` are the observed flat arrays with frame ``i`` of the clip
        at ``offsets[i]:offsets[i+1]``; ``visible[E, n]`` says which entity-frames count (default: all);
        ``states``: :func:`entity_states` of the clip (or only some of its states), computed if not given."""
        states = entity_states(scene, frames) if states is None else states
        for i, t in enumerate(frames):
            s = slice(int(offsets[i]), int(offsets[i + 1]))
            true = scene.traj.boxes[:, t]
            m = match(true, scene.traj.class_ids, boxes[s], cls_ids[s])
            for state, mask in states.items():
                for e in np.flatnonzero(mask[:, i] & (True if visible is None else visible[:, i])):
                    self.counts[state] += 1
                    if m[e] >= 0:
                        self.pairs[state].append((boxes[s][m[e]], true[e]))

    def summary(self) -> dict[str, dict[str, float]]:
        """Per state: n, found, iou, size ratio x/y/z, centre shift x/y/z (mm), true extent x/y/z (mm)."""
        out = {}
        for state in STATES:
            n = self.counts[state]
            if not self.pairs[state]:
                out[state] = {"n": n, "found": 0.0 if n else float("nan")}
                continue
            obs = np.array([p[0] for p in self.pairs[state]])
            tru = np.array([p[1] for p in self.pairs[state]])
            ext_o, ext_t = obs[:, 1::2] - obs[:, 0::2], tru[:, 1::2] - tru[:, 0::2]
            shift = _centre(obs) - _centre(tru)
            row = {"n": n, "found": len(obs) / n, "iou": float(np.median(iou_3d(obs, tru)))}
            for a, axis in enumerate("xyz"):
                row[f"size_{axis}"] = float(np.median(ext_o[:, a] / np.maximum(ext_t[:, a], 1e-9)))
                row[f"shift_{axis}"] = float(np.median(shift[:, a]))
                row[f"extent_{axis}"] = float(np.median(ext_t[:, a]))
            out[state] = row
        return out


STATISTICS: tuple[str, ...] = ("iou", "size_x", "size_y", "size_z", "shift_x", "shift_y", "shift_z")
"""The statistics compared per state."""


def agrees(stat: str, model: float, stage2: float, extent: float) -> bool:
    """Whether the noise model's ``stat`` lies within :data:`AGREE` of stage 2's (see the module docstring)."""
    if stat.startswith("shift"):
        return abs(model - stage2) <= AGREE * extent
    return abs(model - stage2) <= AGREE * abs(stage2)


def observe_scene(scene: SimScene, params: NoiseParams, rng: np.random.Generator) -> Observed:
    """The noise model's stage-2 output for ``scene``'s true motion (as :func:`~.generate.simulate` calls it)."""
    from ..recording import parse_key
    from .subjects import SUBJECTS
    from .world import KITCHEN_OBJECTS, KITCHEN_TASKS, WORKSHOP_OBJECTS

    subject_id, task, _ = parse_key(scene.key)
    subject = SUBJECTS[vocab.SUBJECTS[subject_id - 1]]
    pool = KITCHEN_OBJECTS if task in KITCHEN_TASKS else WORKSHOP_OBJECTS
    context = tuple(sorted({o.class_name for o in scene.objects} | set(pool)))
    return observe(scene.traj, scene.body, subject, scene.fps, params, rng, context=context)


def default_recordings(n: int) -> list[str]:
    """``n`` recordings spread over the tasks and subjects (take 0, 1, ... in turn)."""
    keys = []
    for k in range(n):
        task = k % len(vocab.TASKS)
        subject = (k * 5 + k // len(vocab.TASKS)) % 6
        keys.append(f"{vocab.SUBJECTS[subject]}/{vocab.TASKS[task]}/take_{(k // len(vocab.TASKS)) % 10}")
    return keys


@dataclass
class RenderedClips:
    """Stage 2's side, computed once: the scenes, their clips, which entity-frames are in view, stage 2's tally."""

    scenes: list[SimScene]
    spans: list[list[int]]
    visible: list[np.ndarray | None]
    states: list[dict[str, np.ndarray]]
    stage2: BoxTally
    seed: int


def render_clips(
    keys: Sequence[str], *, frames: int = 60, seed: int = 1, render: RenderParams = CLEAN, progress: bool = False
) -> RenderedClips:
    """Render the clips of ``keys`` (``frames`` frames from the middle), run stages 2–3 on them and tally stage
    2's boxes. An entity-frame counts only where the rendered frame shows the entity (``min_visible_px``
    unoccluded pixels: what the camera cannot see is nobody's to find)."""
    from tqdm import tqdm

    from ..perception.pipeline import extract_recording
    from .render import Frame, render_recording

    out = RenderedClips([], [], [], [], BoxTally.empty(), seed)
    with tempfile.TemporaryDirectory(prefix="box-stats-") as tmp:
        for key in tqdm(keys, desc="rendering, stage 2", unit="rec", disable=not progress):
            scene = sim_scene(key, seed=seed, params=render)
            span = list(clip(scene, frames))
            E = len(scene.class_names)
            visible: list[np.ndarray] = []

            def count(t: int, frame: Frame, visible: list = visible, E: int = E) -> None:
                visible.append(np.bincount(frame.ids[frame.ids >= 0], minlength=E))

            path = render_recording(tmp, key, seed=seed, frames=span, params=render, scene=scene, on_frame=count,
                                    rgb=False)  # fmt: skip
            vis = (np.stack(visible, axis=1) >= render.min_visible_px) if visible else None
            rec = extract_recording(path, progress=False, with_labels=False)
            states = entity_states(scene, span)
            out.stage2.add(scene, span, rec.frame_offsets, rec.class_ids, rec.boxes, vis, states)
            out.states.append(states)
            out.scenes.append(scene)
            out.spans.append(span)
            out.visible.append(vis)
    return out


def model_tally(clips: RenderedClips, params: NoiseParams, states: Sequence[str] = STATES) -> BoxTally:
    """The noise model's side: its boxes (random terms off, :func:`systematic`) on the same clips, tallied (only
    ``states``)."""
    tally = BoxTally.empty()
    p = systematic(params)
    for n, (scene, span, vis, st) in enumerate(zip(clips.scenes, clips.spans, clips.visible, clips.states)):
        obs = observe_scene(scene, p, np.random.default_rng([clips.seed, n]))
        offs = obs.frame_offsets[span[0] : span[-1] + 2]
        tally.add(scene, span, offs, obs.class_ids, obs.boxes, vis, {s: st[s] for s in states})
    return tally


def run_box_stats(
    keys: Sequence[str],
    *,
    noise: NoiseParams | str = "default",
    frames: int = 60,
    seed: int = 1,
    render: RenderParams = CLEAN,
    progress: bool = False,
) -> dict[str, dict[str, dict[str, float]]]:
    """``{"stage 2": summary, "noise model": summary}`` over the clips of ``keys`` (see the module docstring)."""
    params = NOISE_PRESETS[noise] if isinstance(noise, str) else noise
    clips = render_clips(keys, frames=frames, seed=seed, render=render, progress=progress)
    return {"stage 2": clips.stage2.summary(), "noise model": model_tally(clips, params).summary()}


FITTED_TERMS: dict[str, tuple[str, ...]] = {
    "table_crop_mm": ("object alone",),
    "hold_merge": ("object held",),
    "contact_merge": ("object touching",),
    "hand_visible": ("hand alone", "hand holding"),
}
"""Each geometry term and the states whose face displacements fit it."""


def _axis_loss(model: dict, stage2: dict, axis: str) -> float:
    """Distance of the model's size ratio and centre shift on ``axis`` to stage 2's, in units of the agreement
    tolerance (:func:`agrees`: 10 % of the ratio, 10 % of the true extent)."""
    if f"size_{axis}" not in model or f"size_{axis}" not in stage2:
        return 0.0
    size = abs(model[f"size_{axis}"] - stage2[f"size_{axis}"]) / (AGREE * abs(stage2[f"size_{axis}"]))
    shift = abs(model[f"shift_{axis}"] - stage2[f"shift_{axis}"]) / (AGREE * max(stage2[f"extent_{axis}"], 1.0))
    return float(size + shift)


def _knobs(term: str) -> list[tuple[int | None, int, np.ndarray]]:
    """The fit's coordinates of one term, in the order they are fitted: (index into the term, or None for a
    scalar; the axis it moves; its grid). A merge's two faces of an axis are fitted twice, in turn."""
    if term == "table_crop_mm":
        return [(None, 1, np.arange(0.0, 12.01, 0.5))]
    if term == "hand_visible":
        return [(a, a, np.linspace(0.5, 1.0, 21)) for a in range(3)]
    grid = np.linspace(0.0, 1.0, 11)
    return [(f, a, grid) for a in range(3) for f in (2 * a, 2 * a + 1, 2 * a, 2 * a + 1)]


def fit_geometry(clips: RenderedClips, base: NoiseParams, progress: bool = False) -> NoiseParams:
    """``base`` with the geometry terms (:data:`FITTED_TERMS`) fitted to stage 2, one coordinate at a time: each
    value of its grid in turn, keeping the one whose size ratio and centre shift on its axis, in the term's states
    (weighted by their entity-frames), are nearest stage 2's; the other coordinates as fitted so far."""
    from tqdm import tqdm

    target = clips.stage2.summary()
    params = base
    knobs = [(term, k) for term in FITTED_TERMS for k in _knobs(term)]
    bar = tqdm(total=sum(len(k[2]) for _, k in knobs), desc="fitting geometry", disable=not progress)
    for term, (index, axis, grid) in knobs:
        best, best_loss = params, float("inf")
        for v in grid:
            if index is None:
                cand = replace(params, **{term: float(v)})
            else:
                values = list(getattr(params, term))
                values[index] = float(v)
                cand = replace(params, **{term: tuple(values)})
            summary = model_tally(clips, cand, FITTED_TERMS[term]).summary()
            loss = sum(target[s]["n"] * _axis_loss(summary[s], target[s], "xyz"[axis]) for s in FITTED_TERMS[term])
            bar.update()
            if loss < best_loss:
                best, best_loss = cand, loss
        params = best
    bar.close()
    return params


def format_box_stats(result: dict[str, dict[str, dict[str, float]]], tablefmt: str = "simple") -> tuple[str, int, int]:
    """The table (noise model beside stage 2, per state and statistic) and (agreeing, compared) counts."""
    from tabulate import tabulate

    s2, nm = result["stage 2"], result["noise model"]
    rows, agree, total = [], 0, 0
    for state in STATES:
        a, b = s2[state], nm[state]
        for stat in STATISTICS:
            if stat not in a or stat not in b:
                continue
            ext = a.get(f"extent_{stat[-1]}", 0.0) if stat.startswith("shift") else 0.0
            ok = agrees(stat, b[stat], a[stat], ext)
            agree, total = agree + ok, total + 1
            unit = " mm" if stat.startswith("shift") else ""
            rows.append([state, stat, f"{a[stat]:.3f}{unit}", f"{b[stat]:.3f}{unit}", "yes" if ok else "NO",
                         a["n"], f"{100 * a['found']:.0f}", f"{100 * b['found']:.0f}"])  # fmt: skip
    headers = ["state", "statistic", "stage 2", "noise model", "within 10 %", "entity-frames", "found % (s2)",
               "found % (model)"]  # fmt: skip
    table = tabulate(rows, headers=headers, disable_numparse=True, stralign="right", tablefmt=tablefmt)
    return table, agree, total


__all__ = [
    "AGREE",
    "FAST_MM_S",
    "STATES",
    "STATISTICS",
    "FITTED_TERMS",
    "BoxTally",
    "RenderedClips",
    "agrees",
    "default_recordings",
    "entity_states",
    "format_box_stats",
    "fit_geometry",
    "match",
    "model_tally",
    "observe_scene",
    "render_clips",
    "run_box_stats",
    "systematic",
]
