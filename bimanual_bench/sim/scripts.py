"""Demonstration scripts: what each hand does, with which object, for how long; and the ground truth it yields.

Each task has a fitted script chain per hand role (:data:`.calibration.SCRIPTS`): states ``action/object#k`` (the
k-th time this hand does that action with that object), transition counts and a log-normal duration per state, in
seconds for a subject of speed 1. A recording's script is one walk of the dominant hand's chain and one of the
support hand's, from ``START`` to ``END``, so the real order of actions comes out as the real demonstrations have
it (approach, lift, use, place, retreat; the support hand holding; repeats such as a second unscrewing).

The two hands are then coupled as in the real recordings:

- both start with the same idle (``INITIAL_IDLE``: one draw for the dominant hand, the support hand's differs by a
  small log-normal factor);
- the hands end their last segment nearly together (``END_OFFSET``: the support hand's end minus the dominant
  hand's, drawn per recording). The mismatch is removed by stretching one hand's *elastic* segments (holds, idles,
  the tool actions) and shrinking the other's by the same factor (at most x1.6), so that neither hand's durations
  are biased;
- after the later hand's last segment comes one more segment (``FINAL_SEGMENT``, the one the calibration file
  lacks) in which both hands rest: idle to the recording's last frame.

Ground truth is the script's segment boundaries in the KIT key-frame format. The motion follows the same script, but
with every inner boundary shifted by the annotator jitter (see :class:`.noise.NoiseParams.label_jitter_s`): where a
person marks "lift starts" and where the hand's motion starts are not the same frame.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import vocab
from .calibration import END_OFFSET, FINAL_SEGMENT, INITIAL_IDLE, SCRIPTS
from .subjects import Subject

ROLES: tuple[str, str] = ("dominant", "support")
ELASTIC: frozenset[str] = frozenset({"hold", "idle", "stir", "screw", "wipe", "saw", "hammer", "cut", "pour", "drink"})
"""Actions whose length follows the other hand's pace (the support hand holds as long as the stirring lasts)."""
MAX_STRETCH = 1.6
MAX_STATES = 120
"""A walk longer than this stops (never reached by the fitted chains; a guard, not a parameter)."""
IDLE = vocab.ACTION_ID["idle"]


@dataclass(frozen=True)
class Segment:
    """``action`` (id) with ``obj`` (a class name, or ``None``) over frames ``[start, end)``."""

    action: int
    obj: str | None
    start: int
    end: int


@dataclass(frozen=True)
class HandScript:
    segments: tuple[Segment, ...]
    """The labelled segments (ground truth), the final idle included."""
    motion: tuple[Segment, ...]
    """The same segments with the motion's own boundaries (annotator jitter applied)."""

    @property
    def keyframes(self) -> tuple:
        """The KIT ground-truth array ``[k0, a0, k1, ..., kn]`` (last key = frameCount - 1)."""
        out: list = []
        for s in self.segments:
            out += [s.start, s.action]
        out.append(self.segments[-1].end - 1)
        return tuple(out)


@dataclass(frozen=True)
class RecordingScript:
    hands: tuple[HandScript, HandScript]
    """Index 0 = the subject's right hand, 1 = left (``vocab.HANDS``)."""
    num_frames: int
    fps: int

    def used_classes(self) -> set[str]:
        return {s.obj for h in self.hands for s in h.segments if s.obj is not None}


def parse_state(state: str) -> tuple[int, str | None]:
    """``"lift/bottle#2"`` -> (lift id, ``"bottle"``); ``"idle#1"`` -> (idle id, ``None``)."""
    body = state.split("#", 1)[0]
    action, _, obj = body.partition("/")
    return vocab.ACTION_ID[action], (obj or None)


def walk(table: dict, rng: np.random.Generator) -> list[str]:
    """One walk of a script chain from ``START`` to ``END`` (the states in between)."""
    out: list[str] = []
    state = "START"
    while len(out) < MAX_STATES:
        nxt = table[state][2]
        counts = np.array([c for _, c in nxt], dtype=np.float64)
        k = int(np.searchsorted(np.cumsum(counts), rng.random() * counts.sum(), side="right"))
        state = nxt[min(k, len(nxt) - 1)][0]
        if state == "END":
            break
        out.append(state)
    return out


def _lognormal(rng: np.random.Generator, median: float, sigma: float) -> float:
    return float(median * np.exp(sigma * np.clip(rng.standard_normal(), -2.5, 2.5)))


