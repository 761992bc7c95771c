"""Not too easy: fixed rules on relations alone do not solve the simulated dataset, and the noise is what makes it so.

Two hand-written rules per hand and frame, on the frame's relations only:

- *tool contact* ("contact with a whisk => stir"): the hand touches a whisk / knife / hammer / saw / screwdriver /
  sponge / cup / bottle => stir / cut / hammer / saw / screw / wipe / drink / pour; touches anything else => hold;
  touches nothing => idle;
- *contact and motion*: the same, and without contact "getting close" to more objects than "moving apart" from =>
  approach, moving apart => retreat; touching a non-tool that moves with the hand => lift.

On real data a contact-only graph network scores 0.46 top-1 macro F1 (the paper's Table II); a fixed rule should
stay below what a learned model reaches. The stratified sample is one take of every subject and task (54 recordings).
"""

from __future__ import annotations

from functools import cache

import numpy as np

from bimanual_bench import vocab
from bimanual_bench.sim import generate_recording

A = vocab.ACTION_ID
R = vocab.RELATION_ID
TOOL_ACTION = {
    "whisk": "stir",
    "knife": "cut",
    "hammer": "hammer",
    "saw": "saw",
    "screwdriver": "screw",
    "sponge": "wipe",
    "cup": "drink",
    "bottle": "pour",
}
SAMPLE = tuple(f"subject_{s}/{task}/take_{(s + t) % 10}" for s in range(1, 7) for t, task in enumerate(vocab.TASKS))


def _bit(bits, name):
    return (bits >> R[name]) & 1 == 1


def rule_predictions(rec, hand: int, *, motion: bool) -> np.ndarray:
    """Per-frame predictions of one hand by the fixed rules (vectorised over all pairs of the recording)."""
    hand_class = vocab.RIGHT_HAND if hand == 0 else vocab.LEFT_HAND
    T = rec.num_frames
    counts = rec.counts
    # every ordered pair (frame t, subject row, object row) of the flat relation array
    t = np.repeat(np.arange(T), counts * counts)
    n = counts[t]
    k = np.arange(len(t)) - rec.pair_offsets[t]
    subj = rec.frame_offsets[t] + k // n
    obj = rec.frame_offsets[t] + k % n
    bits = rec.relations
    # the frame's first instance of the hand's class is "the hand"
    is_hand = rec.class_ids == hand_class
    rows = np.flatnonzero(is_hand)
    first = np.full(T, -1)
    frames_of_rows = np.repeat(np.arange(T), counts)[rows]
    first[frames_of_rows[::-1]] = rows[::-1]
    mine = (subj == first[t]) & (obj != subj)
    obj_class = rec.class_ids[obj]
    is_object = obj_class < vocab.LEFT_HAND
    contact = mine & is_object & _bit(bits, "contact")

    pred = np.full(T, A["idle"])
    touching = np.zeros(T, bool)
    touching[t[contact]] = True
    pred[touching] = A["hold"]
    if motion:
        lifted = np.zeros(T, bool)
        lifted[t[contact & _bit(bits, "halting together")]] = True
        pred[lifted] = A["lift"]
    for cls, action in TOOL_ACTION.items():
        hit = np.zeros(T, bool)
        hit[t[contact & (obj_class == vocab.OBJECT_ID[cls])]] = True
        pred[hit] = A[action]
    if motion:
        close = np.bincount(t[mine & _bit(bits, "getting close")], minlength=T)
        apart = np.bincount(t[mine & _bit(bits, "moving apart")], minlength=T)
        free = ~touching
        pred[free & (close > apart)] = A["approach"]
        pred[free & (apart >= close) & (apart > 0)] = A["retreat"]
    return pred


def macro_f1(y: np.ndarray, p: np.ndarray) -> float:
    f = []
    for c in np.unique(y):
        tp = np.sum((y == c) & (p == c))
        fp = np.sum((y != c) & (p == c))
        fn = np.sum((y == c) & (p != c))
        f.append(2 * tp / (2 * tp + fp + fn))
    return float(np.mean(f))


@cache
def scores(dataset_id: str) -> dict:
    ys, tool, rich = [], [], []
    for key in SAMPLE:
        rec = generate_recording(dataset_id, key)
        for h in range(2):
            ys.append(rec.labels[h])
            tool.append(rule_predictions(rec, h, motion=False))
            rich.append(rule_predictions(rec, h, motion=True))
    y = np.concatenate(ys)
    out = {}
    for name, p in (("tool", np.concatenate(tool)), ("rich", np.concatenate(rich))):
        out[name] = {"macro_f1": macro_f1(y, p), "accuracy": float(np.mean(y == p))}
        out[name]["recall"] = {vocab.ACTIONS[c]: float(np.mean(p[y == c] == c)) for c in np.unique(y)}
    return out


def test_tool_contact_rule_does_not_solve_it():
    s = scores("bimacs-sim-v1")["tool"]
    assert s["macro_f1"] < 0.45, s
    assert s["accuracy"] < 0.7, s


def test_contact_and_motion_rule_does_not_solve_it():
    s = scores("bimacs-sim-v1")["rich"]
    assert s["macro_f1"] < 0.5, s
    assert s["accuracy"] < 0.7, s


def test_without_noise_the_same_rules_do_better():
    noisy, clean = scores("bimacs-sim-v1"), scores("bimacs-sim-clean-v1")
    for rule in ("tool", "rich"):
        assert clean[rule]["macro_f1"] > noisy[rule]["macro_f1"] + 0.05, (rule, clean[rule], noisy[rule])


def test_relations_carry_the_actions_signal():
    # the motion is consistent with the labels: without noise, the hand touches the tool while using it
    clean = scores("bimacs-sim-clean-v1")["tool"]["recall"]
    for action in ("stir", "cut", "hammer", "saw", "screw", "wipe"):
        assert clean[action] > 0.85, (action, clean[action])
    rich = scores("bimacs-sim-clean-v1")["rich"]["recall"]
    assert rich["approach"] > 0.25 and rich["retreat"] > 0.25
