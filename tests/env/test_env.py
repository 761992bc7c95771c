"""The Gymnasium environment and its wrappers on a tiny hand-made dataset."""

from __future__ import annotations

import dataclasses

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import bimanual_bench  # noqa: F401  (registers the ids)
from bimanual_bench import vocab
from bimanual_bench.env import BimanualActionsEnv, mirror_observation
from bimanual_bench.graphs import GraphInstance, scene_graph
from bimanual_bench.splits import SplitError
from bimanual_bench.wrappers import Mirror, TemporalWindow


def _env(tiny, **kw):
    return BimanualActionsEnv(tiny, **kw)


@pytest.mark.parametrize("split", ["train", "validation", "test"])
@pytest.mark.parametrize("wrap", ["none", "window", "mirror", "both", "boxes"])
@pytest.mark.filterwarnings("ignore:.*Box action space (minimum|maximum) value is:UserWarning")
@pytest.mark.filterwarnings("ignore:.*is different from the unwrapped version:UserWarning")
def test_check_env(tiny, split, wrap):
    window = 10 if wrap in ("window", "both") else 1
    env = _env(tiny, fold=2, split=split, include_boxes=wrap == "boxes", window=window)
    if wrap in ("mirror", "both"):
        env = Mirror(env)
    check_env(env, skip_render_check=True)


def test_episode_walks_every_frame_and_observations_match_scene_graphs(tiny):
    env = _env(tiny, fold=1, split="train", window=3)
    obs, info = env.reset(options={"recording": "subject_2/task_8_w_hammering/take_0"})
    rec = tiny["subject_2/task_8_w_hammering/take_0"]
    frames, rewards = [info["frame"]], []
    terminated = False
    while not terminated:
        expected = scene_graph(rec, frames[-1], window=3)
        assert np.array_equal(obs.nodes, expected.node_features())
        assert np.array_equal(obs.edges, expected.edge_features())
        assert np.array_equal(obs.edge_links[:, 0], expected.senders)
        assert np.array_equal(obs.edge_links[:, 1], expected.receivers)
        scores = np.zeros((2, 14), np.float32)
        scores[0, 3] = scores[1, 5] = 1.0
        obs, reward, terminated, truncated, info = env.step(scores)
        assert not truncated
        labels = rec.labels[:, info["scored_frame"]]
        assert info["labels"].tolist() == labels.tolist()
        assert reward == float((labels[0] == 3) + (labels[1] == 5))
        rewards.append(reward)
        if not terminated:
            frames.append(info["frame"])
    assert frames == list(range(rec.num_frames))
    with pytest.raises(RuntimeError, match="episode has ended"):
        env.step(np.zeros((2, 14), np.float32))


TEST_INFO_KEYS = {"recording", "frame", "fps", "instance_ids"}
"""All that ``info`` of a test-split episode may hold (``scored_frame`` too after a step)."""


def _relabelled(dataset, seed):
    from bimanual_bench.data import Dataset

    rng = np.random.default_rng(seed)
    recs = [
        dataclasses.replace(
            r, labels=rng.integers(-1, 14, size=r.labels.shape).astype(r.labels.dtype), label_keyframes=None
        )
        for r in dataset.recordings
    ]
    return Dataset(dataset.id, tuple(recs), dataset.content_hash)


def _same(a, b) -> bool:
    if isinstance(a, dict):
        return isinstance(b, dict) and a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, (list, tuple)):
        return type(a) is type(b) and len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return np.array_equal(a, b)
    return type(a) is type(b) and a == b


def test_test_split_info_holds_only_the_allowed_keys_and_nothing_from_the_labels(tiny):
    """Two datasets that differ only in their labels give identical test episodes: observations, rewards, info."""
    other = _relabelled(tiny, seed=1)
    assert not all(np.array_equal(a.labels, b.labels) for a, b in zip(tiny, other))
    rng = np.random.default_rng(0)
    for fold in (1, 4):
        envs = [_env(d, fold=fold, split="test") for d in (tiny, other)]
        for _ in range(len(envs[0].keys)):
            (obs_a, info_a), (obs_b, info_b) = (env.reset() for env in envs)
            assert set(info_a) == TEST_INFO_KEYS and _same(info_a, info_b)
            assert _same(obs_a, obs_b)
            terminated = False
            while not terminated:
                action = rng.normal(size=(2, 14)).astype(np.float32)
                step_a, step_b = (env.step(action) for env in envs)
                obs_a, reward, terminated, truncated, info_a = step_a
                assert set(info_a) == TEST_INFO_KEYS | {"scored_frame"}
                assert reward == 0.0 and not truncated
                assert _same(step_a, step_b), f"{info_a['recording']} frame {info_a['scored_frame']}"


