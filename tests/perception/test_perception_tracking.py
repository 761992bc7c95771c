"""Stage 2 over time: the Gaussian smoothing weights, smoothed and past boxes, and the working-memory tracker."""

from __future__ import annotations

import math

import numpy as np
import pytest

from bimanual_bench import vocab
from bimanual_bench.perception.smoothing import (
    PAST_WINDOW_MS,
    SMOOTHING_SIGMA_MS,
    frame_weights,
    gaussian_weights,
    past_box,
    smooth_box,
)
from bimanual_bench.perception.tracking import NUM_CLASSES, Observations, Tracker

BOWL, CUP, WHISK = (vocab.OBJECT_ID[c] for c in ("bowl", "cup", "whisk"))


def obs(*rows):
    """Observations from ``(centre_x, centre_y, box, {class: certainty})`` rows."""
    n = len(rows)
    cand = np.zeros((n, NUM_CLASSES), dtype=bool)
    classes, certs = [], []
    for i, (_, _, _, c) in enumerate(rows):
        for k in c:
            cand[i, k] = True
        top = max(c, key=c.get)
        classes.append(top)
        certs.append(c[top])
    return Observations(
        centres=np.array([[x, y] for x, y, _, _ in rows], dtype=float).reshape(n, 2),
        boxes=np.array([b for _, _, b, _ in rows], dtype=float).reshape(n, 6),
        candidates=cand,
        classes=np.array(classes, dtype=np.int64),
        certainties=np.array(certs, dtype=float),
        detector_class=np.array([vocab.DETECTOR_CLASS_INDEX[c] for c in classes], dtype=np.int16),
        colours=np.zeros((n, 3), dtype=np.uint8),
    )


def box(x):
    return [x, x + 10, 0, 10, -1010, -1000]


# --- smoothing -----------------------------------------------------------------------------------------------------


def test_smoothing_weights_at_30_fps():
    w = frame_weights(30)
    assert len(w) == 8  # lags 0..7 frames (233 ms); 8 frames = 267 ms is outside the 250 ms window
    assert np.allclose(w, [1, 0.92, 0.73, 0.49, 0.28, 0.14, 0.06, 0.02], atol=0.006)
    assert np.allclose(w, np.exp(-0.08 * np.arange(8) ** 2))  # (k / 30 s)^2 / (2 (1/12 s)^2) = 0.08 k^2
    assert SMOOTHING_SIGMA_MS * 3 == pytest.approx(250)


def test_smoothing_weights_at_15_fps():
    w = frame_weights(15)
    assert len(w) == 4  # lags 0..3 frames (200 ms)
    assert np.allclose(w, [1, 0.726, 0.278, 0.056], atol=0.001)
    assert np.allclose(w, np.exp(-0.32 * np.arange(4) ** 2))
    assert gaussian_weights([0.0, 250 / 3])[1] == pytest.approx(math.exp(-0.5))


def test_smoothed_boxes_are_stored_and_reused():
    w1, w2 = math.exp(-0.08), math.exp(-0.32)
    raw = np.array([box(0), box(30), box(60)], dtype=float)
    s0 = smooth_box(raw[0], [], np.zeros((0, 6)), 0.0)
    assert np.array_equal(s0, raw[0])
    s1 = smooth_box(raw[1], [0.0], [s0], 1000 / 30)
    assert np.allclose(s1, (w1 * s0 + raw[1]) / (w1 + 1))
    s2 = smooth_box(raw[2], [0.0, 1000 / 30], [s0, s1], 2000 / 30)
    assert np.allclose(s2, (w2 * s0 + w1 * s1 + raw[2]) / (w2 + w1 + 1))
    # Observations older than 250 ms do not count.
    assert np.array_equal(smooth_box(raw[2], [0.0], [s0], 251.0), raw[2])


def test_past_box_is_the_oldest_within_a_third_of_a_second():
    assert PAST_WINDOW_MS == pytest.approx(1000 / 3)
    times = np.arange(12) * 1000 / 30
    boxes = np.array([box(k) for k in range(12)], dtype=float)
    now = 12 * 1000 / 30
    assert past_box(times, boxes, now, boxes[-1])[0] == 2  # 10 frames back (333.3 ms), not 11
    assert past_box(times[:5], boxes[:5], 5 * 1000 / 30, boxes[4])[0] == 0  # the oldest there is
    assert past_box(times[:1], boxes[:1], 1000.0, np.array(box(99)))[0] == 99  # none within: the current box
    times15 = np.arange(8) * 1000 / 15
    assert past_box(times15, boxes[:8], 8 * 1000 / 15, boxes[7])[0] == 3  # 5 frames back at 15 fps


# --- tracker -------------------------------------------------------------------------------------------------------


def run(tracker, frames, fps=30.0):
    return [tracker.update(t * 1000 / fps, o) for t, o in frames]


