"""Motion: the true 3D boxes of both hands and every object, frame by frame, from a recording's script.

Planning is a short discrete-event pass over the two hands' segments in time order (one Python step per segment).
At the start of each segment the hand decides where it goes, from the world as it is at that moment: an approach
ends at the object's grasp point, a lift raises what the hand holds, a place puts it down near where it came from,
a retreat returns the hand to its rest pose, and each tool action moves the held object to where it acts:

- stir: the whisk turns upright, its lower part inside the bowl, and circles there;
- pour: the container moves above the target (the main bowl, or the cup) and tilts, so its box extents change;
- cut: strokes of the knife over the banana on the board; hammer: strikes down onto the wood; saw: back and forth
  across the end of the wood; screw: the screwdriver upright on the hard drive, small turning motions;
- wipe: the sponge sweeps along the table; drink: the cup goes up to the mouth and tilts;
- hold: the support hand keeps its object still (on the table, or in the air if lifted), with a slight tremor.

A lifted object moves with its hand at a fixed grasp offset (the offset and the box turn smoothly when the grip
changes, e.g. the whisk turning upright). Objects let go of above the table drop onto what is below them.

Rendering is vectorised: every hand segment is a minimum-jerk transfer (``10s^3 - 15s^4 + 6s^5``) from where the
hand was to where it goes, over the first part (``reach``) of the segment, plus the action's oscillation under a
smooth envelope that is zero at both ends, so positions are continuous across segments.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .. import vocab
from .scripts import RecordingScript
from .subjects import Subject
from .world import MAIN_CONTAINER, UPRIGHT_TOOLS, WORK_PIECE, Body, SceneObject

A = vocab.ACTION_ID
HANDLED_TOOLS = frozenset({"knife", "screwdriver", "whisk", "hammer", "saw", "sponge", "banana"})
"""Objects grasped at one end from above (the rest are grasped at the side)."""
ENVELOPE_S = 0.25
"""Ramp of an action's oscillation at each end of its segment."""
DROP_FRAMES_S = 0.2
"""How long a dropped object takes to land."""


def min_jerk(s: np.ndarray) -> np.ndarray:
    return s * s * s * (10.0 - 15.0 * s + 6.0 * s * s)


@dataclass
class HandPiece:
    f0: int
    f1: int
    p0: np.ndarray
    p1: np.ndarray
    reach: float
    osc: str
    amp: float
    freq: float
    phase: np.ndarray

    def base_at(self, f: float) -> np.ndarray:
        s = np.clip((f - self.f0 + 1) / max(1.0, (self.f1 - self.f0) * self.reach), 0.0, 1.0)
        return self.p0 + (self.p1 - self.p0) * float(min_jerk(np.asarray(s)))


@dataclass
class ObjPiece:
    f0: int
    f1: int
    hand: int  # -1: free
    off0: np.ndarray  # held: object centre minus hand centre; free: position
    off1: np.ndarray
    ext0: np.ndarray
    ext1: np.ndarray
    reach: float
    tilt: float = 0.0  # peak tilt, degrees (pour, drink)


@dataclass
class _Obj:
    obj: SceneObject
    holder: int = -1
    pos: np.ndarray = None  # free position
    off: np.ndarray = None  # held offset
    ext: np.ndarray = None
    pieces: list = field(default_factory=list)
    since: int = 0


@dataclass(frozen=True)
class Trajectories:
    """True boxes of all entities: the two hands (right, left) first, then the scene's objects in order."""

    class_ids: np.ndarray  # int8 [E]
    boxes: np.ndarray  # float64 [E, T, 6] (x0, x1, y0, y1, z0, z1)
    held: np.ndarray  # bool [E, T]: object in a hand (hands: holding something)
    labels: tuple[str, ...]


def _upright(ext: np.ndarray) -> np.ndarray:
    return np.array([ext[1], ext[0], ext[2]])