def test_test_split_never_reveals_labels(tiny):
    env = _env(tiny, fold=3, split="test")
    _, info = env.reset()
    assert info["recording"].startswith("subject_3/")
    assert "labels" not in info
    terminated = False
    while not terminated:
        _, reward, terminated, _, info = env.step(np.tile(np.eye(14, dtype=np.float32)[0], (2, 1)))
        assert reward == 0.0 and "labels" not in info


def test_recordings_in_fixed_order_and_info(tiny):
    env = _env(tiny, fold=1, split="validation")
    seen = [env.reset()[1]["recording"] for _ in range(len(env.keys) + 1)]
    assert seen[:-1] == list(env.keys) and seen[-1] == env.keys[0]
    assert all(k.endswith("take_7") and not k.startswith("subject_1/") for k in env.keys)
    _, info = env.reset(options={"recording": env.keys[1]})
    rec = tiny[env.keys[1]]
    assert info["fps"] == rec.fps and info["frame"] == 0
    assert info["instance_ids"] == [rec.instance_names[i] for i in rec.instance_ids[rec.frame_slice(0)]]


def test_mirror_wrapper_swaps_hands_and_sides(tiny):
    plain = _env(tiny, fold=1, split="train")
    mirrored = Mirror(_env(tiny, fold=1, split="train"))
    key = plain.keys[0]
    a, _ = plain.reset(options={"recording": key})
    b, _ = mirrored.reset(options={"recording": key})
    assert np.array_equal(a.nodes[:, vocab.LEFT_HAND], b.nodes[:, vocab.RIGHT_HAND])
    left, right = vocab.RELATION_ID["left of"], vocab.RELATION_ID["right of"]
    assert np.array_equal(a.edges[:, left], b.edges[:, right])
    assert np.array_equal(a.edges[:, 0], b.edges[:, 0]) and np.array_equal(a.edge_links, b.edge_links)
    # and back, on every frame of every training recording: right hand -> left hand, right of -> left of (a mirror
    # that swaps one way only fails here)
    seen = np.zeros(4, bool)  # left hand, right hand, left of, right of
    for key in plain.keys:
        a, _ = plain.reset(options={"recording": key})
        b, _ = mirrored.reset(options={"recording": key})
        terminated = False
        while True:
            assert np.array_equal(a.nodes[:, vocab.LEFT_HAND], b.nodes[:, vocab.RIGHT_HAND])
            assert np.array_equal(a.nodes[:, vocab.RIGHT_HAND], b.nodes[:, vocab.LEFT_HAND])
            assert np.array_equal(a.edges[:, left], b.edges[:, right])
            assert np.array_equal(a.edges[:, right], b.edges[:, left])
            back = mirror_observation(b)
            assert np.array_equal(back.nodes, a.nodes) and np.array_equal(back.edges, a.edges)
            seen |= [a.nodes[:, c].any() for c in (vocab.LEFT_HAND, vocab.RIGHT_HAND)] + [
                a.edges[:, r].any() for r in (left, right)
            ]
            if terminated:
                break
            a, _, terminated, _, _ = plain.step(np.zeros((2, 14), np.float32))
            b, *_ = mirrored.step(np.zeros((2, 14), np.float32))
    assert seen.all(), "no frame shows both hands and both side relations: the test would be vacuous"


