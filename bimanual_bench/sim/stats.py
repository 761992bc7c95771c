"""Label statistics of simulated recordings beside the real figures the calibration used.

The real figures (:mod:`.calibration`) come from a file that lacks each hand's last segment, so by default the
simulated ones are counted the same way (``drop_last=True``): every labelled segment of each hand except its last
one (in the simulator that is always the final idle). Shares are of labelled frames; lengths are in frames at each
recording's native rate, so 15 fps and 30 fps recordings mix as in the real dataset.
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Iterable
from dataclasses import dataclass, field

import numpy as np

from .. import vocab
from ..recording import Recording, parse_key
from .calibration import (
    REAL_ACTION_SHARE,
    REAL_MEDIAN_SEGMENT,
    REAL_TASK_ACTION_SHARE,
    REAL_TASK_ACTIONS,
    REAL_TASK_MEDIAN_SEGMENT,
)

SHARE_TOLERANCE = 0.03
"""Realism: each action's share of labelled frames within +-3 percentage points of the real share."""
MEDIAN_FACTOR = 1.5
"""Realism: each action's median segment length within a factor 1.5 of the real one."""


@dataclass
class LabelStatistics:
    """Segment lengths per action, overall and per task (from key-frame arrays)."""

    lengths: dict[str, list[int]] = field(default_factory=lambda: defaultdict(list))
    task_lengths: dict[str, dict[str, list[int]]] = field(
        default_factory=lambda: defaultdict(lambda: defaultdict(list))
    )
    recordings: int = 0

    def add(self, task: str, keyframes: Iterable, *, drop_last: bool = True) -> None:
        kf = list(keyframes)
        keys = kf[0::2]
        acts = kf[1::2]
        n = len(acts) - 1 if drop_last else len(acts)
        for i in range(n):
            if acts[i] is None:
                continue
            end = keys[i + 1] + (1 if (i == len(acts) - 1) else 0)  # the last key frame belongs to the last segment
            name = vocab.ACTIONS[acts[i]]
            self.lengths[name].append(end - keys[i])
            self.task_lengths[task][name].append(end - keys[i])

    def share(self, task: str | None = None) -> dict[str, float]:
        src = self.lengths if task is None else self.task_lengths[task]
        total = sum(sum(v) for v in src.values())
        return {a: (sum(src[a]) / total if total else 0.0) for a in vocab.ACTIONS if a in src}

    def median(self, task: str | None = None) -> dict[str, float]:
        src = self.lengths if task is None else self.task_lengths[task]
        return {a: float(np.median(src[a])) for a in vocab.ACTIONS if src.get(a)}

    def actions(self, task: str) -> tuple[str, ...]:
        return tuple(a for a in vocab.ACTIONS if self.task_lengths[task].get(a))

    def frames(self) -> int:
        return int(sum(sum(v) for v in self.lengths.values()))


def label_statistics(recordings: Iterable[Recording], *, drop_last: bool = True) -> LabelStatistics:
    """Statistics of the recordings' ground truth (``label_keyframes``), counted like the calibration file."""
    stats = LabelStatistics()
    for rec in recordings:
        _, task, _ = parse_key(rec.key)
        if rec.label_keyframes is None:
            continue
        stats.recordings += 1
        for kf in rec.label_keyframes:
            stats.add(task, kf, drop_last=drop_last)
    return stats


def realism_rows(stats: LabelStatistics, task: str | None = None) -> list[dict]:
    """One row per action: real and simulated share and median length, and whether each is within tolerance."""
    real_share = REAL_ACTION_SHARE if task is None else REAL_TASK_ACTION_SHARE[task]
    real_median = REAL_MEDIAN_SEGMENT if task is None else REAL_TASK_MEDIAN_SEGMENT[task]
    share = stats.share(task)
    median = stats.median(task)
    rows = []
    for a in vocab.ACTIONS:
        if a not in real_share and a not in share:
            continue
        rs, ss = real_share.get(a, 0.0), share.get(a, 0.0)
        rm, sm = real_median.get(a), median.get(a)
        rows.append(
            {
                "action": a,
                "real_share": rs,
                "sim_share": ss,
                "share_ok": abs(ss - rs) <= SHARE_TOLERANCE,
                "real_median": rm,
                "sim_median": sm,
                "median_ok": bool(rm and sm and 1 / MEDIAN_FACTOR <= sm / rm <= MEDIAN_FACTOR),
            }
        )
    return rows


def realism_report(stats: LabelStatistics) -> dict:
    """Everything ``sim stats`` shows: overall and per-task rows, action sets, and whether realism holds."""
    overall = realism_rows(stats)
    tasks = {t: realism_rows(stats, t) for t in vocab.TASKS if stats.task_lengths.get(t)}
    action_sets = {
        t: {
            "real": list(REAL_TASK_ACTIONS[t]),
            "sim": list(stats.actions(t)),
            "equal": stats.actions(t) == REAL_TASK_ACTIONS[t],
        }
        for t in tasks
    }
    return {
        "recordings": stats.recordings,
        "labelled_frames": stats.frames(),
        "overall": overall,
        "tasks": tasks,
        "action_sets": action_sets,
        "realistic": all(r["share_ok"] and r["median_ok"] for r in overall)
        and all(v["equal"] for v in action_sets.values()),
    }


def dataset_label_statistics(dataset_id: str, *, seed: int | None = None, drop_last: bool = True) -> LabelStatistics:
    """Label statistics of a whole simulated dataset from its scripts alone (fast: no motion, no perception).

    The scripts are the ones the full recordings are made from, so the statistics equal those of
    ``label_statistics(generate_dataset(dataset_id))``.
    """
    from ..registry import get_sim_spec
    from .generate import generate_script

    ds = get_sim_spec(dataset_id).sim
    seed = ds.seed if seed is None else int(seed)
    stats = LabelStatistics()
    for key in ds.keys:
        _, task, _ = parse_key(key)
        script = generate_script(key, seed=seed, noise=ds.noise)
        stats.recordings += 1
        for hand in script.hands:
            stats.add(task, hand.keyframes, drop_last=drop_last)
    return stats
