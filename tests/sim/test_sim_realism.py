"""Realism: the simulated labels against the real figures carried in the calibration table.

Acceptance (issue 3): every action's share of labelled frames within +-3 percentage points of the real share, every
action's median segment length within a factor 1.5 of the real one, and each task's action set equal to the real
task's. Checked on all 540 recordings of bimacs-sim-v1 (from their scripts: the same labels as the full recordings,
which a test below confirms on a sample).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from bimanual_bench import vocab
from bimanual_bench.sim import calibration, dataset_label_statistics, generate_recording, generate_script
from bimanual_bench.sim.stats import MEDIAN_FACTOR, SHARE_TOLERANCE, label_statistics, realism_report


@pytest.fixture(scope="module")
def stats():
    return dataset_label_statistics("bimacs-sim-v1")


def test_the_carried_real_figures_are_complete_and_consistent():
    assert set(calibration.REAL_ACTION_SHARE) == set(vocab.ACTIONS)
    assert math.isclose(sum(calibration.REAL_ACTION_SHARE.values()), 1.0, abs_tol=1e-3)
    assert set(calibration.REAL_MEDIAN_SEGMENT) == set(vocab.ACTIONS)
    assert set(calibration.REAL_TASK_ACTIONS) == set(vocab.TASKS)
    for task, actions in calibration.REAL_TASK_ACTIONS.items():
        assert set(calibration.REAL_TASK_ACTION_SHARE[task]) == set(actions)
        assert math.isclose(sum(calibration.REAL_TASK_ACTION_SHARE[task].values()), 1.0, abs_tol=1e-3)
        # every task has the manipulation primitives, and exactly its own tool actions
        assert {"idle", "approach", "retreat", "lift", "place", "hold"} <= set(actions)
    assert "stir" in calibration.REAL_TASK_ACTIONS["task_1_k_cooking"]
    assert "drink" in calibration.REAL_TASK_ACTIONS["task_3_k_pouring"]
    assert calibration.REAL_TASK_ACTIONS["task_9_w_sawing"][-1] == "saw"
    # the shared README's published figures (uncleaned) are kept beside the cleaned ones
    assert calibration.REAL_ACTION_SHARE_AS_PUBLISHED["hold"] == pytest.approx(0.27, abs=0.005)
    assert calibration.REAL_MEDIAN_SEGMENT["stir"] == 300.0


def test_every_action_share_is_within_three_points_of_the_real_share(stats):
    share = stats.share()
    for action, real in calibration.REAL_ACTION_SHARE.items():
        assert abs(share[action] - real) <= SHARE_TOLERANCE, (action, share[action], real)


def test_every_action_median_length_is_within_a_factor_1_5_of_the_real_one(stats):
    median = stats.median()
    for action, real in calibration.REAL_MEDIAN_SEGMENT.items():
        assert 1 / MEDIAN_FACTOR <= median[action] / real <= MEDIAN_FACTOR, (action, median[action], real)


def test_each_task_has_the_real_action_set(stats):
    for task in vocab.TASKS:
        assert stats.actions(task) == calibration.REAL_TASK_ACTIONS[task], task


def test_per_task_shares_are_close_too(stats):
    # not an acceptance point, but the per-task fit should hold at a looser tolerance
    for task in vocab.TASKS:
        share = stats.share(task)
        for action, real in calibration.REAL_TASK_ACTION_SHARE[task].items():
            assert abs(share[action] - real) <= 0.05, (task, action, share[action], real)


def test_the_report_says_realistic(stats):
    report = realism_report(stats)
    assert report["realistic"]
    assert report["recordings"] == 540
    assert all(row["share_ok"] and row["median_ok"] for row in report["overall"])


def test_full_recordings_carry_exactly_their_scripts_labels():
    keys = ["subject_1/task_9_w_sawing/take_0", "subject_3/task_2_k_cooking_with_bowls/take_7"]
    recs = [generate_recording("bimacs-sim-v1", k) for k in keys]
    for rec in recs:
        script = generate_script(rec.key, seed=20200)
        assert rec.label_keyframes == tuple(h.keyframes for h in script.hands)
        assert script.num_frames == rec.num_frames
    # statistics counted from recordings or from scripts are the same
    a = label_statistics(recs)
    assert a.recordings == 2
    assert sum(len(v) for v in a.lengths.values()) == sum(
        len(h.keyframes) // 2 - 1 for r in recs for h in (generate_script(r.key, seed=20200).hands)
    )


def test_total_frames_match_the_real_dataset():
    # the real dataset: about 221k frames, mean recording length about 410 frames
    from bimanual_bench.registry import SPECS

    n = np.array([generate_script(k, seed=20200).num_frames for k in SPECS["bimacs-sim-v1"].sim.keys])
    assert 0.95 * 221_000 <= n.sum() <= 1.05 * 221_000
    assert 390 <= n.mean() <= 430
