"""The table and head context nodes: off changes nothing (byte for byte), hand-checked relations, mirroring, where
the boxes come from (simulator geometry, cam-norm, the head estimated from a rendered frame), and laziness."""

from __future__ import annotations

import numpy as np
import pytest
from builders import FIXTURES, RELATION_BIT, make_recording, tiny_dataset

from bimanual_bench import cache, vocab
from bimanual_bench.context_boxes import ContextError, context_provider, kit_context_boxes, table_from_cam_norm
from bimanual_bench.data import Dataset
from bimanual_bench.graphs import (
    CONTEXT_CLASS,
    NODE_CLASSES,
    TEMPORAL_BIT,
    SceneGraphs,
    check_context,
    mirror_bits,
    mirror_classes,
    with_context_objects,
)
from bimanual_bench.kit.detections import BODY_25_JOINTS, PoseFrame
from bimanual_bench.perception.head import FACE_KEYPOINTS, HEAD_SIZE_MM, head_box_from_pose
from bimanual_bench.perception.relations import compute_relation_bits

B = RELATION_BIT
T = int(TEMPORAL_BIT)
TABLE, HEAD = CONTEXT_CLASS["table"], CONTEXT_CLASS["head"]
SIM_KEY = "subject_3/task_3_k_pouring/take_2"
SIM_SEED = 20200


def _before_context() -> dict[str, np.ndarray]:
    """The graphs module's outputs before the context options (its frozen copy, last in commit cfab20e's
    ``tests/fixtures/graphs_before_context.py``) on the ``recordings`` fixture: ``table/<name>`` for the tables,
    ``<features>/<window>/<mirror>/<name>`` for the batches (mirror 0: none, 1: all, 2: the mask drawn below)."""
    with np.load(FIXTURES / "graphs_before_context.npz") as saved:
        return {k: saved[k] for k in saved.files}


def _random_recording(rng, key):
    """Random instances (some frames empty, some boxes NaN), random relations."""
    pool = [f"{vocab.OBJECTS[c]}_{i}" for i, c in enumerate(rng.integers(0, 16, size=9))]
    frames, relations = [], []
    for _ in range(int(rng.integers(1, 14))):
        objs = list(rng.choice(pool, size=int(rng.integers(0, 6)), replace=False))
        rel = {(i, j): [str(rng.choice(vocab.RELATIONS))] for i in range(len(objs)) for j in range(len(objs))}
        frames.append(objs)
        relations.append({k: v for k, v in rel.items() if k[0] != k[1] and rng.random() < 0.6})
    m = sum(len(f) for f in frames)
    boxes = np.sort(rng.normal(0, 300, size=(m, 3, 2)), axis=2).reshape(m, 6)
    boxes[rng.random(m) < 0.1] = np.nan
    return make_recording(frames, relations, key=key, boxes=boxes)


@pytest.fixture(scope="module")
def recordings():
    rng = np.random.default_rng(11)
    recs = [_random_recording(rng, f"subject_{s}/task_2_k_cooking_with_bowls/take_0") for s in range(1, 4)]
    return recs + list(tiny_dataset(subjects=(1, 2)).recordings)


_BATCH_ARRAYS = (
    "node_class",
    "node_centroid",
    "node_instance",
    "node_age",
    "node_source",
    "edge_bits",
    "senders",
    "receivers",
    "node_offsets",
    "edge_offsets",
    "mirrored",
)
_TABLES = (
    "recording_starts",
    "frame_recording",
    "frame_first",
    "node_offsets",
    "class_ids",
    "instance_ids",
    "boxes",
    "centroids",
    "labels",
    "edge_senders",
    "edge_receivers",
    "edge_bits",
    "spatial_starts",
    "spatial_counts",
    "temporal_starts",
    "temporal_counts",
)


def _same_bytes(a: np.ndarray, b: np.ndarray) -> bool:
    a, b = np.ascontiguousarray(a), np.ascontiguousarray(b)
    return a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes()