def test_mirror_table_is_an_involution_on_every_column():
    """Mirroring permutes feature columns: exactly the two hands and left of/right of swap, each pair both ways."""
    from gymnasium import spaces

    from bimanual_bench.graphs import mirror_bits, mirror_classes

    width = len(vocab.OBJECTS)
    obs = spaces.GraphInstance(
        np.eye(width, dtype=np.float32),  # node c: class c
        np.eye(vocab.NUM_EDGE_FEATURES, dtype=np.float32),  # edge r: feature r only
        np.zeros((vocab.NUM_EDGE_FEATURES, 2), dtype=np.int64),
    )
    left, right = vocab.RELATION_ID["left of"], vocab.RELATION_ID["right of"]
    class_swap = {vocab.LEFT_HAND: vocab.RIGHT_HAND, vocab.RIGHT_HAND: vocab.LEFT_HAND}
    edge_swap = {left: right, right: left}
    mirrored = mirror_observation(obs)
    assert mirrored.nodes.argmax(1).tolist() == [class_swap.get(c, c) for c in range(width)]
    assert mirrored.edges.argmax(1).tolist() == [edge_swap.get(r, r) for r in range(vocab.NUM_EDGE_FEATURES)]
    assert (mirrored.nodes.sum(1) == 1).all() and (mirrored.edges.sum(1) == 1).all()
    twice = mirror_observation(mirrored)
    assert np.array_equal(twice.nodes, obs.nodes) and np.array_equal(twice.edges, obs.edges)
    # the graphs' own mirror (the baselines' training batches) follows the same table
    classes = np.arange(width, dtype=np.int8)
    assert mirror_classes(classes).tolist() == [class_swap.get(c, c) for c in range(width)]
    assert np.array_equal(mirror_classes(mirror_classes(classes)), classes)
    bits = (np.uint16(1) << np.arange(vocab.NUM_EDGE_FEATURES, dtype=np.uint16)).astype(np.uint16)
    expected = [1 << edge_swap.get(r, r) for r in range(vocab.NUM_EDGE_FEATURES)]
    assert mirror_bits(bits).tolist() == expected
    assert np.array_equal(mirror_bits(mirror_bits(bits)), bits)


def test_boxes_in_node_features(tiny):
    env = _env(tiny, fold=1, split="train", include_boxes=True)
    obs, _ = env.reset()
    rec = tiny[env.keys[0]]
    assert obs.nodes.shape[1] == 16 + 7
    assert np.allclose(obs.nodes[:, 16:22], rec.boxes[rec.frame_slice(0)] / 1000.0)
    assert (obs.nodes[:, 22] == 1).all()


def test_bad_use_is_rejected(tiny):
    env = _env(tiny, fold=1, split="test")
    env.reset()
    with pytest.raises(ValueError, match=r"frame 0: the action must be finite scores of shape \(2, 14\)"):
        env.step(np.zeros(14))
    with pytest.raises(ValueError, match="finite"):
        env.step(np.full((2, 14), np.nan))
    with pytest.raises(SplitError, match="not in fold 1's test split"):
        env.reset(options={"recording": "subject_2/task_1_k_cooking/take_0"})
    with pytest.raises(SplitError, match="unknown split"):
        _env(tiny, split="dev")
    with pytest.raises(ValueError, match="already has a temporal window"):
        TemporalWindow(TemporalWindow(_env(tiny), frames=10), frames=5)


def test_reset_options_are_checked(tiny):
    env = _env(tiny, fold=1, split="train")
    with pytest.raises(ValueError, match=r"unknown reset option\(s\) \['fold'\]; accepted: \['recording'\]"):
        env.reset(options={"fold": 2})
    with pytest.raises(ValueError, match=r"\['recordings', 'split'\]; accepted: \['recording'\]"):
        env.reset(options={"recording": env.keys[0], "recordings": [], "split": "test"})
    for bad in (["recording"], "recording", 3):
        with pytest.raises(TypeError, match=f"must be a dict such as .* or None, got {type(bad).__name__}"):
            env.reset(options=bad)
    # what is accepted still works: none, empty, or the recording key (also a read-only mapping)
    from types import MappingProxyType

    assert env.reset(options={})[1]["recording"] in env.keys
    assert env.reset(options=None)[1]["recording"] in env.keys
    assert env.reset(options=MappingProxyType({"recording": env.keys[2]}))[1]["recording"] == env.keys[2]


@pytest.mark.parametrize("fold", [np.int64(2), np.int32(2), np.uint8(2)])
def test_numpy_integer_folds_are_accepted(tiny, fold):
    env = _env(tiny, fold=fold, split="test")
    assert env.fold == 2 and type(env.fold) is int
    assert env.keys == _env(tiny, fold=2, split="test").keys
    made = gym.make("BimanualBench/BimacsSimMini-v1", dataset=tiny, fold=fold, split="validation")
    assert made.unwrapped.fold == 2 and made.unwrapped.keys == tiny.fold(2).validation
    assert tiny.fold(fold).test == tiny.fold(2).test
    for bad in (np.int64(7), np.float64(2.0), True, np.bool_(True), "2"):
        with pytest.raises(SplitError, match="unknown fold"):
            _env(tiny, fold=bad)


