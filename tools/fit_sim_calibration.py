#!/usr/bin/env python3
"""Fit the simulator's parameter table to the real KIT Bimanual Actions label statistics (maintainers only).

Reads ``../shared/calibration/bimacs_label_segments.json`` (per-hand action segments of the 540 real recordings;
never shipped, never read at run time or by tests) and prints the module ``bimanual_bench/sim/calibration.py``,
or writes it with ``--write``::

    python tools/fit_sim_calibration.py                 # print the table
    python tools/fit_sim_calibration.py --write         # regenerate bimanual_bench/sim/calibration.py
    python tools/fit_sim_calibration.py --calibration /path/to/bimacs_label_segments.json --write

What it fits (all in seconds, so 15 fps and 30 fps recordings pool):

* the real figures the realism test compares against: per-action share of labelled frames and median segment length
  (overall and per task) and each task's action set, both from the cleaned file and, for reference, from the file
  as published;
* which hand is dominant per subject (the hand doing most tool actions) and which of subject 1's recordings are at
  30 fps (the ones whose segments are twice as long in frames as the subject's other recordings of the same task);
* per task and hand role (dominant / support) a script chain: states ``action/object#k`` (the k-th time this hand
  does this action with this object, k capped), their transition counts, and a log-normal duration per state;
* per subject a speed factor on all durations; the shared initial idle; how closely the two hands' last segments
  end together; the length of the final segment, which the file lacks (fitted to the dataset's ~221k frames).

Cleaning (documented in the generated module too): four segments whose ``end_frame`` disagrees with the next
segment's ``start_frame`` are digit-mangled key frames (``16525`` for ``165``, ``12`` for ``126``), so the end is set to
the next start; a final segment ending beyond frame 3000 (three times the longest real recording) is dropped;
``null`` segments count as unlabelled.
"""

from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys
from collections import Counter, defaultdict
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from bimanual_bench import vocab  # noqa: E402

DEFAULT_SOURCE = ROOT.parent / "shared" / "calibration" / "bimacs_label_segments.json"
TARGET = ROOT / "bimanual_bench" / "sim" / "calibration.py"

TOOL_ACTIONS = ("pour", "cut", "hammer", "saw", "stir", "screw", "drink", "wipe")
OCCURRENCE_CAP = 4
"""States count repeats of the same ``action/object`` token up to this many; later repeats share the last state."""
MIN_STATE_SAMPLES = 8
"""A state with fewer duration samples borrows the duration of its (task, role, action)."""
MAX_FRAME = 3000
DATASET_FRAMES = 221_000
"""Total RGB-D frames of the real dataset (kit-format.md: "about 221k"), used to fit the missing final segment."""


def load(path: Path) -> list[dict]:
    with open(path) as f:
        return json.load(f)


def fps_of(subject: str, task: str, take: int, thirty: set[tuple[str, int]]) -> int:
    if subject != "subject_1":
        return 30
    return 30 if (task, take) in thirty else 15


def hand_tracks(entries: list[dict]) -> dict[tuple[str, str, int, str], list[dict]]:
    """Per (subject, task, take, hand) the cleaned segments in order (see the module docstring)."""
    out = {}
    for r in entries:
        take = int(r["take"].split("_")[1])
        for hand in vocab.HANDS:
            segs = [dict(a) for a in r["actions"] if a["actor"] == hand]
            for a, b in zip(segs, segs[1:]):
                if a["end_frame"] != b["start_frame"]:
                    a["end_frame"] = b["start_frame"]
            segs = [s for s in segs if s["end_frame"] <= MAX_FRAME]
            out[(r["subject"], r["task"], take, hand)] = segs
    return out


def raw_tracks(entries: list[dict]) -> dict[tuple[str, str, int, str], list[dict]]:
    out = {}
    for r in entries:
        take = int(r["take"].split("_")[1])
        for hand in vocab.HANDS:
            out[(r["subject"], r["task"], take, hand)] = [a for a in r["actions"] if a["actor"] == hand]
    return out