def test_off_is_byte_identical_to_the_code_before_the_options(recordings):
    old = _before_context()
    for new in (SceneGraphs(recordings), SceneGraphs(recordings, context=())):
        for name in _TABLES:
            assert _same_bytes(getattr(new, name), old[f"table/{name}"]), name
        rng = np.random.default_rng(0)
        frames = np.arange(new.num_frames)
        for features in ("all", "contact", "centroids"):
            for window in (1, 3, 10):
                for m, mirror in enumerate((False, True, rng.random(len(frames)) < 0.5)):
                    # v1's mirroring is the code before, byte for byte
                    a = new.batch(frames, window=window, mirror=mirror, features=features, mirroring="lateral-bits")
                    key = f"{features}/{window}/{m}"
                    for name in _BATCH_ARRAYS:
                        assert _same_bytes(getattr(a, name), old[f"{key}/{name}"]), (features, window, name)
                    assert _same_bytes(a.node_features(), old[f"{key}/node_features"])
                    assert _same_bytes(a.edge_features(), old[f"{key}/edge_features"])
                    assert a.feature_mode == features and a.num_classes == 16
                    # the mirror image differs from it only in the mirrored nodes' lateral coordinate
                    b = new.batch(frames, window=window, mirror=mirror, features=features)
                    for name in _BATCH_ARRAYS:
                        if name != "node_centroid":
                            assert _same_bytes(getattr(b, name), old[f"{key}/{name}"]), (features, window, name)
                    flip = np.repeat(np.broadcast_to(mirror, frames.shape), b.n_node)
                    want = old[f"{key}/node_centroid"].copy()
                    want[flip, 0] = -want[flip, 0]
                    np.testing.assert_array_equal(b.node_centroid, want)
                    feats = old[f"{key}/node_features"].copy()
                    if features == "centroids":
                        feats[flip, 16] = -feats[flip, 16]
                    np.testing.assert_array_equal(b.node_features(), feats)


def _hand_checked_recording():
    """Two frames of the right hand and a bowl; the hand hovers 20 mm over the table, then rests on it, moving."""
    hand0 = [-200.0, -110.0, -780.0, -690.0, -1300.0, -1210.0]  # above the table top (y = -800), still
    hand1 = [-200.0, -110.0, -800.0, -710.0, -1300.0, -1210.0]  # touching the table top, moved 40 mm in x
    bowl = [0.0, 165.0, -790.0, -715.0, -1380.0, -1215.0]
    boxes = np.array([hand0, bowl, hand1, [np.nan] * 6])  # frame 1: the bowl has no box
    rec = make_recording(
        [["RightHand_0", "bowl_1"], ["RightHand_0", "bowl_1"]],
        [{(0, 1): ["left of"], (1, 0): ["right of"]}, {}],
        boxes=boxes,
    )
    past = boxes.copy()
    past[2, :2] -= 40.0
    return rec.__class__(**{**rec.__dict__, "past_boxes": past})


CONTEXT = {
    "table": np.array([-500.0, 500.0, -830.0, -800.0, -1600.0, -1000.0]),
    "head": np.array([-75.0, 75.0, -350.0, -130.0, -1880.0, -1690.0]),
}


def test_context_nodes_hand_checked():
    rec = _hand_checked_recording()
    graphs = SceneGraphs([rec], context=["head", "table"], context_boxes=lambda r: CONTEXT)
    assert graphs.context == ("table", "head") and graphs.num_classes == len(NODE_CLASSES) == 18
    g = graphs.batch([1], window=2)
    # per frame: the instances, then the table (class 16), then the head (class 17)
    assert g.node_class.tolist() == [15, 0, TABLE, HEAD, 15, 0, TABLE, HEAD]
    assert NODE_CLASSES[TABLE] == "table" and NODE_CLASSES[HEAD] == "head"
    edges = {(int(s), int(r)): int(b) for s, r, b in zip(g.senders, g.receivers, g.edge_bits)}
    stable = B["stable"]
    expect_frame0 = {
        (0, 1): B["left of"],  # from the file, unchanged
        (1, 0): B["right of"],
        (0, 2): B["above"] | stable,  # hand over the table, apart now and 333 ms ago, distance unchanged
        (2, 0): B["below"] | stable,
        (0, 3): B["left of"] | B["below"] | B["in front of"] | stable,  # hand vs head
        (3, 0): B["right of"] | B["above"] | B["behind of"] | stable,
        (2, 3): B["below"] | B["in front of"] | stable,  # table vs head
        (3, 2): B["above"] | B["behind of"] | stable,
        # the bowl floats 10 mm over the table; it overlaps the head in x (neither left nor right of it)
        (1, 2): B["above"] | stable,
        (2, 1): B["below"] | stable,
        (1, 3): B["below"] | B["in front of"] | stable,
        (3, 1): B["above"] | B["behind of"] | stable,
    }
    # frame 1 (nodes 4..7): the hand touches the table and moved (the table did not): fixed moving together; it
    # lies within the table in x and z with its bottom on the top: *inside*, never written in kit mode, whose
    # converse *surround* the table keeps (quirk 3). The bowl has no box: no relation at all.
    expect_frame1 = {
        (4, 6): B["contact"] | B["fixed moving together"],
        (6, 4): B["contact"] | B["surround"] | B["fixed moving together"],
        # the hand moved 40 mm in x, which changes its distance to the head by 9 mm < ζ: stable
        (4, 7): B["left of"] | B["below"] | B["in front of"] | stable,
        (7, 4): B["right of"] | B["above"] | B["behind of"] | stable,
        (6, 7): B["below"] | B["in front of"] | stable,
        (7, 6): B["above"] | B["behind of"] | stable,
    }
    temporal = {(4, 0): T, (5, 1): T, (6, 2): T, (7, 3): T}
    assert edges == {**expect_frame0, **expect_frame1, **temporal}


