"""Writing simulated recordings in the KIT format and reading them back with the project's KIT reader is lossless."""

from __future__ import annotations

import json

import numpy as np

from bimanual_bench import kit
from bimanual_bench.kit.objects import BOX_FIELDS, INSTANCE_FIELDS
from bimanual_bench.sim import cam_norm, generate_kit_tree, generate_recording, write_kit_tree

KEYS = ["subject_1/task_9_w_sawing/take_0", "subject_3/task_3_k_pouring/take_7"]


def test_write_then_read_gives_back_exactly_the_in_memory_recordings(tmp_path):
    recs = [generate_recording("bimacs-sim-v1", k) for k in KEYS]
    assert write_kit_tree(tmp_path, recs, seed=20200) == 2
    assert kit.list_recordings(tmp_path, modality="3d_objects") == sorted(KEYS)
    for rec in recs:
        back = kit.read_recording(tmp_path, rec.key)
        assert back.equals(rec), rec.key
        assert np.array_equal(back.labels, rec.labels)
        assert back.fps == rec.fps and back.metadata == rec.metadata


def test_the_tree_has_every_store_the_benchmark_reads(tmp_path):
    rec = generate_recording("bimacs-sim-v1", KEYS[0])
    write_kit_tree(tmp_path, [rec], seed=20200)
    key = rec.key
    assert kit.metadata_path(tmp_path, key, "rgb").is_file() and kit.metadata_path(tmp_path, key, "depth").is_file()
    assert kit.read_metadata(kit.metadata_path(tmp_path, key, "rgb"))["fps"] == 15
    assert kit.ground_truth_path(tmp_path, key).is_file()
    assert kit.list_frames(tmp_path, key, "3d_objects") == list(range(rec.num_frames))
    assert kit.list_frames(tmp_path, key, "spatial_relations") == list(range(rec.num_frames))
    # a frame file looks like the manual's example
    frame = json.loads(kit.derived_frame_path(tmp_path, key, "3d_objects", 0).read_text())
    assert set(frame[0]) == set(INSTANCE_FIELDS)
    assert set(frame[0]["bounding_box"]) == set(BOX_FIELDS)
    cn = kit.read_cam_norm(kit.cam_norm_path(tmp_path))
    assert cn == cam_norm(20200)
    entry = kit.cam_norm_for(cn, key)
    assert 17 <= entry["angle"] <= 21 and -850 < entry["offset_h"] < -750


def test_generate_kit_tree_output_reads_back_as_the_in_memory_recordings(tmp_path):
    out = tmp_path / "tree"
    generate_kit_tree(out, "bimacs-sim-mini-v1", keys=["subject_2/task_6_w_hard_drive/take_1"], processes=1)
    back = kit.read_recording(out, "subject_2/task_6_w_hard_drive/take_1")
    assert back.equals(generate_recording("bimacs-sim-mini-v1", "subject_2/task_6_w_hard_drive/take_1"))
    assert [p.name for p in tmp_path.iterdir()] == ["tree"]  # no temporary folder left behind
