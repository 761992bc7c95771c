"""Generating simulated recordings: script, scene, motion, perception, relations, ground truth.

Every recording draws from its own random streams, derived with :class:`numpy.random.SeedSequence` from the dataset
seed and the recording's number (``(subject-1)*90 + (task-1)*10 + take``), one independent stream per stage
(script, scene, motion, perception). No global random state is used, so the same seed gives bit-identical
recordings in any order, in any process; and a recording's labels do not depend on its noise (the noise-free
dataset has the same scripts as the noisy one).
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass

import numpy as np

from .. import vocab
from ..kit.labels import decode_labels
from ..kit.metadata import default_metadata
from ..perception.relations import compute_relation_bits
from ..recording import Recording, parse_key, recording_number
from ..registry import get_sim_spec
from .datasets import check_keys, recording_fps
from .motion import Trajectories, simulate_motion
from .noise import NOISE_PRESETS, NoiseParams, observe
from .scripts import RecordingScript, sample_script
from .subjects import SUBJECTS, Subject
from .world import (
    CAMERA_TILT_DEG,
    KITCHEN_OBJECTS,
    KITCHEN_TASKS,
    TABLE_TOP_Y,
    WORKSHOP_OBJECTS,
    Body,
    build_scene,
    make_body,
)

_STAGES = ("script", "scene", "motion", "perception")


def streams(seed: int, key: str) -> dict[str, np.random.Generator]:
    """The independent random generators of one recording's stages."""
    ss = np.random.SeedSequence(entropy=int(seed), spawn_key=(recording_number(key),))
    return {name: np.random.default_rng(child) for name, child in zip(_STAGES, ss.spawn(len(_STAGES)))}


def camera_setup(seed: int, subject: int) -> dict[str, int]:
    """The cam-norm entry of a subject's recording session: camera tilt and the table's position (mm)."""
    rng = np.random.default_rng(np.random.SeedSequence(entropy=int(seed), spawn_key=(10_000 + subject,)))
    return {
        "angle": int(round(CAMERA_TILT_DEG + rng.uniform(-1.4, 1.4))),
        "offset_rl": int(round(SUBJECTS[vocab.SUBJECTS[subject - 1]].body_x + rng.normal(40.0, 15.0))),
        "offset_h": int(round(TABLE_TOP_Y - 10.0 + rng.normal(0.0, 12.0))),
        "offset_d": int(round(-1300.0 + rng.normal(0.0, 20.0))),
    }


def cam_norm(seed: int) -> dict:
    """The ``bimacs_rgbd_data_cam_norm.json`` content: one entry per subject session (keys 90, 180, ..., 540)."""
    return {
        "key_indices": [90 * s for s in range(1, 7)],
        "map": {str(90 * s): camera_setup(seed, s) for s in range(1, 7)},
    }


def _noise(dataset_id: str | None, noise: NoiseParams | str | None) -> NoiseParams:
    if isinstance(noise, NoiseParams):
        return noise
    if noise is None:
        noise = get_sim_spec(dataset_id).sim.noise if dataset_id else "default"
    try:
        return NOISE_PRESETS[noise]
    except KeyError:
        raise ValueError(f"unknown noise preset {noise!r}; expected one of {list(NOISE_PRESETS)}") from None


def generate_script(key: str, *, seed: int, noise: NoiseParams | str = "default") -> RecordingScript:
    """Only the script (and so the ground truth) of a recording: cheap, and equal to the full recording's."""
    subject, task, _ = parse_key(key)
    params = _noise(None, noise)
    return sample_script(
        task,
        SUBJECTS[vocab.SUBJECTS[subject - 1]],
        recording_fps(key),
        streams(seed, key)["script"],
        label_jitter_s=params.label_jitter_s,
    )


def relations_of(frame_offsets: np.ndarray, boxes: np.ndarray, past_boxes: np.ndarray) -> np.ndarray:
    """The flat per-pair relation masks of a recording, from the project's relation engine (``mode="kit"``).

    All frames at once: each frame's instances are padded to the recording's largest frame with NaN boxes (absent
    objects have no relation), and the ``n_t x n_t`` block of each frame is kept, row-major.
    """
    counts = np.diff(frame_offsets)
    T = len(counts)
    n = int(counts.max()) if T else 0
    if n == 0:
        return np.zeros(0, dtype=np.uint16)
    t_idx = np.repeat(np.arange(T), counts)
    slot = np.arange(len(t_idx)) - frame_offsets[t_idx]
    cur = np.full((T, n, 6), np.nan)
    past = np.full((T, n, 6), np.nan)
    cur[t_idx, slot] = boxes
    past[t_idx, slot] = past_boxes
    bits = compute_relation_bits(cur, past, mode="kit")
    keep = np.arange(n)[None, :] < counts[:, None]  # [T, n]
    return bits[keep[:, :, None] & keep[:, None, :]]


