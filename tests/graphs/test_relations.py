"""Stage 3 relation engine: every rule and quirk on hand-made boxes, properties, a slow literal reference, JSON."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from bimanual_bench import vocab
from bimanual_bench.errors import KitFormatError
from bimanual_bench.perception.relations import MODES, compute_relation_bits, compute_relations
from bimanual_bench.relation_bits import pack_relations, relations_from_json, relations_to_json, unpack_relations

ZETA = 30.0
NAMES = vocab.RELATIONS
R = vocab.RELATION_ID
# Converses by name, written out here independently of vocab.CONVERSE.
CONVERSE_NAME = {
    "contact": "contact",
    "above": "below",
    "below": "above",
    "left of": "right of",
    "right of": "left of",
    "behind of": "in front of",
    "in front of": "behind of",
    "inside": "surround",
    "surround": "inside",
    "moving together": "moving together",
    "halting together": "halting together",
    "fixed moving together": "fixed moving together",
    "getting close": "getting close",
    "moving apart": "moving apart",
    "stable": "stable",
}
CONV = np.array([R[CONVERSE_NAME[name]] for name in NAMES])
DYNAMIC = slice(R["moving together"], R["stable"] + 1)


def box(x0: float, x1: float, y0: float, y1: float, z0: float, z1: float) -> list[float]:
    return [x0, x1, y0, y1, z0, z1]


def shifted(b: list[float], dx: float = 0.0, dy: float = 0.0, dz: float = 0.0) -> list[float]:
    return [b[0] + dx, b[1] + dx, b[2] + dy, b[3] + dy, b[4] + dz, b[5] + dz]


def triples(boxes, past=None, mode="kit", **kw) -> set[tuple[int, str, int]]:
    """The relations of one frame as ``{(subject, name, object)}`` (past defaults to the current boxes)."""
    boxes = np.asarray(boxes, dtype=float)
    past = boxes if past is None else np.asarray(past, dtype=float)
    rel = compute_relations(boxes, past, mode=mode, **kw)
    return {(int(i), NAMES[r], int(j)) for i, j, r in zip(*np.nonzero(rel))}


def both_ways(i: int, name: str, j: int) -> set[tuple[int, str, int]]:
    return {(i, name, j), (j, CONVERSE_NAME[name], i)}


def still_in_contact(mode: str) -> str:
    """The name the files give to 'in contact, both stayed still' (quirk 1)."""
    return "moving together" if mode == "kit" else "halting together"


# ---------------------------------------------------------------------------------------------------------------
# The rules, on hand-made pairs


A = box(0, 10, 0, 10, 0, 10)


@pytest.mark.parametrize("mode", MODES)
def test_contact_includes_touching_faces(mode):
    touching = box(10, 20, 0, 10, 0, 10)  # shares the face x = 10
    assert triples([A, touching], mode=mode) == both_ways(0, "contact", 1) | both_ways(0, still_in_contact(mode), 1)
    overlapping = box(5, 15, 5, 15, 5, 15)
    assert ("contact" in {n for _, n, _ in triples([A, overlapping], mode=mode)}) is True
    # a hair apart in x: left of, apart and stable instead of contact
    apart = box(10.001, 20, 0, 10, 0, 10)
    assert triples([A, apart], mode=mode) == both_ways(0, "left of", 1) | both_ways(0, "stable", 1)
    # overlapping in x and y but not in z: no contact
    not_z = box(0, 10, 0, 10, 10.5, 20)
    assert triples([A, not_z], mode=mode) == both_ways(0, "behind of", 1) | both_ways(0, "stable", 1)


@pytest.mark.parametrize("mode", MODES)
def test_left_and_right_of_in_both_index_orders(mode):
    right = box(20, 30, 0, 10, 0, 10)
    # A is subject (index 0): the first branch, s.x1 < o.x0
    assert triples([A, right], mode=mode) == both_ways(0, "left of", 1) | both_ways(0, "stable", 1)
    # A has index 1: the else-if branch, s.x0 > o.x1, with the subject on the right
    assert triples([right, A], mode=mode) == both_ways(0, "right of", 1) | both_ways(0, "stable", 1)
    # x-intervals touch: no left/right, but apart in y so no contact
    touch_x = box(10, 20, 20, 30, 0, 10)
    assert triples([A, touch_x], mode=mode) == both_ways(0, "below", 1) | both_ways(0, "stable", 1)


@pytest.mark.parametrize("mode", MODES)
def test_above_and_below(mode):
    higher = box(0, 10, 20, 30, 0, 10)  # +y is up
    assert triples([A, higher], mode=mode) == both_ways(0, "below", 1) | both_ways(0, "stable", 1)
    assert triples([higher, A], mode=mode) == both_ways(0, "above", 1) | both_ways(0, "stable", 1)


@pytest.mark.parametrize("mode", MODES)
def test_behind_and_in_front_of(mode):
    far = box(0, 10, 0, 10, -1100, -1000)
    near = box(0, 10, 0, 10, -900, -800)  # +z toward the camera: near is in front
    # "behind of" is written when subject.z1 < object.z0
    assert triples([far, near], mode=mode) == both_ways(0, "behind of", 1) | both_ways(0, "stable", 1)
    assert triples([near, far], mode=mode) == both_ways(0, "in front of", 1) | both_ways(0, "stable", 1)


@pytest.mark.parametrize("mode", MODES)
def test_axes_are_independent(mode):
    # no priority between relations (quirk 4): left of, below and behind of at once
    other = box(20, 30, 20, 30, 20, 30)
    expected = both_ways(0, "left of", 1) | both_ways(0, "below", 1) | both_ways(0, "behind of", 1)
    assert triples([A, other], mode=mode) == expected | both_ways(0, "stable", 1)


INNER = box(10, 20, 5, 40, 10, 20)  # sticks out above the outer box: only its bottom must be within
OUTER = box(0, 30, 0, 30, 0, 30)


def test_inside_rule_boundaries_corrected():
    def inside_pairs(inner, outer=OUTER):
        return {(i, j) for i, n, j in triples([inner, outer], mode="corrected") if n == "inside"}

    assert inside_pairs(INNER) == {(0, 1)}
    assert inside_pairs(box(10, 20, 30, 40, 10, 20)) == {(0, 1)}  # s.y0 == o.y1 is allowed (≤)
    assert inside_pairs(box(10, 20, 0, 20, 10, 20)) == set()  # s.y0 == o.y0 is not (strict)
    assert inside_pairs(box(10, 20, 30.5, 40, 10, 20)) == set()  # bottom above the outer box
    assert inside_pairs(box(0, 20, 5, 20, 10, 20)) == set()  # shares the face x = 0: not strictly within
    assert inside_pairs(box(10, 30, 5, 20, 10, 20)) == set()  # shares the face x = 30
    assert inside_pairs(box(10, 20, 5, 20, 0, 20)) == set()  # shares the face z = 0
    assert inside_pairs(box(10, 20, 5, 20, 10, 31)) == set()  # pokes out in z


@pytest.mark.parametrize("mode", MODES)
def test_inside_and_surround_inner_first(mode):
    got = triples([INNER, OUTER], mode=mode)
    common = both_ways(0, "contact", 1) | both_ways(0, still_in_contact(mode), 1)
    if mode == "kit":  # quirk 2: the inside is dropped, its converse surround is written
        assert got == common | {(1, "surround", 0)}
    else:
        assert got == common | both_ways(0, "inside", 1)


@pytest.mark.parametrize("mode", MODES)
def test_inside_and_surround_outer_first(mode):
    got = triples([OUTER, INNER], mode=mode)
    common = both_ways(0, "contact", 1) | both_ways(0, still_in_contact(mode), 1)
    if mode == "kit":  # quirk 3: the surround branch never fires, so nothing at all
        assert got == common
    else:
        assert got == common | both_ways(0, "surround", 1)


@pytest.mark.parametrize("mode", MODES)
def test_contact_now_and_before_both_still(mode):
    b = [A, box(10, 20, 0, 10, 0, 10)]
    past = [shifted(A, dy=3), shifted(b[1], dz=-4)]  # both displaced < ζ/2
    assert triples(b, past, mode=mode) == both_ways(0, "contact", 1) | both_ways(0, still_in_contact(mode), 1)


@pytest.mark.parametrize("mode", MODES)
def test_contact_now_and_before_both_moved(mode):
    b = [A, box(10, 20, 0, 10, 0, 10)]
    past = [shifted(A, dx=-20), shifted(b[1], dx=-20)]  # carried together by 20 mm
    moved = "halting together" if mode == "kit" else "moving together"  # quirk 1
    assert triples(b, past, mode=mode) == both_ways(0, "contact", 1) | both_ways(0, moved, 1)


@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("mover", [0, 1])
def test_contact_now_and_before_one_moved(mode, mover):
    b = [box(0, 40, 0, 10, 0, 10), box(20, 60, 0, 10, 0, 10)]
    past = [list(x) for x in b]
    past[mover] = shifted(b[mover], dx=16)  # overlapping before too
    assert triples(b, past, mode=mode) == both_ways(0, "contact", 1) | both_ways(0, "fixed moving together", 1)


@pytest.mark.parametrize("mode", MODES)
def test_getting_close_moving_apart_stable(mode):
    a = box(-5, 5, -5, 5, -5, 5)  # centre 0
    b_now = box(95, 105, -5, 5, -5, 5)  # centre 100 on the x axis
    for past_x, expected in ((140, "getting close"), (60, "moving apart"), (120, "stable"), (75, "stable")):
        past = [a, shifted(b_now, dx=past_x - 100)]
        assert triples([a, b_now], past, mode=mode) == both_ways(0, "left of", 1) | both_ways(0, expected, 1)
    # Δ from both objects moving: a moves 25 left, b 25 right: +50 → moving apart
    past = [shifted(a, dx=25), shifted(b_now, dx=-25)]
    assert triples([a, b_now], past, mode=mode) == both_ways(0, "left of", 1) | both_ways(0, "moving apart", 1)


@pytest.mark.parametrize("mode", MODES)
def test_contact_changed_gives_no_dynamic_relation(mode):
    a, b = A, box(10, 20, 0, 10, 0, 10)
    # apart before (b 50 mm to the right), touching now
    assert triples([a, b], [a, shifted(b, dx=50)], mode=mode) == both_ways(0, "contact", 1)
    # touching before, apart now
    far = shifted(b, dx=50)
    assert triples([a, far], [a, b], mode=mode) == both_ways(0, "left of", 1)


# ---------------------------------------------------------------------------------------------------------------
# The quirks, each on an example


def test_quirk1_moving_and_halting_together_swapped():
    b = [A, box(10, 20, 0, 10, 0, 10)]
    still = compute_relations(np.array(b), np.array(b), mode="kit")
    assert still[0, 1, R["moving together"]] and not still[0, 1, R["halting together"]]
    still = compute_relations(np.array(b), np.array(b), mode="corrected")
    assert still[0, 1, R["halting together"]] and not still[0, 1, R["moving together"]]
    past = np.array([shifted(x, dz=100) for x in b])
    moved = compute_relations(np.array(b), past, mode="kit")
    assert moved[0, 1, R["halting together"]] and not moved[0, 1, R["moving together"]]
    moved = compute_relations(np.array(b), past, mode="corrected")
    assert moved[0, 1, R["moving together"]] and not moved[0, 1, R["halting together"]]


def test_quirk2_inside_never_in_kit():
    b = np.array([INNER, OUTER])
    assert not compute_relations(b, b, mode="kit")[..., R["inside"]].any()
    assert compute_relations(b, b, mode="corrected")[0, 1, R["inside"]]


def test_quirk3_surround_only_with_inner_lower_index():
    inner_low = np.array([INNER, OUTER])
    inner_high = np.array([OUTER, INNER])
    kit_low = compute_relations(inner_low, inner_low, mode="kit")[..., R["surround"]]
    kit_high = compute_relations(inner_high, inner_high, mode="kit")[..., R["surround"]]
    np.testing.assert_array_equal(kit_low, [[False, False], [True, False]])  # outer (1) surround inner (0)
    np.testing.assert_array_equal(kit_high, [[False, False], [False, False]])
    fixed_high = compute_relations(inner_high, inner_high, mode="corrected")[..., R["surround"]]
    np.testing.assert_array_equal(fixed_high, [[False, True], [False, False]])  # outer (0) surround inner (1)


@pytest.mark.parametrize("mode", MODES)
def test_quirk4_still_is_below_half_zeta(mode):
    b = [A, box(10, 20, 0, 10, 0, 10)]
    just_under = [shifted(A, dx=ZETA / 2 - 0.01), b[1]]
    exactly = [shifted(A, dx=ZETA / 2), b[1]]
    assert triples(b, just_under, mode=mode) == both_ways(0, "contact", 1) | both_ways(0, still_in_contact(mode), 1)
    assert triples(b, exactly, mode=mode) == both_ways(0, "contact", 1) | both_ways(0, "fixed moving together", 1)
    # ζ is the threshold parameter
    assert (0, "fixed moving together", 1) in triples(b, just_under, mode=mode, threshold=20.0)


@pytest.mark.parametrize("mode", MODES)
def test_quirk4_getting_close_below_minus_zeta(mode):
    a = box(-5, 5, -5, 5, -5, 5)
    b_now = box(95, 105, -5, 5, -5, 5)
    assert 100 - 130.01 < -ZETA
    close = triples([a, b_now], [a, shifted(b_now, dx=30.01)], mode=mode)
    assert (0, "getting close", 1) in close and (1, "getting close", 0) in close
    at = triples([a, b_now], [a, shifted(b_now, dx=30)], mode=mode)  # Δ == −ζ exactly: stable
    assert (0, "stable", 1) in at and (0, "getting close", 1) not in at
    apart = triples([a, b_now], [a, shifted(b_now, dx=-30.01)], mode=mode)
    assert (0, "moving apart", 1) in apart
    assert (0, "stable", 1) in triples([a, b_now], [a, shifted(b_now, dx=-30)], mode=mode)


# ---------------------------------------------------------------------------------------------------------------
# Missing data, batches, shapes


def _three():
    return np.array([A, box(10, 20, 0, 10, 0, 10), box(40, 50, 0, 10, 0, 10)], dtype=float)


@pytest.mark.parametrize("mode", MODES)
def test_nan_box_has_no_relations(mode):
    b = _three()
    past = b.copy()
    past[2] = shifted(list(b[2]), dx=40)
    full = compute_relations(b, past, mode=mode)
    for bad in range(3):
        for coordinate in (0, 5):
            nb = b.copy()
            nb[bad, coordinate] = np.nan
            got = compute_relations(nb, past, mode=mode)
            assert not got[bad].any() and not got[:, bad].any()
            keep = [k for k in range(3) if k != bad]
            np.testing.assert_array_equal(got[np.ix_(keep, keep)], full[np.ix_(keep, keep)])


@pytest.mark.parametrize("mode", MODES)
def test_infinite_box_counts_as_absent(mode):
    b = _three()
    b[1, 1] = np.inf
    got = compute_relations(b, b, mode=mode)
    assert not got[1].any() and not got[:, 1].any() and got[0, 2].any()


@pytest.mark.parametrize("mode", MODES)
def test_nan_past_box_only_removes_dynamic_relations(mode):
    b = _three()
    full = compute_relations(b, b, mode=mode)
    past = b.copy()
    past[1, 2] = np.nan
    got = compute_relations(b, past, mode=mode)
    assert full[0, 1, DYNAMIC].any() and full[1, 2, DYNAMIC].any()  # the check below can fail
    assert not got[1, :, DYNAMIC].any() and not got[:, 1, DYNAMIC].any()
    np.testing.assert_array_equal(got[..., : DYNAMIC.start], full[..., : DYNAMIC.start])
    np.testing.assert_array_equal(got[0, 2], full[0, 2])
    np.testing.assert_array_equal(got[2, 0], full[2, 0])


@pytest.mark.parametrize("mode", MODES)
def test_batch_dimensions_equal_per_frame_results(mode):
    rng = np.random.default_rng(7)
    cur, past = random_scenes(rng, (3, 4), 6)
    got = compute_relations(cur, past, mode=mode)
    assert got.shape == (3, 4, 6, 6, 15) and got.dtype == bool
    frames = compute_relations(cur.reshape(12, 6, 6), past.reshape(12, 6, 6), mode=mode)
    np.testing.assert_array_equal(frames.reshape(got.shape), got)
    for a in range(3):
        for b in range(4):
            np.testing.assert_array_equal(got[a, b], compute_relations(cur[a, b], past[a, b], mode=mode))
    # a non-contiguous batch view gives the same result
    view = compute_relations(cur[:, ::2], past[:, ::2], mode=mode)
    np.testing.assert_array_equal(view, got[:, ::2])


def test_packed_bits_match_the_bool_result():
    rng = np.random.default_rng(8)
    cur, past = random_scenes(rng, (20,), 7)
    for mode in MODES:
        bits = compute_relation_bits(cur, past, mode=mode)
        assert bits.dtype == np.uint16 and bits.shape == (20, 7, 7)
        np.testing.assert_array_equal(bits, pack_relations(compute_relations(cur, past, mode=mode)))


def test_float32_and_integer_boxes():
    b = np.array([A, box(10, 20, 0, 10, 0, 10), box(40, 50, 0, 10, 0, 10)])
    p = b + np.array([0, 0, 20, 20, 0, 0])
    expected = compute_relations(b.astype(float), p.astype(float))
    np.testing.assert_array_equal(compute_relations(b.astype(np.float32), p.astype(np.float32)), expected)
    np.testing.assert_array_equal(compute_relations(b.astype(np.int64), p.astype(np.int64)), expected)
    np.testing.assert_array_equal(compute_relations(b.tolist(), p.tolist()), expected)


@pytest.mark.parametrize("shape", [(0, 6), (1, 6), (5, 0, 6), (0, 3, 6), (2, 1, 6)])
def test_empty_and_single_object_frames(shape):
    b = np.zeros(shape)
    got = compute_relations(b, b)
    n = shape[-2]
    assert got.shape == (*shape[:-2], n, n, 15) and not got.any()


def test_bad_arguments_raise_value_error():
    b = np.array([A, A], dtype=float)
    with pytest.raises(ValueError, match="unknown relation mode 'dataset'"):
        compute_relations(b, b, mode="dataset")
    with pytest.raises(ValueError, match=r"boxes: expected boxes of shape \[..., N, 6\].*\(2, 5\)"):
        compute_relations(b[:, :5], b[:, :5])
    with pytest.raises(ValueError, match=r"got shape \(6,\)"):
        compute_relations(b[0], b[0])
    with pytest.raises(ValueError, match="past_boxes"):
        compute_relations(b, b[:, :4])
    with pytest.raises(ValueError, match=r"same shape.*\(2, 6\) and \(1, 6\)"):
        compute_relations(b, b[:1])
    with pytest.raises(ValueError, match="boxes: expected a float array"):
        compute_relations([["a"] * 6, ["b"] * 6], b)
    for bad in (-1.0, float("nan"), float("inf"), "thirty"):
        with pytest.raises(ValueError, match="threshold"):
            compute_relations(b, b, threshold=bad)


# ---------------------------------------------------------------------------------------------------------------
# The slow literal reference (plain loops over i < j, following the rule table) and properties


def _coll(s, o) -> bool:
    return s[0] <= o[1] and s[1] >= o[0] and s[2] <= o[3] and s[3] >= o[2] and s[4] <= o[5] and s[5] >= o[4]


def _inside(s, o) -> bool:
    return o[0] < s[0] and s[1] < o[1] and o[4] < s[4] and s[5] < o[5] and o[2] < s[2] and s[2] <= o[3]


def _kit_surround(s, o) -> bool:
    return o[0] > s[0] and s[1] > o[1] and o[4] > s[4] and s[5] > o[5] and o[2] > s[3] and s[3] >= o[3]


def _centre(b) -> tuple[float, float, float]:
    return ((b[0] + b[1]) * 0.5, (b[2] + b[3]) * 0.5, (b[4] + b[5]) * 0.5)


def _dist(a, b) -> float:
    dx, dy, dz = a[0] - b[0], a[1] - b[1], a[2] - b[2]
    return math.sqrt(dx * dx + dy * dy + dz * dz)


def reference_relations(boxes, past, mode="kit", threshold=ZETA) -> np.ndarray:
    """One frame, ``[N, N, 15]``, by the rule table: a plain loop over the pairs i < j."""
    boxes, past = np.asarray(boxes, dtype=float).tolist(), np.asarray(past, dtype=float).tolist()
    n = len(boxes)
    out = np.zeros((n, n, 15), dtype=bool)
    ok = [all(math.isfinite(v) for v in b) for b in boxes]
    past_ok = [ok[k] and all(math.isfinite(v) for v in past[k]) for k in range(n)]
    for i in range(n):
        for j in range(i + 1, n):
            if not (ok[i] and ok[j]):
                continue
            s, o = boxes[i], boxes[j]

            def put(name: str, i: int = i, j: int = j) -> None:
                out[i, j, R[name]] = True
                out[j, i, R[CONVERSE_NAME[name]]] = True

            if _coll(s, o):
                put("contact")
            if s[1] < o[0]:
                put("left of")
            elif s[0] > o[1]:
                put("right of")
            if s[3] < o[2]:
                put("below")
            elif s[2] > o[3]:
                put("above")
            if s[5] < o[4]:
                put("behind of")
            elif s[4] > o[5]:
                put("in front of")
            if _inside(s, o):
                put("inside")
            elif _kit_surround(s, o) if mode == "kit" else _inside(o, s):
                put("surround")
            if not (past_ok[i] and past_ok[j]):
                continue
            now, before = _coll(s, o), _coll(past[i], past[j])
            si = _dist(_centre(s), _centre(past[i])) < threshold / 2
            sj = _dist(_centre(o), _centre(past[j])) < threshold / 2
            if now and before:
                if si and sj:
                    put("moving together" if mode == "kit" else "halting together")
                elif not si and not sj:
                    put("halting together" if mode == "kit" else "moving together")
                else:
                    put("fixed moving together")
            elif not now and not before:
                delta = _dist(_centre(s), _centre(o)) - _dist(_centre(past[i]), _centre(past[j]))
                if delta < -threshold:
                    put("getting close")
                elif delta > threshold:
                    put("moving apart")
                else:
                    put("stable")
    if mode == "kit":
        out[..., R["inside"]] = False
    return out


def random_scenes(rng: np.random.Generator, lead: tuple[int, ...], n: int, nan_rate: float = 0.05):
    """Table-top boxes on a coarse grid (so faces often touch), past boxes moved 0..40 mm, some NaN."""
    centre = rng.integers(-8, 9, (*lead, n, 3)) * 10.0
    half = rng.integers(1, 8, (*lead, n, 3)) * 5.0
    cur = np.stack([centre - half, centre + half], axis=-1).reshape(*lead, n, 6)
    move = rng.choice([0.0, 5.0, 10.0, 14.99, 15.0, 20.0, 40.0], (*lead, n, 1)) * rng.choice([-1, 1], (*lead, n, 3))
    past = (np.stack([centre + move - half, centre + move + half], axis=-1)).reshape(*lead, n, 6)
    cur[rng.random((*lead, n)) < nan_rate, 0] = np.nan
    past[rng.random((*lead, n)) < nan_rate, 3] = np.nan
    return cur, past


@pytest.mark.parametrize("mode", MODES)
def test_vectorised_equals_reference_on_random_scenes(mode):
    rng = np.random.default_rng(2024)
    cur, past = random_scenes(rng, (300,), 8)
    got = compute_relations(cur, past, mode=mode)
    for f in range(len(cur)):
        np.testing.assert_array_equal(got[f], reference_relations(cur[f], past[f], mode), err_msg=f"frame {f}")
    assert got[..., R["surround"]].any() and got[..., R["getting close"]].any()  # the scenes exercise them
    assert got[..., R["fixed moving together"]].any() and got[..., R["moving apart"]].any()


@pytest.mark.parametrize("mode", MODES)
def test_unordered_boxes_follow_the_else_if_chains_literally(mode):
    # Not a real box (x0 > x1), but it shows the chains are else-ifs: both x rules hold, only "left of" is set.
    s, o = box(20, 0, 0, 10, 0, 10), box(5, 10, 20, 30, 0, 10)
    got = {t for t in triples([s, o], mode=mode) if t[1] not in ("stable",)}
    assert got == both_ways(0, "left of", 1) | both_ways(0, "below", 1)
    # the literal kit surround branch can only fire when the object's y0 > y1
    s, o = box(0, 30, 0, 10, 0, 30), box(10, 20, 20, 5, 10, 20)
    if mode == "kit":
        assert (0, "surround", 1) in triples([s, o], mode=mode)
    rng = np.random.default_rng(5)
    cur, past = rng.integers(-4, 5, (2, 200, 5, 6)) * 10.0
    got = compute_relations(cur, past, mode=mode)
    for f in range(len(cur)):
        np.testing.assert_array_equal(got[f], reference_relations(cur[f], past[f], mode), err_msg=f"frame {f}")


coordinate = st.one_of(st.integers(-6, 6).map(lambda v: v * 10.0), st.floats(-80, 80, allow_nan=False))


@st.composite
def interval(draw):
    a, b = draw(coordinate), draw(coordinate)
    return [min(a, b), max(a, b)]


@st.composite
def valid_box(draw):
    return draw(interval()) + draw(interval()) + draw(interval())


@st.composite
def scene(draw):
    n = draw(st.integers(0, 6))
    boxes = [draw(valid_box()) for _ in range(n)]
    past = []
    for b in boxes:
        kind = draw(st.sampled_from(["same", "shift", "random"]))
        if kind == "same":
            past.append(list(b))
        elif kind == "shift":
            d = draw(st.sampled_from([0.0, 10.0, 14.99, 15.0, 30.0, 45.0]))
            past.append(shifted(b, *draw(st.permutations([d, 0.0, 0.0]))))
        else:
            past.append(draw(valid_box()))
    return np.array(boxes, dtype=float).reshape(n, 6), np.array(past, dtype=float).reshape(n, 6)


@settings(max_examples=300, deadline=None)
@given(scene(), st.sampled_from(MODES))
def test_properties(sc, mode):
    cur, past = sc
    rel = compute_relations(cur, past, mode=mode)
    n = len(cur)
    assert rel.shape == (n, n, 15)
    np.testing.assert_array_equal(rel, reference_relations(cur, past, mode))
    assert not rel[np.arange(n), np.arange(n)].any()  # nothing related to itself
    conv = rel.transpose(1, 0, 2)[..., CONV]  # conv[i, j, r] = rel[j, i, converse of r]
    static_pairs = [R[x] for x in ("contact", "left of", "right of", "above", "below", "behind of", "in front of")]
    np.testing.assert_array_equal(rel[..., static_pairs], conv[..., static_pairs])
    np.testing.assert_array_equal(rel[..., DYNAMIC], conv[..., DYNAMIC])  # contact and dynamics symmetric
    np.testing.assert_array_equal(rel[..., DYNAMIC], rel.transpose(1, 0, 2)[..., DYNAMIC])
    assert (rel[..., DYNAMIC].sum(axis=-1) <= 1).all()  # at most one dynamic relation per pair
    # a dynamic relation only where the contact did not change
    for i, j in zip(*np.nonzero(rel[..., DYNAMIC].any(axis=-1))):
        assert _coll(cur[i], cur[j]) == _coll(past[i], past[j])
    surround = rel[..., R["surround"]]
    if mode == "kit":
        assert not rel[..., R["inside"]].any()
        # surround only as the converse of an inside with the lower-index object as the inner one (quirk 3)
        for a, b in zip(*np.nonzero(surround)):
            assert b < a and _inside(cur[b], cur[a])
    else:
        np.testing.assert_array_equal(rel[..., R["inside"]], surround.T)  # inside(i, j) ⇔ surround(j, i)
        for i in range(n):
            for j in range(n):
                assert rel[i, j, R["inside"]] == (i != j and _inside(cur[i], cur[j]))


@settings(max_examples=100, deadline=None)
@given(scene(), st.sampled_from(MODES), st.data())
def test_properties_with_missing_boxes(sc, mode, data):
    cur, past = sc
    n = len(cur)
    gone = data.draw(st.lists(st.booleans(), min_size=n, max_size=n))
    past_gone = data.draw(st.lists(st.booleans(), min_size=n, max_size=n))
    cur[np.array(gone, dtype=bool), 2] = np.nan
    past[np.array(past_gone, dtype=bool), 4] = np.nan
    rel = compute_relations(cur, past, mode=mode)
    np.testing.assert_array_equal(rel, reference_relations(cur, past, mode))
    for k in range(n):
        if gone[k]:
            assert not rel[k].any() and not rel[:, k].any()
        elif past_gone[k]:
            assert not rel[k, :, DYNAMIC].any() and not rel[:, k, DYNAMIC].any()


# ---------------------------------------------------------------------------------------------------------------
# Packing and the spatial_relations JSON form


def test_pack_layout_and_round_trip():
    one_hot = np.eye(15, dtype=bool)
    np.testing.assert_array_equal(pack_relations(one_hot), [1 << r for r in range(15)])
    rng = np.random.default_rng(3)
    mask = rng.random((4, 5, 5, 15)) < 0.3
    bits = pack_relations(mask)
    assert bits.dtype == np.uint16 and bits.shape == (4, 5, 5)
    np.testing.assert_array_equal(unpack_relations(bits), mask)
    # the temporal bit (15) is not a relation of the files: unpack ignores it
    np.testing.assert_array_equal(unpack_relations(np.uint16(1 << 15 | 1 << 2)), one_hot[2])
    with pytest.raises(ValueError, match="last axis of 15"):
        pack_relations(np.zeros((3, 16), dtype=bool))


def test_json_round_trip_of_computed_relations():
    rng = np.random.default_rng(11)
    cur, past = random_scenes(rng, (25,), 7)
    for mode in MODES:
        rel = compute_relations(cur, past, mode=mode)
        for f in range(len(cur)):
            entries = relations_to_json(rel[f])
            assert len(entries) == rel[f].sum()
            np.testing.assert_array_equal(unpack_relations(relations_from_json(entries, 7)), rel[f])
            np.testing.assert_array_equal(relations_from_json(entries, 7), pack_relations(rel[f]))


def test_relations_to_json_canonical_entries():
    b = np.array([A, box(20, 30, 0, 10, 0, 10)])
    entries = relations_to_json(compute_relations(b, b))
    assert entries == [
        {"object_index": 1, "relation_name": "left of", "subject_index": 0},
        {"object_index": 1, "relation_name": "stable", "subject_index": 0},
        {"object_index": 0, "relation_name": "right of", "subject_index": 1},
        {"object_index": 0, "relation_name": "stable", "subject_index": 1},
    ]
    assert relations_to_json(pack_relations(compute_relations(b, b))) == entries  # packed input
    assert relations_to_json(np.zeros((0, 0), np.uint16)) == []
    with pytest.raises(ValueError, match="object 1 has a relation to itself"):
        relations_to_json(np.array([[0, 0], [0, 1]], dtype=np.uint16))
    with pytest.raises(ValueError, match=r"\[N, N\]"):
        relations_to_json(np.zeros((2, 3), np.uint16))


def test_relations_from_json_accepts_any_order_and_duplicates():
    entries = [
        {"subject_index": 2, "relation_name": "below", "object_index": 0},
        {"object_index": 0, "relation_name": "contact", "subject_index": 2},
        {"object_index": 0, "relation_name": "below", "subject_index": 2},
    ]
    bits = relations_from_json(entries, 3)
    expected = np.zeros((3, 3), np.uint16)
    expected[2, 0] = 1 << R["below"] | 1 << R["contact"]
    np.testing.assert_array_equal(bits, expected)
    np.testing.assert_array_equal(relations_from_json([], 2), np.zeros((2, 2), np.uint16))


GOOD = {"object_index": 1, "relation_name": "contact", "subject_index": 0}


@pytest.mark.parametrize(
    "entry, message",
    [
        ({**GOOD, "relation_name": "temporal"}, "unknown relation_name 'temporal'"),
        ({**GOOD, "relation_name": "Contact"}, "unknown relation_name 'Contact'"),
        ({**GOOD, "relation_name": ["contact"]}, "unknown relation_name"),
        ({**GOOD, "object_index": 3}, r"index out of range \(subject_index 0, object_index 3\).*0\.\.2"),
        ({**GOOD, "subject_index": -1}, "index out of range"),
        ({**GOOD, "subject_index": 2**70}, "index out of range"),
        ({**GOOD, "object_index": 0}, "relation of object 0 to itself"),
        ({"object_index": 1, "relation_name": "contact"}, "lacks 'subject_index'"),
        ({"subject_index": 0, "relation_name": "contact"}, "lacks 'object_index'"),
        ({"subject_index": 0, "object_index": 1}, "lacks 'relation_name'"),
        ({**GOOD, "object_index": True}, "expected an integer index, got True"),
        ({**GOOD, "object_index": 1.0}, "expected an integer index, got 1.0"),
        ({**GOOD, "subject_index": "0"}, "expected an integer index, got '0'"),
        ([0, "contact", 1], "entry 1 is not an object"),
    ],
)
def test_relations_from_json_errors_name_file_and_frame(entry, message):
    file = "subject_1/task_1_k_cooking/take_0/spatial_relations/frame_7.json"
    with pytest.raises(KitFormatError, match=message) as info:
        relations_from_json([GOOD, entry], 3, file=file, frame=7)
    assert str(info.value).startswith(f"{file}, frame 7")
    assert info.value.file == file and info.value.frame == 7


def test_relations_from_json_rejects_a_non_list():
    with pytest.raises(KitFormatError, match="f.json, frame 2: expected a list of relations, got dict"):
        relations_from_json({"relations": []}, 3, file="f.json", frame=2)