def _tilted(ext: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """Extents [n, 3] of a box of extents [n, 3] rotated by ``theta`` (radians, [n]) about the z axis."""
    c, s = np.abs(np.cos(theta)), np.abs(np.sin(theta))
    out = ext.copy()
    out[:, 0] = ext[:, 0] * c + ext[:, 1] * s
    out[:, 1] = ext[:, 0] * s + ext[:, 1] * c
    return out


class Planner:
    """Plans and renders one recording's motion (see the module docstring)."""

    def __init__(
        self, task: str, script: RecordingScript, objects: list[SceneObject], body: Body, subject: Subject, rng
    ) -> None:
        self.task = task
        self.script = script
        self.body = body
        self.subject = subject
        self.rng = rng
        self.fps = script.fps
        self.T = script.num_frames
        self.hs = subject.hand_size
        self.objs = [_Obj(obj=o, pos=o.home.copy(), ext=o.size.copy()) for o in objects]
        self.by_label = {o.label: i for i, o in enumerate(objects)}
        self.pieces: list[list[HandPiece]] = [[], []]
        self.holding: list[set[int]] = [set(), set()]
        self.rest = body.rest
        self.amp = subject.amplitude

    # --- lookups -------------------------------------------------------------------------------------------------
    def resolve(self, segments) -> list[int | None]:
        """Scene object index of each segment's object class.

        Task 2 has two bowls: a bowl that is lifted, poured or placed within an episode (from one approach to the
        next) is the second bowl, the one poured from; the bowl that is held and stirred in is the first.
        """
        cuts = [k for k, s in enumerate(segments) if s.action == A["approach"]]
        second = set()
        for a, b in zip([0, *cuts], [*cuts, len(segments)]):
            episode = segments[a:b]
            if any(s.action in (A["lift"], A["pour"], A["place"]) for s in episode) and any(
                s.obj == "bowl" for s in episode
            ):
                second.update(range(a, b))
        out: list[int | None] = []
        for k, s in enumerate(segments):
            label = "bowl_b" if s.obj == "bowl" and k in second and "bowl_b" in self.by_label else s.obj
            out.append(None if label is None else self.by_label.get(label))
        return out

    def hand_base(self, h: int, f: float) -> np.ndarray:
        pieces = self.pieces[h]
        if not pieces:
            return self.rest[h].copy()
        for p in reversed(pieces):
            if p.f0 <= f:
                return p.base_at(min(f, p.f1 - 1))
        return pieces[0].p0.copy()

    def obj_pos(self, o: int, f: float) -> np.ndarray:
        st = self.objs[o]
        if st.holder >= 0:
            return self.hand_base(st.holder, f) + st.off
        return st.pos.copy()

    def side(self, h: int) -> float:
        return -1.0 if h == 0 else 1.0  # the right hand works from image-left

    def grasp(self, o: int, h: int, ext: np.ndarray, *, upright: bool = False) -> np.ndarray:
        """Hand centre minus object centre when hand ``h`` holds object ``o`` of extents ``ext``."""
        cls = self.objs[o].obj.class_name
        hs = self.hs
        if upright:
            return np.array([0.0, ext[1] / 2 + 0.2 * hs, 0.0])
        if cls in HANDLED_TOOLS:
            return np.array([self.side(h) * 0.35 * ext[0], ext[1] / 2 + 0.25 * hs, 0.0])
        return np.array([self.side(h) * (ext[0] / 2 + 0.25 * hs), 0.1 * ext[1], 0.0])

    def container(self, exclude: int | None) -> int | None:
        name = MAIN_CONTAINER.get(self.task)
        o = self.by_label.get(name) if name else None
        if o is None or o == exclude:
            for k, st in enumerate(self.objs):
                if k != exclude and st.obj.class_name in ("bowl", "cup") and not st.obj.distractor:
                    return k
            return None
        return o

    def work_piece(self) -> int | None:
        name = WORK_PIECE.get(self.task)
        return self.by_label.get(name) if name else None

    # --- object bookkeeping --------------------------------------------------------------------------------------
    def _close(self, o: int, f: int) -> None:
        """End object ``o``'s current free or held state at frame ``f``."""
        st = self.objs[o]
        if st.holder < 0:
            if f > st.since:
                st.pieces.append(
                    ObjPiece(st.since, f, -1, st.pos.copy(), st.pos.copy(), st.ext.copy(), st.ext.copy(), 1.0)
                )
        else:
            # a held piece may extend past f (the other hand takes over): cut it
            while st.pieces and st.pieces[-1].f0 >= f and st.pieces[-1].hand >= 0:
                st.pieces.pop()
            if st.pieces and st.pieces[-1].hand >= 0 and st.pieces[-1].f1 > f:
                st.pieces[-1].f1 = f
            self.holding[st.holder].discard(o)

    def attach(self, o: int, h: int, f: int) -> None:
        st = self.objs[o]
        if st.holder == h:
            return
        pos = self.obj_pos(o, f)
        self._close(o, f)
        off = pos - self.hand_base(h, f)
        limit = 0.5 * float(np.linalg.norm(st.ext)) + self.hs
        norm = float(np.linalg.norm(off))
        if norm > limit:  # not within reach: the grip snaps onto the object
            off = -self.grasp(o, h, st.ext)
        st.holder, st.off, st.since = h, off, f
        self.holding[h].add(o)

    def release(self, o: int, f: int, *, place_at: np.ndarray | None = None) -> None:
        st = self.objs[o]
        if st.holder < 0:
            return
        pos = self.obj_pos(o, f) if place_at is None else place_at
        self._close(o, f)
        st.holder = -1
        st.since = f
        if place_at is None:
            landing = self.landing(o, pos, st.ext)
            if abs(landing[1] - pos[1]) > 5.0:
                n = max(1, int(round(DROP_FRAMES_S * self.fps)))
                st.pieces.append(ObjPiece(f, f + n, -1, pos.copy(), landing.copy(), st.ext.copy(), st.ext.copy(), 1.0))
                st.since = f + n
                pos = landing
        st.pos = pos.copy()

    def landing(self, o: int, pos: np.ndarray, ext: np.ndarray) -> np.ndarray:
        """Where an object let go of at ``pos`` comes to rest: on the table or on a free object below it."""
        y = self.body.table_y + ext[1] / 2
        for k, st in enumerate(self.objs):
            if k == o or st.holder >= 0:
                continue
            c, e = st.pos, st.ext
            if abs(c[0] - pos[0]) < (e[0] + ext[0]) / 2 and abs(c[2] - pos[2]) < (e[2] + ext[2]) / 2:
                top = c[1] + e[1] / 2
                if top <= pos[1] + 1.0:
                    y = max(y, top + ext[1] / 2 - 5.0)
        return np.array([pos[0], min(y, pos[1]), pos[2]])

    def held_piece(
        self, o: int, f0: int, f1: int, off1: np.ndarray, ext1: np.ndarray, reach: float, tilt: float = 0.0
    ) -> None:
        st = self.objs[o]
        st.pieces.append(
            ObjPiece(f0, f1, st.holder, st.off.copy(), off1.copy(), st.ext.copy(), ext1.copy(), reach, tilt)
        )
        st.off, st.ext = off1.copy(), ext1.copy()

    # --- planning ------------------------------------------------------------------------------------------------
    def plan(self) -> None:
        motions = [self.script.hands[h].motion for h in range(2)]
        targets = [self.resolve(motions[h]) for h in range(2)]
        events = sorted(
            ((seg.start, h, k) for h in range(2) for k, seg in enumerate(motions[h])), key=lambda e: (e[0], e[1])
        )
        for _, h, k in events:
            seg = motions[h][k]
            self.plan_segment(h, seg.action, targets[h][k], seg.start, seg.end)
        for o in range(len(self.objs)):
            st = self.objs[o]
            if st.holder < 0:
                self._close(o, self.T)
            else:
                last = st.pieces[-1] if st.pieces else None
                if last is None or last.f1 < self.T:  # held to the end: keep it with the hand
                    self.held_piece(o, last.f1 if last else st.since, self.T, st.off, st.ext, 1.0)

    def _piece(self, h, f0, f1, p0, p1, reach, osc="tremor", amp=2.5, freq=0.5) -> None:
        phase = self.rng.uniform(0.0, 2 * np.pi, size=3)
        self.pieces[h].append(HandPiece(f0, f1, p0, p1, reach, osc, amp * self.amp, freq, phase))

    def plan_segment(self, h: int, action: int, o: int | None, f0: int, f1: int) -> None:
        rng = self.rng
        p0 = self.hand_base(h, f0)
        held = sorted(self.holding[h])
        if o is None and action not in (A["idle"], A["retreat"]):
            o = held[0] if held else self.container(None)
            if o is None:  # nothing to act on: stay
                self._piece(h, f0, f1, p0, p0.copy(), 1.0)
                return
        name = self.objs[o].obj.class_name if o is not None else None

        if action == A["idle"]:
            if held:
                self._piece(h, f0, f1, p0, p0.copy(), 1.0)
                for k in held:
                    self.held_piece(k, f0, f1, self.objs[k].off, self.objs[k].ext, 1.0)
            else:
                self._piece(h, f0, f1, p0, self.rest[h] + rng.normal(0, 8, 3) * [1, 0.2, 1], 0.7, amp=2.0)
            return

        if action == A["retreat"]:
            for k in held:
                self.release(k, f0)
            self._piece(h, f0, f1, p0, self.rest[h] + rng.normal(0, 12, 3) * [1, 0.2, 1], 1.0, osc="none")
            return

        if action == A["approach"]:
            st = self.objs[o]
            if st.holder == h:
                self._piece(h, f0, f1, p0, p0.copy(), 1.0)
                self.held_piece(o, f0, f1, st.off, st.ext, 1.0)
            else:
                at = self.obj_pos(o, f1 if st.holder < 0 else f0)
                self._piece(h, f0, f1, p0, at + self.grasp(o, h, st.ext), 1.0, osc="none")
            for k in held:
                if k != o:
                    self.held_piece(k, f0, f1, self.objs[k].off, self.objs[k].ext, 1.0)
            return

        if action == A["hold"] or (action == A["screw"] and name != "screwdriver"):
            st = self.objs[o]
            if st.holder == h:
                self._piece(h, f0, f1, p0, p0.copy(), 1.0, amp=2.0 if action == A["hold"] else 5.0, freq=0.6)
                self.held_piece(o, f0, f1, st.off, st.ext, 1.0)
            else:
                at = self.obj_pos(o, f0) + self.grasp(o, h, st.ext)
                self._piece(h, f0, f1, p0, at, 0.3, amp=1.5 if action == A["hold"] else 4.0)
            for k in held:
                if k != o:
                    self.held_piece(k, f0, f1, self.objs[k].off, self.objs[k].ext, 1.0)
            return

        # Every remaining action moves the object in the hand.
        self.attach(o, h, f0)
        for k in held:
            if k != o:
                self.held_piece(k, f0, f1, self.objs[k].off, self.objs[k].ext, 1.0)
        st = self.objs[o]
        rest_ext = st.obj.size
        if action == A["lift"]:
            if self.task == "task_7_w_free_hard_drive" and name == "harddrive":
                q = np.array([self.body.table_x - self.body.dom_sign * 70.0, self.body.table_y + 230.0, -1360.0])
                p1 = q - st.off
            else:
                up = rng.uniform(90.0, 150.0) * self.amp
                p1 = p0 + np.array([rng.normal(0, 15), up, rng.normal(20, 15)])
            self._piece(h, f0, f1, p0, p1, 1.0, osc="none")
            self.held_piece(o, f0, f1, st.off, st.ext, 1.0)
            return

        if action == A["place"]:
            home = st.obj.home
            q = home + np.array([rng.normal(0, 25), 0.0, rng.normal(0, 25)])
            q[1] = self.landing(o, np.array([q[0], 1e9, q[2]]), rest_ext)[1]
            off1 = -self.grasp(o, h, rest_ext)
            self._piece(h, f0, f1, p0, q - off1, 1.0, osc="none")
            self.held_piece(o, f0, f1, off1, rest_ext, 0.8)
            self.release(o, f1, place_at=q)
            return

        upright = name in UPRIGHT_TOOLS and action in (A["stir"], A["screw"])
        ext1 = _upright(rest_ext) if upright else rest_ext.copy()
        off1 = -self.grasp(o, h, ext1, upright=upright) if upright or not np.allclose(st.ext, ext1) else st.off
        tilt = 0.0
        osc, amp, freq, reach = "none", 0.0, 1.0, 0.3
        if action == A["pour"]:
            c = self.container(o)
            cpos = self.obj_pos(c, f0) if c is not None else p0 + st.off + np.array([0, -150.0, 0])
            cext = self.objs[c].ext if c is not None else np.zeros(3)
            tilt = rng.uniform(80.0, 110.0)
            tilted = _tilted(ext1[None, :], np.radians(np.array([tilt])))[0]
            lift = max(ext1[1], tilted[1]) / 2 + 20.0  # clear of the target, upright and tilted
            q = cpos + np.array([self.side(h) * (cext[0] / 2 + 25.0), cext[1] / 2 + lift, 0.0])
            reach, osc, amp, freq = 0.3, "tremor", 4.0, 0.8
        elif action == A["drink"]:
            q = self.body.mouth + np.array([0.0, -ext1[1] / 2 + 20.0, 70.0])
            tilt, reach, osc, amp, freq = rng.uniform(50.0, 75.0), 0.4, "tremor", 3.0, 0.6
        elif action == A["stir"]:
            c = self.container(o)
            cpos = self.obj_pos(c, f0) if c is not None else p0 + st.off
            cext = self.objs[c].ext if c is not None else np.array([160.0, 80.0, 160.0])
            depth = min(0.35 * ext1[1], 0.75 * cext[1])  # how far the whisk reaches into the bowl
            q = cpos + np.array([0.0, cext[1] / 2 + ext1[1] / 2 - depth, 0.0])
            room = max(5.0, (min(cext[0], cext[2]) - max(ext1[0], ext1[2])) / 2 - 8.0)
            osc, amp, freq, reach = "stir", min(room, 32.0 * self.amp) / self.amp, rng.uniform(1.0, 1.6), 0.2
        elif action == A["cut"]:
            w = self.by_label.get("banana", self.work_piece())
            wpos = self.obj_pos(w, f0) if w is not None else p0 + st.off
            wext = self.objs[w].ext if w is not None else np.zeros(3)
            q = wpos + np.array([self.side(h) * 30.0, wext[1] / 2 + ext1[1] / 2 + 25.0, 0.0])
            osc, amp, freq, reach = "cut", 25.0, rng.uniform(1.3, 2.0), 0.25
        elif action == A["hammer"]:
            w = self.work_piece()
            wpos = self.obj_pos(w, f0) if w is not None else p0 + st.off
            wext = self.objs[w].ext if w is not None else np.zeros(3)
            swing = 70.0 * self.amp  # the strike comes down exactly onto the wood
            q = wpos + np.array([self.side(h) * 20.0, wext[1] / 2 + ext1[1] / 2 + swing, 0.0])
            osc, amp, freq, reach = "hammer", 70.0, rng.uniform(1.4, 2.2), 0.25
        elif action == A["saw"]:
            w = self.work_piece()
            wpos = self.obj_pos(w, f0) if w is not None else p0 + st.off
            wext = self.objs[w].ext if w is not None else np.zeros(3)
            q = wpos + np.array(
                [self.side(h) * (wext[0] / 2 + ext1[0] / 2 - 70.0), wext[1] / 2 + ext1[1] / 2 - 4.0, 0.0]
            )
            osc, amp, freq, reach = "saw", 75.0, rng.uniform(1.0, 1.6), 0.25
        elif action == A["screw"]:
            w = self.work_piece()
            wpos = self.obj_pos(w, f0) if w is not None else p0 + st.off
            wext = self.objs[w].ext if w is not None else np.zeros(3)
            q = wpos + np.array([rng.normal(0, 15), wext[1] / 2 + ext1[1] / 2 - 3.0, rng.normal(0, 15)])
            osc, amp, freq, reach = "screw", 6.0, rng.uniform(1.5, 2.5), 0.3
        elif action == A["wipe"]:
            q = np.array([self.body.table_x + self.body.dom_sign * 80.0, self.body.table_y + ext1[1] / 2, -1240.0])
            osc, amp, freq, reach = "wipe", 140.0, rng.uniform(0.6, 1.0), 0.2
        else:  # pragma: no cover - every action id is handled above
            q = p0 + st.off
        self._piece(h, f0, f1, p0, q - off1, reach, osc=osc, amp=amp, freq=freq)
        self.held_piece(o, f0, f1, off1, ext1, max(reach, 0.1), tilt)

    # --- rendering -----------------------------------------------------------------------------------------------
    def _oscillation(self, p: HandPiece, t: np.ndarray) -> np.ndarray:
        n = len(t)
        out = np.zeros((n, 3))
        if p.osc == "none" or p.amp == 0.0 or n < 2:
            return out
        tau = (t - p.f0) / self.fps
        ramp = max(1.0, min(ENVELOPE_S * self.fps, (p.f1 - p.f0) / 4))
        env = np.clip(np.minimum(t - p.f0, p.f1 - 1 - t) / ramp, 0.0, 1.0)
        env = env * env * (3 - 2 * env)
        w = 2 * np.pi * p.freq * tau
        a = p.amp
        if p.osc == "tremor":
            out[:] = a * np.sin(w[:, None] * np.array([1.0, 0.7, 1.3]) + p.phase)
        elif p.osc == "stir":
            out[:, 0] = a * np.cos(w + p.phase[0])
            out[:, 2] = a * np.sin(w + p.phase[0])
        elif p.osc == "cut":
            out[:, 1] = -a * 0.5 * (1 - np.cos(w))
            out[:, 2] = 0.8 * a * np.sin(w)
        elif p.osc == "hammer":
            u = (p.freq * tau) % 1.0
            out[:, 1] = a * (4.0 * u * (1.0 - u) - 1.0)  # -a at the strike (touching the wood), 0 at the top
        elif p.osc == "saw":
            out[:, 0] = a * np.sin(w)
        elif p.osc == "screw":
            out[:, 0] = a * np.sin(w)
            out[:, 2] = a * np.cos(w)
            out[:, 1] = -0.5 * a * (1 - np.cos(2 * w))
        elif p.osc == "wipe":
            out[:, 0] = a * np.sin(w)
            out[:, 2] = 0.35 * a * np.sin(2 * w + p.phase[0])
        return out * env[:, None]

    def render(self) -> Trajectories:
        T = self.T
        hand_pos = np.empty((2, T, 3))
        for h in range(2):
            for p in self.pieces[h]:
                if p.f1 <= p.f0:
                    continue
                t = np.arange(p.f0, p.f1, dtype=np.float64)
                s = np.clip((t - p.f0 + 1) / max(1.0, (p.f1 - p.f0) * p.reach), 0.0, 1.0)
                hand_pos[h, p.f0 : p.f1] = p.p0 + (p.p1 - p.p0) * min_jerk(s)[:, None] + self._oscillation(p, t)
        E = 2 + len(self.objs)
        pos = np.empty((E, T, 3))
        ext = np.empty((E, T, 3))
        held = np.zeros((E, T), dtype=bool)
        pos[:2] = hand_pos
        ext[:2] = self.hs
        for k, st in enumerate(self.objs):
            e = 2 + k
            for p in st.pieces:
                f1 = min(p.f1, T)
                if f1 <= p.f0:
                    continue
                t = np.arange(p.f0, f1, dtype=np.float64)
                s = np.clip((t - p.f0 + 1) / max(1.0, (p.f1 - p.f0) * p.reach), 0.0, 1.0)
                m = min_jerk(s)[:, None]
                if p.hand < 0:
                    pos[e, p.f0 : f1] = (
                        p.off0 + (p.off1 - p.off0) * np.clip((t - p.f0 + 1) / (p.f1 - p.f0), 0, 1)[:, None]
                    )
                    ext[e, p.f0 : f1] = p.ext0
                    continue
                pos[e, p.f0 : f1] = hand_pos[p.hand, p.f0 : f1] + p.off0 + (p.off1 - p.off0) * m
                ex = p.ext0 + (p.ext1 - p.ext0) * m
                if p.tilt:
                    u = (t - p.f0) / max(1.0, p.f1 - p.f0)
                    prof = np.clip(np.minimum((u - p.reach) / 0.2, (1.0 - u) / 0.15), 0.0, 1.0)
                    ex = _tilted(ex, np.radians(p.tilt) * prof * prof * (3 - 2 * prof))
                ext[e, p.f0 : f1] = ex
                held[e, p.f0 : f1] = True
                held[p.hand, p.f0 : f1] = True
        # Nothing goes through the table: a hand rests on it at the lowest, an object stands on it.
        table = self.body.table_y
        pos[:2, :, 1] = np.maximum(pos[:2, :, 1], table + 0.4 * self.hs)
        pos[2:, :, 1] = np.maximum(pos[2:, :, 1], table + ext[2:, :, 1] / 2)
        boxes = np.empty((E, T, 6))
        boxes[..., 0::2] = pos - ext / 2
        boxes[..., 1::2] = pos + ext / 2
        class_ids = np.array(
            [vocab.OBJECT_ID["RightHand"], vocab.OBJECT_ID["LeftHand"]] + [s.obj.class_id for s in self.objs],
            dtype=np.int8,
        )
        labels = ("RightHand", "LeftHand") + tuple(s.obj.label for s in self.objs)
        return Trajectories(class_ids=class_ids, boxes=boxes, held=held, labels=labels)


def simulate_motion(
    task: str, script: RecordingScript, objects: list[SceneObject], body: Body, subject: Subject, rng
) -> Trajectories:
    """The true boxes of a recording's hands and objects (see the module docstring)."""
    planner = Planner(task, script, objects, body, subject, rng)
    planner.plan()
    return planner.render()