def test_context_relations_equal_the_engine_on_whole_extended_frames(recordings):
    for rec in recordings:
        aug = with_context_objects(rec, CONTEXT)
        assert aug.instance_names[-2:] == ("table", "head") and len(aug.class_ids) == len(rec.class_ids) + 2 * (
            rec.num_frames
        )
        for t in range(rec.num_frames):
            n = int(rec.counts[t])
            sl = aug.frame_slice(t)
            full = compute_relation_bits(aug.boxes[sl], aug.past_boxes[sl], mode="kit")
            got = aug.frame_relations(t)
            assert np.array_equal(got[:n, :n], rec.frame_relations(t))  # the recording's own pairs: kept
            assert np.array_equal(got[n:], full[n:]) and np.array_equal(got[:, n:], full[:, n:])
            assert aug.class_ids[sl].tolist()[n:] == [TABLE, HEAD]


def test_mirroring_is_the_existing_rule_on_the_new_nodes(recordings):
    graphs = SceneGraphs(recordings, context=("table", "head"), context_boxes=lambda r: CONTEXT)
    frames = np.arange(graphs.num_frames)
    plain = graphs.batch(frames, window=3)
    mirrored = graphs.batch(frames, window=3, mirror=True)
    assert np.array_equal(mirrored.node_class, mirror_classes(plain.node_class))
    assert np.array_equal(mirrored.edge_bits, mirror_bits(plain.edge_bits))
    for name in ("senders", "receivers", "node_offsets", "edge_offsets", "node_instance"):
        assert np.array_equal(getattr(mirrored, name), getattr(plain, name))
    # boxes are mirrored (x negated), the context nodes' too; v1's rule leaves them where they are
    np.testing.assert_array_equal(mirrored.node_centroid, plain.node_centroid * [-1, 1, 1])
    context = plain.node_class >= TABLE
    legacy = graphs.batch(frames, window=3, mirror=True, mirroring="lateral-bits")
    assert np.array_equal(legacy.node_centroid, plain.node_centroid, equal_nan=True)
    assert np.array_equal(mirrored.node_class[context], plain.node_class[context])  # table and head stay
    assert mirror_classes(np.array([14, 15, 16, 17], dtype=np.int8)).tolist() == [15, 14, 16, 17]
    feats = mirrored.node_features()
    assert feats.shape == (len(plain.node_class), 18) and np.array_equal(feats.argmax(1), mirrored.node_class)
    rec = _hand_checked_recording()
    g = SceneGraphs([rec], context=("head",), context_boxes=lambda r: CONTEXT).batch([0], window=1, mirror=True)
    edges = {(int(s), int(r)): int(b) for s, r, b in zip(g.senders, g.receivers, g.edge_bits)}
    assert g.node_class.tolist() == [14, 0, HEAD]  # the right hand is seen as the left one
    assert edges[(0, 2)] == B["right of"] | B["below"] | B["in front of"] | B["stable"]  # left of -> right of
    # by hand: the context node's box is mirrored like the instances' (x0, x1 -> -x1, -x0), off-centre to show it
    off = {"head": CONTEXT["head"] + [30.0, 30.0, 0.0, 0.0, 0.0, 0.0]}
    g = SceneGraphs([rec], context=("head",), context_boxes=lambda r: off).batch([0], window=1, mirror=True, boxes=True)
    assert g.node_box.tolist() == [
        [110.0, 200.0, -780.0, -690.0, -1300.0, -1210.0],  # the hand
        [-165.0, -0.0, -790.0, -715.0, -1380.0, -1215.0],  # the bowl
        [-105.0, 45.0, -350.0, -130.0, -1880.0, -1690.0],  # the head (-45..105 before)
    ]