def _sync(dur: list[np.ndarray], elastic: list[np.ndarray], offset: float) -> None:
    """Scale elastic durations so that support end - dominant end = ``offset`` (in place; bounded stretch)."""
    d, s = dur
    ed, es = (float(x[e].sum()) for x, e in zip(dur, elastic))
    rd, rs = float(d.sum()) - ed, float(s.sum()) - es
    b = rd - rs + offset
    if ed > 0 and es > 0:
        f = (-b + np.sqrt(b * b + 4 * ed * es)) / (2 * ed)  # ed f^2 + b f - es = 0: d stretched by f, s by 1/f
        f = float(np.clip(f, 1 / MAX_STRETCH, MAX_STRETCH))
        d[elastic[0]] *= f
        s[elastic[1]] /= f
    elif es > 0:
        s[elastic[1]] *= float(np.clip((rd + offset - rs) / es, 1 / MAX_STRETCH, MAX_STRETCH))
    elif ed > 0:
        d[elastic[0]] *= float(np.clip((rs - offset - rd) / ed, 1 / MAX_STRETCH, MAX_STRETCH))


def _boundaries(seconds: np.ndarray, fps: int) -> np.ndarray:
    """Frame boundaries [0, b1, ..., bn] of consecutive durations, every segment at least one frame long."""
    b = np.rint(np.concatenate(([0.0], np.cumsum(seconds))) * fps).astype(np.int64)
    for i in range(1, len(b)):
        if b[i] <= b[i - 1]:
            b[i] = b[i - 1] + 1
    return b


def _jitter(bounds: np.ndarray, sd_frames: float, rng: np.random.Generator) -> np.ndarray:
    """Inner boundaries shifted by rounded normal jitter, each kept between its neighbours' midpoints."""
    out = bounds.copy()
    if sd_frames <= 0 or len(bounds) < 3:
        return out
    shift = np.rint(rng.normal(0.0, sd_frames, size=len(bounds) - 2)).astype(np.int64)
    lo = (bounds[:-2] + bounds[1:-1] + 1) // 2
    hi = (bounds[1:-1] + bounds[2:]) // 2
    out[1:-1] = np.clip(bounds[1:-1] + shift, np.minimum(lo, bounds[1:-1]), np.maximum(hi, bounds[1:-1]))
    return out


def sample_script(
    task: str, subject: Subject, fps: int, rng: np.random.Generator, *, label_jitter_s: float = 0.0
) -> RecordingScript:
    """One recording's script for both hands (see the module docstring)."""
    chains = SCRIPTS[task]
    states = [walk(chains[role], rng) for role in ROLES]
    dur = []
    for role, walk_states in zip(ROLES, states):
        table = chains[role]
        dur.append(
            np.array([_lognormal(rng, table[s][0], table[s][1]) * subject.speed for s in walk_states], dtype=float)
        )
    # The shared initial idle.
    med, sig, jit = INITIAL_IDLE[task]
    first = _lognormal(rng, med, sig) * subject.speed
    for k, role_states in enumerate(states):
        if role_states and role_states[0].startswith("idle"):
            dur[k][0] = first if k == 0 else first * float(np.exp(jit * np.clip(rng.standard_normal(), -2.5, 2.5)))
    parsed = [[parse_state(s) for s in role_states] for role_states in states]
    elastic = [
        np.array([vocab.ACTIONS[a] in ELASTIC and i > 0 for i, (a, _) in enumerate(p)], dtype=bool) for p in parsed
    ]
    o_med, o_sd = END_OFFSET[task]
    _sync(dur, elastic, o_med + o_sd * float(np.clip(rng.standard_normal(), -2.5, 2.5)))

    bounds = [_boundaries(d, fps) for d in dur]
    end = max(int(b[-1]) for b in bounds)
    tail = max(2, int(round(_lognormal(rng, *FINAL_SEGMENT) * fps)))
    num_frames = end + tail

    by_role = []
    for p, b in zip(parsed, bounds):
        b = np.append(b, num_frames)  # the final idle, to the end
        acts = [a for a, _ in p] + [IDLE]
        objs = [o for _, o in p] + [None]
        segs = tuple(Segment(a, o, int(b[i]), int(b[i + 1])) for i, (a, o) in enumerate(zip(acts, objs)))
        mb = _jitter(b, label_jitter_s * fps, rng)
        motion = tuple(Segment(a, o, int(mb[i]), int(mb[i + 1])) for i, (a, o) in enumerate(zip(acts, objs)))
        by_role.append(HandScript(segments=segs, motion=motion))
    hands = [None, None]
    hands[subject.dominant] = by_role[0]
    hands[subject.support] = by_role[1]
    return RecordingScript(hands=(hands[0], hands[1]), num_frames=num_frames, fps=fps)
