"""Stages 2–3 end to end: a synthetic RGB-D recording written with the KIT writers, extracted, written, read back;
bad inputs; the ``extract`` and ``show`` commands."""

from __future__ import annotations

import shutil

import cv2
import numpy as np
import pytest

from bimanual_bench import vocab
from bimanual_bench.cli import main
from bimanual_bench.errors import KitFormatError
from bimanual_bench.kit import (
    depth_frame_path,
    derived_frame_path,
    metadata_path,
    read_recording,
    write_labels,
    write_recording,
)
from bimanual_bench.kit.paths import ground_truth_path
from bimanual_bench.perception.inputs import locate_recording, open_recording
from bimanual_bench.perception.pipeline import FrameExtractor, extract_recording
from bimanual_bench.perception.relations import compute_relation_bits
from bimanual_bench.perception.synthetic import scene_frames, table_scene, write_inputs

KEY = "subject_2/task_1_k_cooking/take_3"
FRAMES = 4


@pytest.fixture(scope="module")
def template(tmp_path_factory):
    """A KIT root with one 4-frame synthetic recording (4 objects, two hands) and its true boxes."""
    root = tmp_path_factory.mktemp("kit")
    scene = table_scene(4, seed=1)
    depths, dets, poses, truth = scene_frames(scene, FRAMES, seed=1)
    write_inputs(root, KEY, depths, dets, poses, cam_norm=scene.cam_norm)
    write_labels(ground_truth_path(root, KEY), [0, 1, 2, 3, FRAMES - 1], [0, 0, FRAMES - 1])
    return root, scene, truth


@pytest.fixture
def root(template, tmp_path):
    dst = tmp_path / "kit"
    shutil.copytree(template[0], dst)
    return dst


def test_locate_recording_from_its_folder(root):
    assert locate_recording(root / "bimacs_rgbd_data" / KEY) == (root, KEY)
    assert locate_recording(root / "bimacs_derived_data" / KEY) == (root, KEY)
    assert locate_recording(root, KEY) == (root, KEY)
    with pytest.raises(KitFormatError, match="expected a recording folder"):
        locate_recording(root)


def test_extract_recording_end_to_end(template, root):
    _, scene, truth = template
    rec = extract_recording(root / "bimacs_rgbd_data" / KEY, progress=False)
    assert rec.key == KEY and rec.fps == 30.0 and rec.num_frames == FRAMES
    assert rec.counts.tolist() == [6] * FRAMES
    assert rec.instance_names == ("RightHand_0", "LeftHand_1", "bowl_2", "cup_3", "bottle_4", "sponge_5")
    names = [rec.instance_names[i] for i in rec.instance_ids[rec.frame_slice(0)]]
    assert names == list(rec.instance_names)
    assert rec.class_ids[rec.frame_slice(0)].tolist() == [vocab.RIGHT_HAND, vocab.LEFT_HAND, 0, 7, 6, 10]
    assert rec.detector_class[:2].tolist() == [0, 0] and rec.certainties[:2].tolist() == [1.0, 1.0]
    # Frame 0 (nothing to smooth with): the boxes are the visible surfaces of the true boxes (the table crop takes
    # the objects' bottom 10 mm; the right hand touches the bottle and its arm, so their clusters take them in).
    boxes0 = rec.boxes[rec.frame_slice(0)]
    true0 = truth[0][[4, 5, 0, 1, 2, 3]]  # truth rows: objects, then the right and left hand
    free = [1, 2, 3, 5]  # left hand, bowl, cup, sponge
    assert np.abs(boxes0[free] - true0[free]).max() < 12
    assert np.abs(boxes0[[0, 4], :2] - true0[[0, 4], :2]).max() < 5  # x extents of the right hand and the bottle
    assert np.array_equal(rec.past_boxes[rec.frame_slice(0)], boxes0)
    # Relations are stage 3 on the frame's boxes and past boxes.
    for t in range(FRAMES):
        s = rec.frame_slice(t)
        expected = compute_relation_bits(rec.boxes[s][None], rec.past_boxes[s][None], mode="kit")[0]
        assert np.array_equal(rec.frame_relations(t), expected)
    assert rec.labels.shape == (2, FRAMES) and rec.labels[0].tolist() == [1, 1, 3, 3]
    assert rec.metadata["frameCount"] == FRAMES


def test_written_recording_reads_back(root, tmp_path):
    rec = extract_recording(root, KEY, progress=False, mode="corrected")
    out = tmp_path / "out"
    write_recording(out, rec)
    back = read_recording(out, KEY)
    assert back.equals(rec)


def test_same_as_frame_by_frame(root):
    inputs = open_recording(root, KEY)
    ex = FrameExtractor(inputs.camera, inputs.table)
    rec = extract_recording(inputs, progress=False)
    for n in range(FRAMES):
        out = ex.process(inputs.read_depth(n), inputs.objects_2d[n], inputs.hand_pose[n], inputs.time_ms(n))
        assert np.array_equal(out.tracked.boxes, rec.boxes[rec.frame_slice(n)])


def test_camera_from_cam_norm(root, template):
    inputs = open_recording(root, KEY)
    assert inputs.camera.tilt_deg == template[1].cam_norm["angle"]
    assert (inputs.table.offset_rl, inputs.table.offset_h, inputs.table.offset_d) == (40, -810, -1300)