@dataclass(frozen=True, eq=False)
class Staged:
    """The noise-free stages of one recording: script, scene, body and motion (and the labels they give).

    They draw only from the script, scene and motion streams, so they are the same under every perception noise
    with the same ``label_jitter_s``: each corrupted version of a dataset is :func:`perceive` of the same stages.
    Their arrays are read-only (:func:`stage` marks them), so reusing them cannot carry one version into another.
    """

    key: str
    fps: int
    subject: Subject
    body: Body
    traj: Trajectories
    context: tuple[str, ...]
    labels: np.ndarray
    keyframes: tuple

    @property
    def nbytes(self) -> int:
        """The bytes of its arrays (what :data:`STAGED_MEMO_BYTES` bounds)."""
        t = self.traj
        return t.boxes.nbytes + t.held.nbytes + t.class_ids.nbytes + self.labels.nbytes


def stage(key: str, *, seed: int, label_jitter_s: float) -> Staged:
    """The noise-free stages of recording ``key`` (the first half of :func:`simulate`)."""
    subject_id, task, _ = parse_key(key)
    subject = SUBJECTS[vocab.SUBJECTS[subject_id - 1]]
    fps = recording_fps(key)
    rng = streams(seed, key)
    script = sample_script(task, subject, fps, rng["script"], label_jitter_s=label_jitter_s)
    table_y = camera_setup(seed, subject_id)["offset_h"] + 10.0
    body = make_body(subject, table_y, rng["scene"])
    objects = build_scene(task, script.used_classes(), body, rng["scene"])
    traj = simulate_motion(task, script, objects, body, subject, rng["motion"])
    pool = KITCHEN_OBJECTS if task in KITCHEN_TASKS else WORKSHOP_OBJECTS
    context = tuple(sorted({o.class_name for o in objects} | set(pool)))
    T = script.num_frames
    keyframes = tuple(h.keyframes for h in script.hands)
    labels = np.stack([decode_labels(list(kf), T, hand=hand) for kf, hand in zip(keyframes, vocab.HANDS)])
    for a in (traj.boxes, traj.held, traj.class_ids, labels, body.torso, body.mouth, body.rest):
        a.setflags(write=False)
    return Staged(key, fps, subject, body, traj, context, labels, keyframes)


def perceive(staged: Staged, *, seed: int, noise: NoiseParams) -> Recording:
    """The recording of ``staged`` under perception noise ``noise`` (the second half of :func:`simulate`): the
    perception stream's draws, the pipeline's output and the relations."""
    key, fps = staged.key, staged.fps
    obs = observe(
        staged.traj, staged.body, staged.subject, fps, noise, streams(seed, key)["perception"], context=staged.context
    )
    relations = relations_of(obs.frame_offsets, obs.boxes, obs.past_boxes)
    T = staged.labels.shape[1]
    return Recording(
        key=key,
        fps=float(fps),
        frame_offsets=obs.frame_offsets,
        class_ids=obs.class_ids,
        instance_ids=obs.instance_ids,
        instance_names=obs.instance_names,
        boxes=obs.boxes,
        past_boxes=obs.past_boxes,
        certainties=obs.certainties,
        detector_class=obs.detector_class,
        colours=obs.colours,
        relations=relations,
        labels=staged.labels.copy(),
        label_keyframes=staged.keyframes,
        metadata=default_metadata(T, fps),
    )


STAGED_MEMO_BYTES = 256 * 2**20
"""The most the process's memo of noise-free stages (:func:`simulate` with ``reuse_stages``) holds: 256 MiB. All
540 recordings of ``bimacs-sim-v2`` take about 70 MB (their true boxes, float64 ``[E, T, 6]``), so they fit."""
_STAGED: dict[tuple[str, int, float], Staged] = {}
_staged_bytes = 0  # the bytes _STAGED holds, kept by staged() and clear_staged(), its only writers