def test_names_counter_and_creation_order():
    tr = Tracker()
    f0 = tr.update(0.0, obs((0.5, 0.5, box(0), {BOWL: 0.9}), (0.2, 0.2, box(100), {CUP: 0.8})))
    assert f0.names == ("bowl_0", "cup_1")
    assert f0.class_ids.tolist() == [BOWL, CUP]
    f1 = tr.update(33.3, obs((0.21, 0.2, box(100), {CUP: 0.8}), (0.8, 0.8, box(200), {WHISK: 0.5})))
    assert f1.names == ("cup_1", "whisk_2")  # bowl_0 not observed: not output
    f2 = tr.update(66.7, obs((0.8, 0.8, box(200), {WHISK: 0.5}), (0.5, 0.5, box(0), {BOWL: 0.9})))
    assert f2.names == ("bowl_0", "whisk_2")  # creation order, whatever the observation order
    assert f2.observation.tolist() == [1, 0]


def test_new_instance_needs_certainty_0_06():
    tr = Tracker()
    assert tr.update(0.0, obs((0.5, 0.5, box(0), {BOWL: 0.059}))).names == ()
    assert tr.update(33.3, obs((0.5, 0.5, box(0), {BOWL: 0.06}))).names == ("bowl_0",)
    # A known instance takes an observation of any certainty.
    assert tr.update(66.7, obs((0.5, 0.5, box(0), {BOWL: 0.01}))).names == ("bowl_0",)


def test_greedy_nearest_in_creation_order():
    tr = Tracker()
    tr.update(0.0, obs((0.40, 0.5, box(0), {BOWL: 0.9}), (0.60, 0.5, box(100), {BOWL: 0.9})))
    # bowl_0 (last at x 0.40) is visited first and takes the nearest observation, x 0.52, although bowl_1 (last at
    # 0.60) is nearer to it still; bowl_1 gets what is left, however far (no gate).
    out = tr.update(33.3, obs((0.52, 0.5, box(1), {BOWL: 0.9}), (0.95, 0.5, box(101), {BOWL: 0.9})))
    assert out.names == ("bowl_0", "bowl_1")
    assert out.observation.tolist() == [0, 1]


def test_candidates_decide_matching_and_the_output_class_can_differ():
    tr = Tracker()
    tr.update(0.0, obs((0.5, 0.5, box(0), {BOWL: 0.9})))
    # The detector now calls it a cup, with bowl as a second candidate: still bowl_0, output class cup.
    out = tr.update(33.3, obs((0.5, 0.5, box(0), {CUP: 0.7, BOWL: 0.2})))
    assert out.names == ("bowl_0",) and out.class_ids.tolist() == [CUP]
    assert out.certainties.tolist() == [0.7]
    # An observation without the instance's class among its candidates starts a new instance.
    out = tr.update(66.7, obs((0.5, 0.5, box(0), {CUP: 0.7})))
    assert out.names == ("cup_1",)


def test_short_occlusion_keeps_the_name_and_a_long_one_does_not():
    seen = obs((0.5, 0.5, box(0), {BOWL: 0.9}))
    none = Observations.empty()
    tr = Tracker()
    names = []
    for t in range(200):
        # Seen at 0..9, hidden 10..59 (last seen 9, back at 60: 1700 ms), seen 60..70, hidden until 140 (last seen
        # 70, back at 141: 2367 ms), seen 141..
        visible = t < 10 or 60 <= t <= 70 or t >= 141
        out = tr.update(t * 1000 / 30, seen if visible else none)
        names.append(out.names)
        assert bool(out.names) == visible
    assert {n for n in names[:71] if n} == {("bowl_0",)}
    assert names[141] == ("bowl_1",) and names[199] == ("bowl_1",)


def test_memory_boundary_is_2000_ms():
    seen = obs((0.5, 0.5, box(0), {BOWL: 0.9}))
    tr = Tracker()
    tr.update(0.0, seen)
    tr.update(1000.0, Observations.empty())
    assert tr.update(2000.0, seen).names == ("bowl_0",)  # exactly 2000 ms old: still remembered
    tr.update(3000.0, Observations.empty())
    assert tr.update(4000.001, seen).names == ("bowl_1",)  # older than 2000 ms: forgotten
    with pytest.raises(ValueError, match="must not decrease"):
        tr.update(100.0, seen)


def test_tracker_smooths_and_returns_past_boxes():
    tr = Tracker()
    outs = [tr.update(t * 1000 / 30, obs((0.5, 0.5, box(3.0 * t), {BOWL: 0.9}))) for t in range(15)]
    assert np.array_equal(outs[0].boxes[0], box(0)) and np.array_equal(outs[0].past_boxes[0], box(0))
    w1 = math.exp(-0.08)
    assert np.allclose(outs[1].boxes[0], (w1 * np.array(box(0)) + box(3)) / (w1 + 1))
    # The past box of frame 14 is the stored smoothed box of frame 4 (10 frames back).
    assert np.array_equal(outs[14].past_boxes[0], outs[4].boxes[0])
    # The causal filter lags behind the moving raw box.
    assert outs[14].boxes[0][0] < 3.0 * 14