def test_table_only_uses_the_extended_vocabulary_and_centroids():
    rec = _hand_checked_recording()
    g = SceneGraphs([rec], context="table", context_boxes=lambda r: CONTEXT).batch([0], window=1, features="centroids")
    assert g.node_class.tolist() == [15, 0, TABLE]
    feats = g.node_features()
    assert feats.shape == (3, 21) and feats[2, TABLE] == 1 and feats[:, HEAD].sum() == 0
    assert np.allclose(feats[2, 18:], [0.0, -0.815, -1.3])  # the table's centroid in metres
    assert set(g.edge_bits.tolist()) <= {T}  # centroids mode: no spatial relations, for context nodes too


def test_bad_context_arguments():
    rec = _hand_checked_recording()
    with pytest.raises(ValueError, match="unknown context node 'floor'"):
        check_context(["floor"])
    with pytest.raises(ValueError, match="repeated"):
        check_context(["table", "table"])
    with pytest.raises(ValueError, match="need context_boxes"):
        SceneGraphs([rec], context=["table"])
    with pytest.raises(ValueError, match="no 'head' box"):
        SceneGraphs([rec], context=["head"], context_boxes=lambda r: {"table": CONTEXT["table"]})
    with pytest.raises(ValueError, match="shape"):
        with_context_objects(rec, {"table": np.zeros(4)}, ["table"])


# -- where the boxes come from --------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def rendered():
    from bimanual_bench.sim.render import CLEAN, Renderer, sim_scene

    scene = sim_scene(SIM_KEY, seed=SIM_SEED)
    renderer = Renderer(scene)
    return scene, renderer, renderer.render(0), Renderer(scene, CLEAN).render(0)


def test_sim_boxes_are_the_simulated_table_and_rendered_head(rendered):
    from bimanual_bench.sim.static_boxes import context_boxes, recording_body
    from bimanual_bench.sim.world import TABLE_CENTRE_Z, TABLE_HALF_X, TABLE_HALF_Z

    scene, renderer, _, _ = rendered
    body = recording_body(SIM_KEY, seed=SIM_SEED)
    assert np.array_equal(body.torso, scene.body.torso) and body.table_x == scene.body.table_x
    assert body.table_y == scene.body.table_y
    boxes = context_boxes(SIM_KEY, seed=SIM_SEED)
    assert np.array_equal(boxes["head"], renderer.head)
    bx, ty = body.table_x, body.table_y
    world_table = [bx - TABLE_HALF_X, bx + TABLE_HALF_X, ty - 30, ty, TABLE_CENTRE_Z - TABLE_HALF_Z]
    assert np.allclose(boxes["table"], [*world_table, TABLE_CENTRE_Z + TABLE_HALF_Z])
    drawn = renderer.table  # the drawn slab: the world's table, or the part of it the renderer keeps
    assert np.all(drawn[0::2] >= boxes["table"][0::2] - 1e-9) and np.all(drawn[1::2] <= boxes["table"][1::2] + 1e-9)


def _face_pose(camera, head, *, confidence=0.8) -> PoseFrame:
    """A body_pose frame whose face keypoints are the head's, projected; plus a second, less confident person."""
    centre = (head[0::2] + head[1::2]) / 2
    points = np.full((2, len(BODY_25_JOINTS), 3), np.nan)
    present = np.zeros((2, len(BODY_25_JOINTS)), dtype=bool)
    for name, (dx, dy) in FACE_KEYPOINTS.items():
        j = BODY_25_JOINTS.index(name)
        u, v = camera.project(np.array([centre[0] + dx, centre[1] + dy, head[5]]))
        points[0, j] = [u, v, confidence]
        points[1, j] = [u + 200.0, v, 0.05]  # a stray detection beside the subject
        present[:, j] = True
    return PoseFrame(BODY_25_JOINTS, points, np.zeros((2, 25, 3), np.uint8), ((None,) * 25,) * 2, present)