def test_registered_ids():
    for env_id in ("BimanualBench/BimacsSim-v1", "BimanualBench/BimacsSimMini-v1", "BimanualBench/Bimacs-v1"):
        assert env_id in gym.registry


def test_context_nodes_in_observations(tiny):
    """``context=`` gives the context graphs of :func:`scene_graph` (18-class one-hot, context nodes after each
    frame's instances, named in ``info``); the default is the paper's 16-wide graphs."""
    from bimanual_bench.context_boxes import ContextError, context_provider
    from bimanual_bench.data import Dataset
    from bimanual_bench.graphs import CONTEXT_CLASS

    sim = Dataset("bimacs-sim-mini-v1", tiny.recordings, tiny.content_hash)  # sim keys: known boxes
    key = sim.fold(1).test[0]
    rec = sim[key]
    boxes = context_provider(sim, ("table", "head"))
    env = _env(sim, fold=1, split="test", context=["table", "head"], window=4)
    assert env.observation_space.node_space.shape == (18,)
    obs, info = env.reset(options={"recording": key})
    for t in range(min(rec.num_frames, 6)):
        expected = scene_graph(rec, t, window=4, context=("table", "head"), context_boxes=boxes)
        assert np.array_equal(obs.nodes, expected.node_features())
        assert np.array_equal(obs.edges, expected.edge_features())
        assert np.array_equal(obs.edge_links, np.stack([expected.senders, expected.receivers], 1))
        assert info["instance_ids"][-2:] == ["table", "head"]
        assert obs.nodes[-2:].argmax(1).tolist() == [CONTEXT_CLASS["table"], CONTEXT_CLASS["head"]]
        obs, _, _, _, info = env.step(np.zeros((2, 14), np.float32))
    assert _env(sim, fold=1).observation_space.node_space.shape == (16,)
    with pytest.raises(ValueError, match="unknown context node 'floor'"):
        _env(sim, context=["floor"])
    with pytest.raises(ContextError, match="no context boxes are known"):
        _env(tiny, context=["table"])


# --- the temporal window: an environment argument ------------------------------------------------------------------


def _walk(env, key):
    """Every observation of ``key``'s episode (the last step's repeats the last frame)."""
    obs, _ = env.reset(options={"recording": key})
    out, terminated = [obs], False
    while not terminated:
        obs, _, terminated, _, _ = env.step(np.zeros((2, 14), np.float32))
        out.append(obs)
    return out


def _same_graphs(a, b):
    return all(
        np.array_equal(x.nodes, y.nodes)
        and np.array_equal(x.edges, y.edges)
        and np.array_equal(x.edge_links, y.edge_links)
        for x, y in zip(a, b, strict=True)
    )


@pytest.mark.filterwarnings("ignore:.*Box action space (minimum|maximum) value is:UserWarning")
def test_window_is_a_make_argument_of_the_registered_ids(tiny):
    """``gym.make(id, window=k)``: the observations are the k-frame windows of :func:`scene_graph`, the spec records
    the window (``spec.make()`` remakes it), and the window is fixed for the environment's life."""
    key = tiny.fold(1).train[0]
    rec = tiny[key]
    for env_id in ("BimanualBench/BimacsSim-v1", "BimanualBench/BimacsSimMini-v1"):
        env = gym.make(env_id, dataset=tiny, fold=1, split="train", window=4)
        assert env.unwrapped.window == 4 and env.spec.kwargs["window"] == 4
        seen = _walk(env, key)
        assert len(seen) == rec.num_frames + 1  # the last step's observation repeats the last frame
        for t, obs in enumerate(seen[: rec.num_frames]):
            g = scene_graph(rec, t, window=4)
            assert np.array_equal(obs.nodes, g.node_features()) and np.array_equal(obs.edges, g.edge_features())
            assert np.array_equal(obs.edge_links, np.stack([g.senders, g.receivers], 1))
        remade = env.spec.make()
        assert remade.unwrapped.window == 4 and _same_graphs(_walk(remade, key), seen)
        with pytest.raises(AttributeError):
            env.unwrapped.window = 2  # built into the episode's precomputed batch: not settable afterwards
    assert gym.make("BimanualBench/BimacsSimMini-v1", dataset=tiny).unwrapped.window == 1  # default: one frame


