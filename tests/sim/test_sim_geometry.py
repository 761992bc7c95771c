"""bimacs-sim-v2's stage-2 geometry in the noise model, its box statistics, and v1 left as it was."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from bimanual_bench import vocab
from bimanual_bench.registry import DEFAULT_DATASET, SPECS
from bimanual_bench.sim import DEFAULT_NOISE, NOISE_FREE, NOISE_PRESETS, NoiseParams, generate_dataset
from bimanual_bench.sim.box_stats import agrees, match
from bimanual_bench.sim.motion import Trajectories
from bimanual_bench.sim.noise import SYSTEMATIC_TERMS, V2_NOISE, stage2_geometry, v2_noise
from bimanual_bench.sim.world import Body

R, L = vocab.OBJECT_ID["RightHand"], vocab.OBJECT_ID["LeftHand"]
CUP, BOARD = vocab.OBJECT_ID["cup"], vocab.OBJECT_ID["cuttingboard"]
TABLE_Y = -800.0


def body() -> Body:
    torso = np.array([-200.0, 200.0, -780.0, -300.0, -1700.0, -1500.0])
    return Body(torso=torso, mouth=np.zeros(3), rest=np.zeros((2, 3)), hand_size=100.0, table_y=TABLE_Y,
                table_x=0.0, dom_sign=-1.0)  # fmt: skip


def traj(boxes: list[list[float]], classes: list[int], held: list[bool]) -> Trajectories:
    """One frame of the given true boxes."""
    b = np.array(boxes, dtype=float)[:, None, :]
    return Trajectories(
        class_ids=np.array(classes, np.int8), boxes=b, held=np.array(held)[:, None], labels=tuple("x" * len(classes))
    )


HAND_R = [0.0, 100.0, -700.0, -600.0, -1300.0, -1200.0]
HAND_L = [500.0, 600.0, -700.0, -600.0, -1300.0, -1200.0]


def test_v1_noise_has_no_geometry_so_its_boxes_are_the_true_ones():
    t = traj([HAND_R, HAND_L, [10, 90, -790, -680, -1290, -1210]], [R, L, CUP], [True, False, True])
    assert not DEFAULT_NOISE.has_geometry and not NOISE_FREE.has_geometry
    assert np.array_equal(stage2_geometry(t, body(), DEFAULT_NOISE), t.boxes)


def test_hold_merge_moves_each_face_toward_the_union_with_the_nearer_hand():
    cup = [10.0, 90.0, -790.0, -680.0, -1290.0, -1210.0]  # in the right hand, whose box reaches higher and deeper
    t = traj([HAND_R, HAND_L, cup], [R, L, CUP], [True, False, True])
    p = replace(NOISE_FREE, hold_merge=(0.0, 0.0, 0.0, 1.0, 0.5, 0.0))
    out = stage2_geometry(t, body(), p)[2, 0]
    # y1 all the way to the hand's top (-600), z0 half way to its back (-1300): -1290 + 0.5 * -10
    assert out.tolist() == [10.0, 90.0, -790.0, -600.0, -1295.0, -1210.0]
    t_free = traj([HAND_R, HAND_L, cup], [R, L, CUP], [False, False, False])  # not held: unchanged
    assert stage2_geometry(t_free, body(), p)[2, 0].tolist() == cup


def test_contact_merge_takes_in_touching_objects_only():
    cup = [10.0, 90.0, -770.0, -680.0, -1290.0, -1210.0]
    board_touching = [-100.0, 300.0, -800.0, -775.0, -1400.0, -1100.0]  # 5 mm below the cup: one cluster
    board_apart = [-100.0, 300.0, -830.0, -800.0, -1400.0, -1100.0]  # 30 mm below: two clusters
    p = replace(NOISE_FREE, contact_merge=(0.0, 0.0, 1.0, 0.0, 0.0, 0.0))
    far = [2000.0, 2100.0, 0.0, 100.0, 0.0, 100.0]  # hands out of the way
    touching = stage2_geometry(traj([far, far, cup, board_touching], [R, L, CUP, BOARD], [0, 0, 0, 0]), body(), p)
    assert touching[2, 0, 2] == -800.0  # the cup's bottom down to the board's
    assert touching[3, 0, 3] == -775.0  # y1 is not a merged face here
    apart = stage2_geometry(traj([far, far, cup, board_apart], [R, L, CUP, BOARD], [0, 0, 0, 0]), body(), p)
    assert apart[2, 0].tolist() == cup


def test_hand_visible_keeps_the_top_and_front_faces():
    t = traj([[0.0, 100.0, 0.0, 100.0, -100.0, 0.0], HAND_L], [R, L], [False, False])
    out = stage2_geometry(t, body(), replace(NOISE_FREE, hand_visible=(0.8, 0.5, 0.7)))[0, 0]
    assert out == pytest.approx([10.0, 90.0, 50.0, 100.0, -70.0, 0.0])


def test_table_crop_cuts_the_bottom_slice_of_objects_on_the_table():
    on_table = [0.0, 50.0, TABLE_Y, TABLE_Y + 40.0, -1300.0, -1250.0]
    lifted = [0.0, 50.0, TABLE_Y + 100.0, TABLE_Y + 140.0, -1300.0, -1250.0]
    t = traj([HAND_R, HAND_L, on_table, lifted], [R, L, CUP, CUP], [0, 0, 0, 0])
    out = stage2_geometry(t, body(), replace(NOISE_FREE, table_crop_mm=4.0))
    assert out[2, 0, 2] == TABLE_Y + 4.0 and out[2, 0, 3] == TABLE_Y + 40.0
    assert out[3, 0].tolist() == lifted
    assert out[0, 0].tolist() == HAND_R  # hands use the uncropped cloud


@pytest.mark.parametrize(
    "field, value",
    [("hold_merge", (0.5,) * 3), ("contact_merge", (0.0,) * 5 + (1.5,)), ("hand_visible", (0.0, 1.0, 1.0)),
     ("table_crop_mm", -1.0)],
)  # fmt: skip
def test_geometry_terms_are_checked(field, value):
    with pytest.raises(ValueError, match=f"NoiseParams.{field}"):
        NoiseParams(**{field: value})


def test_scaling_keeps_geometry_and_merged_scales_the_merges_only():
    p = replace(DEFAULT_NOISE, hold_merge=(0.2,) * 6, contact_merge=(0.6,) * 6, hand_visible=(0.9, 0.8, 0.7))
    s = p.scaled(2.0)
    assert all(getattr(s, n) == getattr(p, n) for n in SYSTEMATIC_TERMS)
    assert s.jitter_mm == (10.0, 10.0, 18.0)
    m = p.merged(2.0)
    assert m.hold_merge == (0.4,) * 6 and m.contact_merge == (1.0,) * 6  # clipped to the union
    assert m.hand_visible == p.hand_visible and m.jitter_mm == p.jitter_mm


def test_v2_noise_is_v1_chance_times_the_factor_with_v1_annotation_and_world():
    from bimanual_bench.sim import perception_fit as fit

    assert NOISE_PRESETS["v2"] is V2_NOISE
    f = fit.PERCEPTION_FACTOR
    assert V2_NOISE.jitter_mm == pytest.approx(tuple(x * f for x in DEFAULT_NOISE.jitter_mm))
    assert V2_NOISE.miss_rate["knife"] == pytest.approx(DEFAULT_NOISE.miss_rate["knife"] * f)
    assert V2_NOISE.label_jitter_s == DEFAULT_NOISE.label_jitter_s
    assert V2_NOISE.green_bottle_prob == DEFAULT_NOISE.green_bottle_prob
    assert V2_NOISE.table_crop_mm == fit.GEOMETRY["table_crop_mm"]
    assert v2_noise(perception=1.0, merge=0.0).jitter_mm == DEFAULT_NOISE.jitter_mm
    assert v2_noise(perception=1.0, merge=0.0).hold_merge == (0.0,) * 6


def test_v2_is_the_default_and_v1_is_superseded_but_kept():
    assert DEFAULT_DATASET == "bimacs-sim-v2"
    assert SPECS["bimacs-sim-v2"].sim.noise == "v2" and SPECS["bimacs-sim-mini-v2"].sim.noise == "v2"
    assert SPECS["bimacs-sim-v1"].superseded_by == "bimacs-sim-v2"
    assert SPECS["bimacs-sim-mini-v1"].superseded_by == "bimacs-sim-mini-v2"
    assert SPECS["bimacs-sim-v1"].sim.noise == "default"


@pytest.fixture(scope="module")
def minis():
    return generate_dataset("bimacs-sim-mini-v1"), generate_dataset("bimacs-sim-mini-v2")


def test_v1_recordings_are_bit_identical_to_before(minis):
    from bimanual_bench import cache

    arrays, header = cache.pack(minis[0])
    assert cache.content_hash(arrays, header) == "f117fe86491dcac0304b652025949b6f676a58faa1f34a79044e55d39c685443"


def test_v2_has_v1s_scripts_and_labels_and_noisier_boxes(minis):
    v1, v2 = minis
    assert [r.key for r in v1] == [r.key for r in v2]
    for a, b in zip(v1, v2):
        assert np.array_equal(a.labels, b.labels) and a.label_keyframes == b.label_keyframes
    assert any(len(a.boxes) != len(b.boxes) or not np.array_equal(a.boxes, b.boxes) for a, b in zip(v1, v2))
    # more perception noise: more frames where an instance is missing, more false-positive instances
    n1 = sum(len(r.instance_names) for r in v1)
    n2 = sum(len(r.instance_names) for r in v2)
    assert n2 > n1


def test_box_stat_agreement_rule():
    assert agrees("iou", 0.54, 0.5, 0.0) and not agrees("iou", 0.56, 0.5, 0.0)
    assert agrees("size_y", 1.09, 1.0, 0.0) and not agrees("size_y", 0.89, 1.0, 0.0)
    assert agrees("shift_y", 14.0, 5.0, 100.0) and not agrees("shift_y", 16.0, 5.0, 100.0)  # 10 % of the extent


def test_match_is_one_to_one_by_class_and_iou():
    true = np.array([[0, 10, 0, 10, 0, 10], [20, 30, 0, 10, 0, 10], [0, 10, 0, 10, 0, 10]], float)
    cls = np.array([CUP, CUP, BOARD])
    obs = np.array([[21, 31, 0, 10, 0, 10], [1, 11, 0, 10, 0, 10], [50, 60, 0, 10, 0, 10]], float)
    assert match(true, cls, obs, np.array([CUP, CUP, CUP])).tolist() == [1, 0, -1]  # no board observed


def test_box_stats_command_prints_both_columns(capsys):
    from bimanual_bench.cli import main

    args = ["sim", "box-stats", "--recordings", "1", "--frames", "8", "--quiet", "--dataset", "bimacs-sim-v1"]
    assert main(args) == 0
    out = capsys.readouterr().out
    assert "stage 2" in out and "noise model" in out and "statistics within 10 % of stage 2's" in out
    assert main(["sim", "box-stats", "--recordings", "0"]) == 1


def test_without_geometry_the_model_keeps_a_resting_objects_true_size():
    from bimanual_bench.sim.box_stats import default_recordings, run_box_stats

    result = run_box_stats(default_recordings(1), noise="noise_free", frames=8)
    alone = result["noise model"]["object alone"]
    assert alone["n"] > 0 and alone["size_x"] == pytest.approx(1.0) and alone["size_y"] == pytest.approx(1.0)
    assert result["stage 2"]["object alone"]["size_y"] < 1.0  # stage 2 loses the bottom slice to the table crop