def test_head_estimated_from_a_rendered_frame(rendered):
    _, renderer, frame, _ = rendered
    head = renderer.head
    est = head_box_from_pose(_face_pose(renderer.camera, head), frame.depth, renderer.camera)
    assert np.abs(est - head).max() < 15.0  # noisy sensor depth, drop-outs: within 15 mm
    assert np.allclose(est[1::2] - est[0::2], HEAD_SIZE_MM)
    none = _face_pose(renderer.camera, head, confidence=0.0)
    none.points[1, :, 2] = 0.0
    assert np.isnan(head_box_from_pose(none, frame.depth, renderer.camera)).all()
    assert np.isnan(head_box_from_pose(none, np.zeros_like(frame.depth), renderer.camera)).all()


def test_real_data_boxes_from_a_kit_folder(rendered, tmp_path):
    from bimanual_bench.kit.detections import write_body_pose_frame
    from bimanual_bench.kit.metadata import default_metadata, write_cam_norm, write_metadata
    from bimanual_bench.kit.paths import cam_norm_path, depth_frame_path, metadata_path
    from bimanual_bench.perception.camera import write_depth_png

    scene, renderer, frame, _ = rendered
    write_metadata(metadata_path(tmp_path, SIM_KEY, "depth"), default_metadata(1, 30))
    write_depth_png(depth_frame_path(tmp_path, SIM_KEY, 0), frame.depth)
    write_body_pose_frame(tmp_path, SIM_KEY, 0, _face_pose(renderer.camera, renderer.head))
    cam = {"key_indices": [90 * s for s in range(1, 7)], "map": {str(90 * s): scene.cam_entry for s in range(1, 7)}}
    write_cam_norm(cam_norm_path(tmp_path), cam)
    boxes = kit_context_boxes(tmp_path, SIM_KEY, ("table", "head"))
    e = scene.cam_entry
    assert np.array_equal(boxes["table"], table_from_cam_norm(e))
    centre = [e["offset_rl"], e["offset_rl"], e["offset_h"], e["offset_h"], e["offset_d"], e["offset_d"]]
    assert np.allclose(boxes["table"] - centre, [-350, 350, -20, 20, -350, 350])
    assert np.abs(boxes["head"] - renderer.head).max() < 15.0
    real = Dataset("bimacs-v1", (), "0" * 64)
    assert context_provider(real, ["table"], root=tmp_path)  # reads the cam-norm file once
    with pytest.raises(ContextError, match="pass root"):
        context_provider(real, ["table"])
    with pytest.raises(ContextError, match="no context boxes are known"):
        context_provider(Dataset("tiny-test", (), "0" * 64), ["head"])


def test_dataset_context_graphs_are_lazy_and_change_no_recording_or_hash():
    tiny = tiny_dataset(subjects=(1, 2), takes=(0,))
    arrays, header = cache.pack(tiny.recordings)
    digest = cache.content_hash(arrays, header)
    ds = Dataset("bimacs-sim-mini-v1", tiny.recordings, digest)  # sim keys: the simulator knows their boxes
    plain = ds.scene_graphs
    assert ds.context_scene_graphs(()) is plain
    graphs = ds.context_scene_graphs(("head", "table"))
    assert graphs is ds.context_scene_graphs(["table", "head"])  # kept per context
    assert graphs.num_frames == plain.num_frames and np.array_equal(graphs.labels, plain.labels)
    assert cache.content_hash(*cache.pack(ds.recordings)) == digest
    # the graphs' own instances are those of the plain graphs, each frame followed by the table and the head
    from bimanual_bench.sim.static_boxes import context_boxes

    rec = ds.recordings[0]
    boxes = context_boxes(rec.key, seed=SIM_SEED)
    first = graphs.batch([0], window=1)
    assert first.node_class.tolist()[-2:] == [TABLE, HEAD]
    assert np.allclose(graphs.boxes[first.node_source[-2:]], [boxes["table"], boxes["head"]])