def test_window_argument_is_checked(tiny):
    with pytest.raises(ValueError, match="window must be at least 1 frame, got 0"):
        _env(tiny, window=0)
    with pytest.raises(TypeError, match="window must be a whole number of frames, got 2.5"):
        _env(tiny, window=2.5)
    assert _env(tiny, window=np.int64(3)).window == 3


@pytest.mark.filterwarnings("ignore:.*is different from the unwrapped version:UserWarning")
def test_temporal_window_is_an_alias_of_the_argument(tiny):
    """``TemporalWindow(env, frames)`` remakes ``env`` through ``window=``: a bare environment from its settings, a
    ``gym.make`` stack (wrappers included) from its spec; the same observations as ``window=`` directly."""
    key = tiny.fold(1).train[1]
    direct = _walk(_env(tiny, fold=1, split="train", window=5), key)
    bare = _env(tiny, fold=1, split="train")
    aliased = TemporalWindow(bare, frames=5)
    assert aliased is not bare and bare.window == 1 and aliased.window == 5  # env itself is unchanged
    assert _same_graphs(_walk(aliased, key), direct)
    assert TemporalWindow(aliased, frames=5) is aliased  # already this window: nothing to remake
    stack = TemporalWindow(Mirror(gym.make("BimanualBench/BimacsSimMini-v1", dataset=tiny, fold=1, split="train")), 5)
    assert isinstance(stack, Mirror) and stack.unwrapped.window == 5
    assert _same_graphs(_walk(stack, key), [Mirror(_env(tiny)).observation(o) for o in direct])
    with pytest.raises(TypeError, match="has no spec"):
        TemporalWindow(Mirror(_env(tiny)), frames=5)
    with pytest.raises(TypeError, match="remakes a BimanualActionsEnv"):
        TemporalWindow(gym.make("CartPole-v1"), frames=5)
    with pytest.raises(ValueError, match="at least 1 frame"):
        TemporalWindow(_env(tiny), frames=0)


def test_an_observations_boxes_are_mirrored_and_a_row_without_a_box_stays_zero():
    """Hand-computed: 16 class columns, then the box (x0, x1, y0, y1, z0, z1) and its valid flag."""
    nodes = np.zeros((3, 16 + 7), np.float32)
    nodes[0, 3] = nodes[1, 14] = nodes[2, 7] = 1.0  # an object, the right hand, an object without a box
    nodes[0, 16:] = [0.1, 0.4, 1.0, 2.0, 3.0, 4.0, 1.0]
    nodes[1, 16:] = [-0.5, 0.25, 0.0, 1.0, 0.0, 1.0, 1.0]
    obs = GraphInstance(nodes, np.zeros((0, vocab.NUM_EDGE_FEATURES), np.float32), np.zeros((0, 2), np.int64))
    mirrored = mirror_observation(obs)
    expected = nodes.copy()
    expected[0, 16:] = [-0.4, -0.1, 1.0, 2.0, 3.0, 4.0, 1.0]
    expected[1, 14], expected[1, 15] = 0.0, 1.0  # the right hand is the left hand's
    expected[1, 16:] = [-0.25, 0.5, 0.0, 1.0, 0.0, 1.0, 1.0]
    assert np.array_equal(mirrored.nodes, expected)
    assert np.array_equal(mirror_observation(obs, mirroring="lateral-bits").nodes[:, 16:], nodes[:, 16:])
    with pytest.raises(ValueError, match="observation nodes: 22 columns"):
        mirror_observation(GraphInstance(nodes[:, :-1], obs.edges, obs.edge_links))
    with pytest.raises(ValueError, match="observation nodes: -1 columns"):  # not a matrix
        mirror_observation(GraphInstance(nodes[0], obs.edges, obs.edge_links))


def test_the_reward_counts_a_correct_idle_on_either_hand(tiny):
    # idle is action 0: a hand whose label is 0 and whose best score is 0 counts, one without a label (-1) never
    env = _env(tiny, fold=1, split="train")
    rights, lefts = set(), set()
    for key in tiny.fold(1).train:
        _, info = env.reset(options={"recording": key})
        rec, terminated = tiny[key], False
        while not terminated:
            right, left = rec.labels[:, info["frame"]].tolist()
            scores = np.zeros((2, 14), np.float32)
            scores[0, max(right, 0)] = scores[1, max(left, 0)] = 1.0
            _, reward, terminated, _, info = env.step(scores)
            assert reward == float((right >= 0) + (left >= 0))
            rights.add(right)
            lefts.add(left)
    assert {0, -1} <= rights and {0, -1} <= lefts