def figures(tracks) -> tuple[dict, dict, dict, dict, dict]:
    """Share of labelled frames and median segment length per action, overall and per task; task action sets."""
    frames = Counter()
    lengths = defaultdict(list)
    t_frames = defaultdict(Counter)
    t_lengths = defaultdict(lambda: defaultdict(list))
    for (_, task, _, _), segs in tracks.items():
        for s in segs:
            if s["action"] is None:
                continue
            n = s["end_frame"] - s["start_frame"]
            frames[s["action"]] += n
            lengths[s["action"]].append(n)
            t_frames[task][s["action"]] += n
            t_lengths[task][s["action"]].append(n)
    total = sum(frames.values())
    share = {a: frames[a] / total for a in vocab.ACTIONS}
    median = {a: float(np.median(lengths[a])) for a in vocab.ACTIONS}
    t_share = {}
    t_median = {}
    t_actions = {}
    for task in vocab.TASKS:
        tot = sum(t_frames[task].values())
        acts = [a for a in vocab.ACTIONS if t_frames[task][a] > 0]
        t_actions[task] = tuple(acts)
        t_share[task] = {a: t_frames[task][a] / tot for a in acts}
        t_median[task] = {a: float(np.median(t_lengths[task][a])) for a in acts}
    return share, median, t_share, t_median, t_actions


def dominant_hands(tracks) -> dict[str, str]:
    uses = defaultdict(Counter)
    for (subject, _, _, hand), segs in tracks.items():
        uses[subject][hand] += sum(s["action"] in TOOL_ACTIONS for s in segs)
    return {s: uses[s].most_common(1)[0][0] for s in vocab.SUBJECTS}


def thirty_fps_subject_1(tracks) -> set[tuple[str, int]]:
    """Subject 1's recordings whose segments and length both run about twice as many frames as its other takes."""
    short = ("approach", "lift", "place", "retreat")
    med = defaultdict(list)
    length = defaultdict(int)
    for (subject, task, take, _), segs in tracks.items():
        if subject == "subject_1":
            med[(task, take)].extend(s["end_frame"] - s["start_frame"] for s in segs if s["action"] in short)
            length[(task, take)] = max([length[(task, take)]] + [s["end_frame"] for s in segs])
    out = set()
    for task in vocab.TASKS:
        seg = {k: float(np.median(med[(task, k)])) for k in range(10)}
        n = {k: length[(task, k)] for k in range(10)}
        low_seg = float(np.percentile(list(seg.values()), 20))
        low_len = float(np.percentile(list(n.values()), 20))
        for k in range(10):
            if seg[k] > 1.6 * low_seg and n[k] > 1.4 * low_len:
                out.add((task, k))
    return out


def prune(trans: dict[str, Counter]) -> dict[str, Counter]:
    """Drop one-off transitions (annotation slips such as ``stir`` with a knife) where a state has common ones, then
    the states no longer reachable from ``START``."""
    out = {}
    for state, nxt in trans.items():
        common = Counter({b: n for b, n in nxt.items() if n > 1})
        out[state] = common if common else Counter(nxt)
    reachable = {"START"}
    frontier = ["START"]
    while frontier:
        for b in out.get(frontier.pop(), ()):
            if b not in reachable:
                reachable.add(b)
                frontier.append(b)
    return {a: nxt for a, nxt in out.items() if a in reachable}


def token(seg: dict, previous_object: str | None) -> tuple[str, str | None]:
    action = seg["action"]
    tools = seg.get("tool") or []
    obj = tools[0] if tools else previous_object
    if action == "idle":
        return "idle", None
    return action, obj