# --- bad input ---------------------------------------------------------------------------------------------------


def test_missing_depth_frame(root):
    path = depth_frame_path(root, KEY, 2)
    path.unlink()
    with pytest.raises(KitFormatError, match="missing depth frame") as info:
        extract_recording(root, KEY, progress=False)
    assert info.value.file == str(path) and info.value.frame == 2


@pytest.mark.parametrize(
    "image, message",
    [
        (np.zeros((240, 320, 3), np.uint8), "expected a 640×480 3-channel 8-bit image"),
        (np.zeros((480, 640), np.uint8), "1-channel"),
        (np.zeros((480, 640), np.uint16), "1-channel uint16"),
    ],
)
def test_wrongly_encoded_depth_frame(root, image, message):
    path = depth_frame_path(root, KEY, 1)
    assert cv2.imwrite(str(path), image)
    with pytest.raises(KitFormatError, match=message) as info:
        extract_recording(root, KEY, progress=False)
    assert info.value.file == str(path) and info.value.frame == 1


def test_2d_files_that_do_not_match_the_frame_count(root):
    extra = derived_frame_path(root, KEY, "2d_objects", FRAMES)
    shutil.copy(derived_frame_path(root, KEY, "2d_objects", 0), extra)
    with pytest.raises(KitFormatError, match="beyond the recording's 4 frames") as info:
        extract_recording(root, KEY, progress=False)
    assert info.value.file == str(extra)
    extra.unlink()
    missing = derived_frame_path(root, KEY, "hand_pose", 3)
    missing.unlink()
    with pytest.raises(KitFormatError, match="missing hand_pose frame file") as info:
        extract_recording(root, KEY, progress=False)
    assert info.value.file == str(missing)


def test_recording_without_metadata(root):
    path = metadata_path(root, KEY, "depth")
    path.unlink()
    with pytest.raises(KitFormatError, match="missing metadata.csv") as info:
        extract_recording(root, KEY, progress=False)
    assert info.value.file == str(path)


def test_metadata_that_disagree(root):
    rgb = metadata_path(root, KEY, "rgb")
    rgb.write_text(rgb.read_text().replace("frameCount,unsigned int,4", "frameCount,unsigned int,5"))
    with pytest.raises(KitFormatError, match="frameCount 5 disagrees") as info:
        open_recording(root, KEY)
    assert info.value.file == str(rgb)


def test_missing_cam_norm(root):
    (root / "bimacs_rgbd_data_cam_norm.json").unlink()
    with pytest.raises(KitFormatError, match="missing cam-norm file.*--cam-norm"):
        open_recording(root, KEY)


# --- command line --------------------------------------------------------------------------------------------------


def test_extract_command(root, tmp_path, capsys):
    out = tmp_path / "derived"
    rec_dir = str(root / "bimacs_rgbd_data" / KEY)
    assert main(["extract", rec_dir, "--out", str(out), "--quiet"]) == 0
    assert "4 frames, 6.00 instances/frame" in capsys.readouterr().out
    back = read_recording(out, KEY)
    assert back.num_frames == FRAMES and back.labels is not None
    assert (out / "bimacs_derived_data" / KEY / "spatial_relations" / "frame_3.json").is_file()
    # A second run refuses to overwrite, unless asked to.
    assert main(["extract", rec_dir, "--out", str(out), "--quiet"]) == 1
    assert "--overwrite" in capsys.readouterr().err
    assert main(["extract", rec_dir, "--out", str(out), "--quiet", "--overwrite", "--mode", "corrected"]) == 0
    # Bad input is one clear line naming the file.
    metadata_path(root, KEY, "depth").unlink()
    assert main(["extract", rec_dir, "--out", str(out), "--quiet", "--overwrite"]) == 1
    err = capsys.readouterr().err
    assert err.startswith("bimanual-bench: error: ") and "depth/metadata.csv: missing metadata.csv" in err


def test_show_command(root, tmp_path):
    png = tmp_path / "frame.png"
    assert main(["show", str(root), "--key", KEY, "--frame", "2", "--out", str(png), "--quiet"]) == 0
    image = cv2.imread(str(png))
    assert image.shape[1] == 640 + 420 and image.shape[0] >= 480
    # Drawing the files of an extracted root instead.
    out = tmp_path / "derived"
    assert main(["extract", str(root / "bimacs_rgbd_data" / KEY), "--out", str(out), "--quiet"]) == 0
    png2 = tmp_path / "files.png"
    assert main(["show", str(root / "bimacs_rgbd_data" / KEY), "--frame", "3", "--out", str(png2), "--derived",
                 str(out)]) == 0  # fmt: skip
    assert cv2.imread(str(png2)) is not None
    assert main(["show", str(root), "--key", KEY, "--frame", "9", "--out", str(png)]) == 1


def test_worker_threads_give_the_same_result(root):
    one = extract_recording(root, KEY, progress=False)
    two = extract_recording(root, KEY, progress=False, workers=2)
    assert two.equals(one)
    with pytest.raises(ValueError, match="workers"):
        FrameExtractor(open_recording(root, KEY).camera, open_recording(root, KEY).table, workers=0)