def staged(key: str, *, seed: int, label_jitter_s: float) -> Staged:
    """:func:`stage`, kept in the process's memo (oldest first out beyond :data:`STAGED_MEMO_BYTES`)."""
    global _staged_bytes
    memo_key = (key, int(seed), float(label_jitter_s))
    hit = _STAGED.get(memo_key)
    if hit is None:
        hit = _STAGED[memo_key] = stage(key, seed=seed, label_jitter_s=label_jitter_s)
        _staged_bytes += hit.nbytes
        while _staged_bytes > STAGED_MEMO_BYTES and len(_STAGED) > 1:
            _staged_bytes -= _STAGED.pop(next(iter(_STAGED))).nbytes
    return hit


def clear_staged() -> None:
    """Empty the process's memo of noise-free stages."""
    global _staged_bytes
    _STAGED.clear()
    _staged_bytes = 0


def simulate(key: str, *, seed: int, noise: NoiseParams | str = "default", reuse_stages: bool = False) -> Recording:
    """One simulated recording, by key, seed and noise (a preset name or :class:`NoiseParams`).

    ``reuse_stages`` takes the noise-free stages (script, scene, motion) from the process's memo (:func:`staged`):
    generating many noise versions of the same recordings (the robustness track) then simulates motion once per
    recording. The output is the same, bit for bit, either way.
    """
    params = _noise(None, noise)
    make = staged if reuse_stages else stage
    return perceive(make(key, seed=seed, label_jitter_s=params.label_jitter_s), seed=seed, noise=params)


def generate_recording(dataset_id: str, key: str, *, seed: int | None = None) -> Recording:
    """One recording of a simulated dataset (its default seed unless ``seed`` is given)."""
    ds = get_sim_spec(dataset_id).sim
    check_keys(dataset_id, [key])
    return simulate(key, seed=ds.seed if seed is None else seed, noise=ds.noise)


def _generate_one(args: tuple[str, int, str | NoiseParams, bool]) -> Recording:
    key, seed, noise, reuse_stages = args
    return simulate(key, seed=seed, noise=noise, reuse_stages=reuse_stages)


def iter_dataset(
    dataset_id: str,
    *,
    seed: int | None = None,
    keys: Sequence[str] | None = None,
    processes: int = 1,
    progress: bool = False,
    noise: NoiseParams | None = None,
    desc: str | None = None,
    reuse_stages: bool = False,
) -> Iterator[Recording]:
    """The recordings of a simulated dataset one by one, in key order (optionally only ``keys``).

    ``processes > 1`` generates in a process pool (the output is the same, bit for bit). ``noise`` replaces the
    dataset's noise (a corrupted version of it: :mod:`.corruptions`); the scripts, scenes and motions stay its own.
    ``reuse_stages`` (serial generation only) keeps those noise-free stages in this process's memo for the next
    noise version (:func:`simulate`).
    """
    from tqdm import tqdm

    ds = get_sim_spec(dataset_id).sim
    seed = ds.seed if seed is None else int(seed)
    keys = ds.keys if keys is None else tuple(keys)
    check_keys(dataset_id, keys)
    reuse = bool(reuse_stages) and processes <= 1  # a pool's processes end with the call: nothing to reuse
    jobs = [(k, seed, ds.noise if noise is None else noise, reuse) for k in keys]
    bar = tqdm(total=len(jobs), desc=desc or f"simulating {dataset_id}", unit="rec", disable=not progress)
    try:
        if processes <= 1:
            for job in jobs:
                yield _generate_one(job)
                bar.update()
        else:
            with ProcessPoolExecutor(max_workers=processes) as pool:
                for rec in pool.map(_generate_one, jobs, chunksize=4):
                    yield rec
                    bar.update()
    finally:
        bar.close()


def generate_dataset(
    dataset_id: str,
    *,
    seed: int | None = None,
    progress: bool = False,
    processes: int = 1,
    noise: NoiseParams | None = None,
    desc: str | None = None,
    reuse_stages: bool = False,
) -> list[Recording]:
    """All recordings of a simulated dataset in memory, in key order (``noise``, ``reuse_stages``: as for
    :func:`iter_dataset`)."""
    it = iter_dataset(
        dataset_id, seed=seed, progress=progress, processes=processes, noise=noise, desc=desc, reuse_stages=reuse_stages
    )
    return list(it)