def fit(entries: list[dict]) -> dict:
    tracks = hand_tracks(entries)
    share, median, t_share, t_median, t_actions = figures(tracks)
    raw_share, raw_median, *_ = figures(raw_tracks(entries))
    dominant = dominant_hands(tracks)
    thirty = thirty_fps_subject_1(tracks)
    if len(thirty) != 7:
        raise SystemExit(f"expected 7 of subject 1's recordings at 30 fps (90 - 83), found {sorted(thirty)}")

    # --- script chains: per (task, role) states "action/object#k" -------------------------------------------
    seqs = {}  # (subject, task, take, role) -> [(state, seconds)]
    for (subject, task, take, hand), segs in tracks.items():
        role = "dominant" if hand == dominant[subject] else "support"
        fps = fps_of(subject, task, take, thirty)
        seen = Counter()
        prev_obj = None
        seq = []
        for s in segs:
            if s["action"] is None:
                continue
            action, obj = token(s, prev_obj)
            if obj is not None:
                prev_obj = obj
            tok = action if obj is None else f"{action}/{obj}"
            seen[tok] += 1
            state = f"{tok}#{min(seen[tok], OCCURRENCE_CAP)}"
            seq.append((state, (s["end_frame"] - s["start_frame"]) / fps))
        seqs[(subject, task, take, role)] = seq

    # subject speed and state durations, alternating (log-space medians)
    def group_of(task, role, state):
        return (task, role, state.split("/")[0].split("#")[0])

    speed = {s: 1.0 for s in vocab.SUBJECTS}
    for _ in range(4):
        by_state = defaultdict(list)
        by_group = defaultdict(list)
        for (subject, task, _, role), seq in seqs.items():
            for state, sec in seq[1:]:  # the first idle is fitted on its own
                v = math.log(max(sec, 1e-3) / speed[subject])
                by_state[(task, role, state)].append(v)
                by_group[group_of(task, role, state)].append(v)
        ref = {k: float(np.median(v)) for k, v in by_state.items()}
        dev = defaultdict(list)
        for (subject, task, _, role), seq in seqs.items():
            for state, sec in seq[1:]:
                dev[subject].append(math.log(max(sec, 1e-3)) - ref[(task, role, state)])
        speed = {s: float(math.exp(np.median(dev[s]))) for s in vocab.SUBJECTS}
        norm = math.exp(np.mean([math.log(v) for v in speed.values()]))
        speed = {s: v / norm for s, v in speed.items()}

    def lognormal(values: list[float]) -> tuple[float, float]:
        v = np.asarray(values)
        q25, q50, q75 = np.percentile(v, [25, 50, 75])
        sigma = float(np.clip((q75 - q25) / 1.349, 0.15, 1.2))
        return round(float(math.exp(q50)), 3), round(sigma, 3)

    # --- shared initial idle, how the hands end, the missing final segment ------------------------------------
    initial = {}
    end_offset = {}
    last_end_s = []
    fps_list = []
    for task in vocab.TASKS:
        first = []
        ratio = []
        offsets = []
        for subject in vocab.SUBJECTS:
            for take in range(10):
                fps = fps_of(subject, task, take, thirty)
                d = seqs[(subject, task, take, "dominant")]
                s = seqs[(subject, task, take, "support")]
                if d and s and d[0][0].startswith("idle") and s[0][0].startswith("idle"):
                    first.append(math.log(max(d[0][1], 1e-3) / speed[subject]))
                    ratio.append(math.log(max(s[0][1], 1e-3) / max(d[0][1], 1e-3)))
                ends = {}
                for hand in vocab.HANDS:
                    segs = tracks[(subject, task, take, hand)]
                    ends[hand] = max((x["end_frame"] for x in segs), default=0) / fps
                dom = dominant[subject]
                sup = "left_hand" if dom == "right_hand" else "right_hand"
                offsets.append(ends[sup] - ends[dom])
                last_end_s.append(max(ends.values()))
                fps_list.append(fps)
        q25, q50, q75 = np.percentile(first, [25, 50, 75])
        r25, r75 = np.percentile(ratio, [25, 75])
        initial[task] = (
            round(float(math.exp(q50)), 3),
            round(float((q75 - q25) / 1.349), 3),
            round(float((r75 - r25) / 1.349), 3),
        )
        o25, o50, o75 = np.percentile(offsets, [25, 50, 75])
        end_offset[task] = (round(float(o50), 3), round(float(max((o75 - o25) / 1.349, 0.05)), 3))
    scripts = {}
    for task in vocab.TASKS:
        scripts[task] = {}
        for role in ("dominant", "support"):
            trans = defaultdict(Counter)
            for (_, t, _, r), seq in seqs.items():
                if t != task or r != role:
                    continue
                states = ["START"] + [s for s, _ in seq] + ["END"]
                for a, b in zip(states, states[1:]):
                    trans[a][b] += 1
            trans = prune(trans)
            table = {}
            for state in sorted(trans, key=lambda s: (s != "START", s)):
                nxt = tuple(sorted(trans[state].items(), key=lambda kv: (-kv[1], kv[0])))
                if state == "START":
                    table[state] = (0.0, 0.0, nxt)
                    continue
                if state == "idle#1":  # every script opens with it; its duration is INITIAL_IDLE's
                    table[state] = (initial[task][0], initial[task][1], nxt)
                    continue
                samples = by_state.get((task, role, state), [])
                if len(samples) < MIN_STATE_SAMPLES:
                    samples = by_group[group_of(task, role, state)]
                med, sig = lognormal(samples) if samples else (0.5, 0.5)
                table[state] = (med, sig, nxt)
            scripts[task][role] = table

    labelled = float(np.sum(np.asarray(last_end_s) * np.asarray(fps_list)))
    mean_tail_frames = (DATASET_FRAMES - labelled) / len(last_end_s)
    tail_sigma = 0.5
    mean_fps = float(np.mean(fps_list))
    tail_median = mean_tail_frames / mean_fps / math.exp(tail_sigma**2 / 2)

    for task in vocab.TASKS:
        acts = {
            st.split("/")[0].split("#")[0]
            for role in scripts[task].values()
            for st in role
            if st not in ("START", "END")
        }
        if tuple(a for a in vocab.ACTIONS if a in acts) != t_actions[task]:
            raise SystemExit(f"{task}: the fitted scripts' actions {sorted(acts)} differ from the real set")

    return {
        "share": share,
        "median": median,
        "raw_share": raw_share,
        "raw_median": raw_median,
        "t_share": t_share,
        "t_median": t_median,
        "t_actions": t_actions,
        "dominant": dominant,
        "thirty": sorted(thirty),
        "speed": speed,
        "scripts": scripts,
        "initial": initial,
        "end_offset": end_offset,
        "tail": (round(tail_median, 3), tail_sigma),
        "raw_frames": int(
            sum(a["end_frame"] - a["start_frame"] for r in entries for a in r["actions"] if a["action"] is not None)
        ),
        "labelled_frames": int(
            sum(s["end_frame"] - s["start_frame"] for segs in tracks.values() for s in segs if s["action"])
        ),
    }


def _fmt_dict(d: dict, digits: int, indent: str = "    ") -> str:
    lines = ["{"]
    for k, v in d.items():
        lines.append(f"{indent}{k!r}: {round(v, digits)!r},")
    lines.append("}")
    return "\n".join(lines)


def render(p: dict, source: Path) -> str:
    out = []
    w = out.append
    w('"""Simulator parameters fitted to the real KIT Bimanual Actions label statistics: the one calibration table.')
    w("")
    w("GENERATED by ``tools/fit_sim_calibration.py`` from ``shared/calibration/bimacs_label_segments.json`` (the")
    w("per-hand action segments of all 540 real recordings). The project never reads that file; it carries only what")
    w("is below. Do not edit by hand: change the script and rerun it")
    w("(``python tools/fit_sim_calibration.py --write``).")
    w("Changing this table changes the simulator's output, which needs a new dataset version (see ``datasets.py``).")
    w("")
    w("Cleaning applied before fitting: four segments whose end disagreed with the next segment's start (digit-mangled")
    w("key frames such as 16525 for 165 in subject_1/task_7_w_free_hard_drive/take_1) end at the next start; a final")
    w("segment ending past frame 3000 (that recording's left hand, 19225) is dropped; null segments are unlabelled.")
    w("The figures as published (uncleaned; the shared README quotes them) are kept in")
    w("``REAL_ACTION_SHARE_AS_PUBLISHED``:")
    extra = p["raw_frames"] - p["labelled_frames"]
    w(f"the corrupted track adds {extra} frames of hold/place/retreat ({100 * extra / p['raw_frames']:.0f} % of the")
    w(f"published file's {p['raw_frames']} labelled frames), which is why its place and retreat shares look larger.")
    w("")
    w("Like the file, the real figures leave out each hand's last segment (the deriving project dropped it), so")
    w("``bimanual_bench.sim.stats`` compares the simulator the same way (see ``label_statistics``).")
    w('"""')
    w("")
    w("from __future__ import annotations")
    w("")
    w(f"REAL_LABELLED_FRAMES = {p['labelled_frames']}")
    w('"""Labelled frames in the cleaned file (both hands, all segments but each hand\'s missing last one)."""')
    w("")
    w("REAL_ACTION_SHARE: dict[str, float] = " + _fmt_dict(p["share"], 5))
    w('"""Real share of labelled frames per action (cleaned file, both hands, all 540 recordings)."""')
    w("")
    w("REAL_MEDIAN_SEGMENT: dict[str, float] = " + _fmt_dict(p["median"], 1))
    w('"""Real median segment length per action, in frames at each recording\'s native rate."""')
    w("")
    w("REAL_ACTION_SHARE_AS_PUBLISHED: dict[str, float] = " + _fmt_dict(p["raw_share"], 5))
    w('"""The same shares from the file as published (uncleaned; what the shared README quotes). Reference only."""')
    w("")
    w("REAL_MEDIAN_SEGMENT_AS_PUBLISHED: dict[str, float] = " + _fmt_dict(p["raw_median"], 1))
    w("")
    w("REAL_TASK_ACTIONS: dict[str, tuple[str, ...]] = {")
    for task, acts in p["t_actions"].items():
        w(f"    {task!r}: {acts!r},")
    w("}")
    w('"""The actions that occur in each real task (its action set)."""')
    w("")
    w("REAL_TASK_ACTION_SHARE: dict[str, dict[str, float]] = {")
    for task, d in p["t_share"].items():
        w(f"    {task!r}: " + _fmt_dict(d, 5, "        ")[:-1] + "    },")
    w("}")
    w('"""Real share of each task\'s labelled frames per action."""')
    w("")
    w("REAL_TASK_MEDIAN_SEGMENT: dict[str, dict[str, float]] = {")
    for task, d in p["t_median"].items():
        w(f"    {task!r}: " + _fmt_dict(d, 1, "        ")[:-1] + "    },")
    w("}")
    w('"""Real median segment length (frames) per task and action."""')
    w("")
    w(f"DOMINANT_HAND: dict[str, str] = {p['dominant']!r}")
    w('"""The hand doing most tool actions, per subject (subject_3 is the left-handed subject)."""')
    w("")
    w("SUBJECT_1_30_FPS: tuple[tuple[str, int], ...] = (")
    for task, take in p["thirty"]:
        w(f"    ({task!r}, {take}),")
    w(")")
    w('"""Subject 1\'s 7 recordings at 30 fps (their segments last twice as many frames); its other 83 are 15 fps."""')
    w("")
    w("SUBJECT_SPEED: dict[str, float] = " + _fmt_dict(p["speed"], 3))
    w('"""Per-subject factor on all durations (geometric mean 1)."""')
    w("")
    w("INITIAL_IDLE: dict[str, tuple[float, float, float]] = {")
    for task, v in p["initial"].items():
        w(f"    {task!r}: {v!r},")
    w("}")
    w('"""Per task: (median s, log-sigma) of the idle both hands start with, and the log-sigma of support/dominant."""')
    w("")
    w("END_OFFSET: dict[str, tuple[float, float]] = {")
    for task, v in p["end_offset"].items():
        w(f"    {task!r}: {v!r},")
    w("}")
    w('"""Per task: (median, robust sd) in s of support-hand end minus dominant-hand end of the labelled timeline."""')
    w("")
    w(f"FINAL_SEGMENT: tuple[float, float] = {p['tail']!r}")
    w('"""(median s, log-sigma) of the segment after the later hand\'s last one (missing in the file; fitted so the')
    w('540 recordings hold about 221k frames, as the real dataset does)."""')
    w("")
    w("SCRIPTS: dict[str, dict[str, dict[str, tuple[float, float, tuple[tuple[str, int], ...]]]]] = {")
    for task, roles in p["scripts"].items():
        w(f"    {task!r}: {{")
        for role, table in roles.items():
            w(f"        {role!r}: {{")
            for state, (med, sig, nxt) in table.items():
                w(f"            {state!r}: ({med!r}, {sig!r}, {nxt!r}),")
            w("        },")
        w("    },")
    w("}")
    w('"""Script chains per task and hand role: ``state -> (median s, log-sigma, ((next state, count), ...))``.')
    w("")
    w("A state is ``action/object#k``, the k-th time (capped at 4) this hand does the action with the object; idle has")
    w("no object. ``START`` opens each hand's script, ``END`` closes it; transition probabilities are the counts over")
    w('their row total. Durations are log-normal in seconds for a subject of speed 1."""')
    w("")
    return "\n".join(out)


def ruff_format(text: str) -> str:
    """The text as ``ruff format`` lays it out (unchanged if ruff is not installed)."""
    try:
        done = subprocess.run(
            ["ruff", "format", "--stdin-filename", str(TARGET), "-"],
            input=text,
            capture_output=True,
            text=True,
            check=True,
            cwd=ROOT,
        )
    except (OSError, subprocess.CalledProcessError):
        return text
    return done.stdout


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--calibration", type=Path, default=DEFAULT_SOURCE)
    ap.add_argument("--write", action="store_true", help=f"write {TARGET.relative_to(ROOT)} instead of printing")
    args = ap.parse_args(argv)
    params = fit(load(args.calibration))
    text = ruff_format(render(params, args.calibration))
    if args.write:
        TARGET.parent.mkdir(parents=True, exist_ok=True)
        TARGET.write_text(text)
        print(f"wrote {TARGET}", file=sys.stderr)
    else:
        print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
