"""``load_dataset``: the simulated and real datasets, the cache (written once, hit, rebuilt when damaged), the fixed
folds on a loaded dataset, and ``check_env`` on every registered id."""

from __future__ import annotations

import dataclasses
import json
import os
import shutil

import gymnasium as gym
import numpy as np
import pytest
from builders import Spy, tiny_dataset, unpin_sim_datasets
from gymnasium.utils.env_checker import check_env

import bimanual_bench
from bimanual_bench import cache, kit, registry, sim
from bimanual_bench.data import Dataset, DatasetError, load_dataset
from bimanual_bench.errors import KitFormatError
from bimanual_bench.recording import parse_key
from bimanual_bench.splits import FOLDS, SPLITS, VALIDATION_TAKE
from bimanual_bench.wrappers import Mirror, TemporalWindow

pytestmark = [
    pytest.mark.filterwarnings("ignore:.*Box action space (minimum|maximum) value is:UserWarning"),
    pytest.mark.filterwarnings("ignore:.*is different from the unwrapped version:UserWarning"),
]


MINI = "bimacs-sim-mini-v1"
KIT_KEYS = (
    "subject_1/task_1_k_cooking/take_0",
    "subject_1/task_1_k_cooking/take_7",
    "subject_2/task_1_k_cooking/take_0",
    "subject_2/task_1_k_cooking/take_1",
    "subject_2/task_1_k_cooking/take_7",
    "subject_2/task_3_k_pouring/take_0",
)


@pytest.fixture(scope="module")
def module_cache(tmp_path_factory):
    """A cache folder of this module's own, empty at its start (the session's may already hold the mini dataset)."""
    with pytest.MonkeyPatch.context() as mp:
        folder = tmp_path_factory.mktemp("data-cache")
        mp.setenv(cache.CACHE_ENV, str(folder))
        yield folder


@pytest.fixture(scope="module")
def mini(module_cache):
    """The mini dataset loaded twice: generated and cached by the first load, read from the cache by the second."""
    with pytest.MonkeyPatch.context() as mp:
        spy = Spy(sim.generate_dataset)
        mp.setattr(sim, "generate_dataset", spy)
        first = load_dataset(MINI, progress=False)
        assert spy.calls == 1
        written = (module_cache / f"{MINI}.npz").stat().st_mtime_ns
        second = load_dataset(MINI, progress=False)
        assert spy.calls == 1, "the second load generated the dataset again instead of reading the cache"
        assert (module_cache / f"{MINI}.npz").stat().st_mtime_ns == written
    return first, second


def head(rec, n):
    """The first ``n`` frames of a recording, as the KIT reader would give them back (instances renumbered)."""
    m, p = int(rec.frame_offsets[n]), int(rec.pair_offsets[n])
    used = list(dict.fromkeys(rec.instance_ids[:m].tolist()))
    remap = np.zeros(len(rec.instance_names), dtype=np.int32)
    remap[used] = np.arange(len(used), dtype=np.int32)
    labels = rec.labels[:, :n].copy()
    labels[:, -1] = labels[:, -2]  # the key-frame format cannot end on a one-frame segment
    return dataclasses.replace(
        rec,
        frame_offsets=rec.frame_offsets[: n + 1],
        instance_ids=remap[rec.instance_ids[:m]],
        instance_names=tuple(rec.instance_names[i] for i in used),
        **{a: getattr(rec, a)[:m] for a in ("class_ids", "boxes", "past_boxes", "certainties", "detector_class")},
        colours=rec.colours[:m],
        relations=rec.relations[:p],
        labels=labels,
        label_keyframes=None,
        metadata={**rec.metadata, "frameCount": n},
    )


@pytest.fixture(scope="module")
def kit_recordings(mini):
    """The first 40 frames of six mini recordings (two of subject 1: fold 1's test split)."""
    return {k: head(mini[0][k], 40) for k in KIT_KEYS}


@pytest.fixture(scope="module")
def kit_root(kit_recordings, tmp_path_factory):
    """:data:`kit_recordings` written as a KIT tree with the simulator's KIT writer."""
    root = tmp_path_factory.mktemp("kit")
    assert sim.write_kit_tree(root, kit_recordings.values()) == len(KIT_KEYS)
    return root


# --- the simulated datasets ------------------------------------------------------------------------------------------


def test_mini_dataset_loads_and_the_cache_is_hit(mini, module_cache):
    first, second = mini
    expected_keys = registry.SPECS[MINI].sim.keys
    assert first.id == MINI and len(first) == 72 and first.keys == expected_keys
    assert first.content_hash == second.content_hash and len(first.content_hash) == 64
    assert first.source == second.source == str(module_cache / f"{MINI}.npz")
    assert all(a.equals(b) for a, b in zip(first, second))
    # what the cache holds is what the generator makes, bit for bit (spot-check two recordings)
    for key in (expected_keys[0], expected_keys[-1]):
        assert first[key].equals(sim.generate_recording(MINI, key))
    assert set(np.unique(first.fps)) <= {15.0, 30.0}
    assert (first.num_frames > 0).all()
    for rec in first:
        assert rec.labels is not None and rec.labels.shape == (2, rec.num_frames)
        assert ((rec.labels >= -1) & (rec.labels < 14)).all()


def test_rebuilt_after_truncation_with_the_same_content(mini, module_cache):
    path = module_cache / f"{MINI}.npz"
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 3])
    with pytest.warns(UserWarning, match=r"rebuilding the cache: .*unreadable cache file"):
        rebuilt = load_dataset(MINI, progress=False)
    assert rebuilt.content_hash == mini[0].content_hash
    assert path.stat().st_size == len(data)
    cache.read(path)  # valid again


def test_folds_on_the_loaded_dataset(mini):
    dataset = mini[0]
    for fold in FOLDS:
        f = dataset.fold(fold)
        train, validation, test = set(f.train), set(f.validation), set(f.test)
        assert train | validation | test == set(dataset.keys)
        assert not (train & validation or train & test or validation & test)
        assert len(test) == 12 and len(validation) == 20 and len(train) == 40
        assert {parse_key(k)[0] for k in test} == {fold}
        assert all(parse_key(k)[0] != fold and parse_key(k)[2] != VALIDATION_TAKE for k in train)
        assert all(parse_key(k)[0] != fold and parse_key(k)[2] == VALIDATION_TAKE for k in validation)
        assert list(f.test) == [k for k in dataset.keys if k in test]  # dataset order


# --- the cache, with a fast stand-in generator -----------------------------------------------------------------------


@pytest.fixture
def fake_sim(tmp_path, monkeypatch):
    """A fresh cache folder and a generator that returns the tiny dataset's recordings (counting its calls)."""
    monkeypatch.setenv(cache.CACHE_ENV, str(tmp_path / "cache"))
    recordings = list(tiny_dataset(subjects=(1, 2, 3)).recordings)
    spy = Spy(lambda name, **kw: list(recordings))
    monkeypatch.setattr(sim, "generate_dataset", spy)
    monkeypatch.setattr(sim, "GENERATOR_VERSION", "test-1")
    unpin_sim_datasets(monkeypatch)
    spy.recordings = recordings
    spy.path = tmp_path / "cache" / f"{MINI}.npz"
    return spy


def test_cache_written_once_then_hit(fake_sim):
    first = load_dataset(MINI, progress=False)
    assert fake_sim.calls == 1 and fake_sim.path.is_file()
    second = load_dataset(MINI, progress=False)
    assert fake_sim.calls == 1
    assert first.content_hash == second.content_hash
    assert [r.key for r in second] == [r.key for r in fake_sim.recordings]
    assert all(a.equals(b) for a, b in zip(fake_sim.recordings, second))
    assert not list(fake_sim.path.parent.glob("*.tmp"))


@pytest.mark.parametrize("damage", ["truncated", "flipped byte", "zeroed tail"])
def test_damaged_cache_file_is_rebuilt_with_a_warning(fake_sim, damage):
    good = load_dataset(MINI, progress=False)
    data = bytearray(fake_sim.path.read_bytes())
    if damage == "truncated":
        data = data[: len(data) - 200]
    elif damage == "flipped byte":
        data[len(data) // 2] ^= 0xFF
    else:
        data[-500:] = bytes(500)
    fake_sim.path.write_bytes(bytes(data))
    with pytest.warns(UserWarning, match="rebuilding the cache"):
        rebuilt = load_dataset(MINI, progress=False)
    assert fake_sim.calls == 2, "a damaged cache file was used instead of being rebuilt"
    assert rebuilt.content_hash == good.content_hash
    assert all(a.equals(b) for a, b in zip(fake_sim.recordings, rebuilt))
    load_dataset(MINI, progress=False)  # the rebuilt file is used again, without a warning
    assert fake_sim.calls == 2


def test_modified_array_with_a_stale_hash_is_rebuilt(fake_sim):
    good = load_dataset(MINI, progress=False)
    with np.load(fake_sim.path) as z:
        arrays = {k: z[k] for k in z.files}
    arrays["labels"] = arrays["labels"].copy()
    arrays["labels"][0, 3] = (arrays["labels"][0, 3] + 1) % 14  # a readable file whose content changed
    np.savez(fake_sim.path, **arrays)
    with pytest.warns(UserWarning, match="content hash mismatch"):
        rebuilt = load_dataset(MINI, progress=False)
    assert fake_sim.calls == 2 and rebuilt.content_hash == good.content_hash


@pytest.mark.parametrize("header", [[1, 2], None])
def test_header_of_the_wrong_json_type_is_rebuilt(fake_sim, header):
    good = load_dataset(MINI, progress=False)
    with np.load(fake_sim.path) as z:
        arrays = {k: z[k] for k in z.files if k != "header"}
    np.savez(fake_sim.path, header=np.frombuffer(json.dumps(header).encode(), np.uint8), **arrays)
    with pytest.warns(UserWarning, match="rebuilding the cache: .*cache header is a JSON"):
        rebuilt = load_dataset(MINI, progress=False)
    assert fake_sim.calls == 2 and rebuilt.content_hash == good.content_hash


def test_stale_generator_or_foreign_file_is_rebuilt(fake_sim, monkeypatch):
    load_dataset(MINI, progress=False)
    monkeypatch.setattr(sim, "GENERATOR_VERSION", "test-2")
    with pytest.warns(UserWarning, match="generator='test-1', expected 'test-2'"):
        load_dataset(MINI, progress=False)
    assert fake_sim.calls == 2
    # a file built for the other simulated id, copied under this id's name
    shutil.copy(fake_sim.path, fake_sim.path.with_name("bimacs-sim-v1.npz"))
    with pytest.warns(UserWarning, match="dataset='bimacs-sim-mini-v1', expected 'bimacs-sim-v1'"):
        load_dataset("bimacs-sim-v1", progress=False)
    assert fake_sim.calls == 3
    header = json.loads(np.load(fake_sim.path.with_name("bimacs-sim-v1.npz"))["header"].tobytes())
    assert header["extra"] == {"dataset": "bimacs-sim-v1", "generator": "test-2"}


# --- the real dataset from a KIT folder ------------------------------------------------------------------------------


def test_real_dataset_from_a_kit_folder(kit_root, kit_recordings, tmp_path, monkeypatch):
    monkeypatch.setenv(cache.CACHE_ENV, str(tmp_path / "cache"))
    spy = Spy(kit.read_dataset)
    monkeypatch.setattr(kit, "read_dataset", spy)
    first = load_dataset("bimacs-v1", root=kit_root, progress=False)
    assert spy.calls == 1 and first.id == "bimacs-v1" and first.keys == KIT_KEYS
    assert all(rec.label_keyframes is not None for rec in first)
    # KIT write -> read is lossless (the key frames read back are those the per-frame labels imply)
    assert all(dataclasses.replace(rec, label_keyframes=None).equals(kit_recordings[rec.key]) for rec in first)
    second = load_dataset("bimacs-v1", root=kit_root, progress=False)
    assert spy.calls == 1 and second.content_hash == first.content_hash
    assert all(a.equals(b) for a, b in zip(first, second))

    # the cache is keyed by the root: another folder is read (and cached) on its own
    other = tmp_path / "other"
    shutil.copytree(kit_root, other)
    shutil.rmtree(other / kit.DERIVED_DIR / "subject_2" / "task_3_k_pouring")
    os.remove(kit.ground_truth_path(other, "subject_2/task_3_k_pouring/take_0"))
    shutil.rmtree(other / kit.RGBD_DIR / "subject_2" / "task_3_k_pouring")
    smaller = load_dataset("bimacs-v1", root=other, progress=False)
    assert spy.calls == 2 and smaller.keys == KIT_KEYS[:-1]
    assert smaller.content_hash != first.content_hash and smaller.source != first.source
    assert load_dataset("bimacs-v1", root=kit_root, progress=False).content_hash == first.content_hash
    assert spy.calls == 2
    assert len(list((tmp_path / "cache").glob("bimacs-v1-*.npz"))) == 2


def test_read_dataset_sorted_with_progress(kit_root, capsys):
    recs = kit.read_dataset(kit_root)
    assert [r.key for r in recs] == list(KIT_KEYS)
    assert f"{len(KIT_KEYS)}/{len(KIT_KEYS)}" in capsys.readouterr().err  # the progress bar over recordings
    recs = kit.read_dataset(kit_root, progress=False)
    assert capsys.readouterr().err == ""


def test_read_dataset_errors(kit_root, tmp_path):
    with pytest.raises(KitFormatError, match="no recordings under this dataset root"):
        kit.read_dataset(tmp_path)
    with pytest.raises(KitFormatError, match="not a folder"):
        kit.read_dataset(tmp_path / "missing")
    with pytest.raises(KitFormatError, match="no recordings"):
        load_dataset("bimacs-v1", root=tmp_path, progress=False)
    # a recording present in one store but without derived data is an error naming it, never silently dropped
    partial = tmp_path / "partial"
    shutil.copytree(kit_root, partial)
    shutil.rmtree(partial / kit.DERIVED_DIR / "subject_2" / "task_3_k_pouring" / "take_0" / "3d_objects")
    with pytest.raises(KitFormatError, match="subject_2/task_3_k_pouring/take_0/3d_objects.*missing 3d_objects"):
        kit.read_dataset(partial, progress=False)


def test_read_dataset_skip_bad_frames(kit_root, tmp_path):
    root = tmp_path / "bad"
    shutil.copytree(kit_root, root)
    frame = kit.derived_frame_path(root, KIT_KEYS[2], "3d_objects", 5)
    frame.write_text("{ not json")
    with pytest.raises(KitFormatError, match="frame 5"):
        kit.read_dataset(root, progress=False)
    recs = kit.read_dataset(root, progress=False, skip_bad_frames=True)
    skipped = {r.key: [s.frame for s in r.skipped] for r in recs}
    assert skipped[KIT_KEYS[2]] == [5] and sum(map(len, skipped.values())) == 1
    assert recs[2].counts[5] == 0


def test_bad_ids_and_roots(tmp_path):
    with pytest.raises(DatasetError, match="unknown dataset 'bimacs-v2'"):
        load_dataset("bimacs-v2")
    with pytest.raises(DatasetError, match="pass root="):
        load_dataset("bimacs-v1")
    with pytest.raises(DatasetError, match="is not a folder"):
        load_dataset("bimacs-v1", root=tmp_path / "nowhere")
    with pytest.raises(DatasetError, match="is simulated and takes no root"):
        load_dataset(MINI, root=tmp_path)


# --- check_env on every registered id --------------------------------------------------------------------------------

WRAPS = ("none", "window", "mirror", "both")


def _wrap(env, wrap):
    if wrap in ("window", "both"):
        env = TemporalWindow(env, frames=10)
    if wrap in ("mirror", "both"):
        env = Mirror(env)
    return env


def _check(env, wrap):
    env = _wrap(env, wrap)
    check_env(env, skip_render_check=True)
    obs, info = env.reset(seed=0)
    assert env.observation_space.contains(obs)
    assert isinstance(info["recording"], str)
    remade = env.spec.make()  # the spec recreates the whole stack, wrappers included
    assert type(remade) is type(env) and remade.unwrapped.window == env.unwrapped.window
    remade.close()
    return env


def test_every_registered_id_is_covered():
    assert set(bimanual_bench.ENV_IDS) == {
        "BimanualBench/BimacsSim-v2",
        "BimanualBench/BimacsSimMini-v2",
        "BimanualBench/BimacsSim-v1",
        "BimanualBench/BimacsSimMini-v1",
        "BimanualBench/Bimacs-v1",
    }


@pytest.mark.parametrize("split", SPLITS)
@pytest.mark.parametrize("wrap", WRAPS)
def test_check_env_mini(mini, split, wrap):
    env = _check(gym.make("BimanualBench/BimacsSimMini-v1", fold=1, split=split), wrap)
    assert env.unwrapped.dataset.content_hash == mini[0].content_hash
    assert len(env.unwrapped.keys) == {"train": 40, "validation": 20, "test": 12}[split]


@pytest.mark.parametrize("env_id", ["BimanualBench/BimacsSimMini-v2", "BimanualBench/BimacsSim-v2"])
def test_check_env_v2(env_id):
    """The v2 ids: the same checks; the mini one on its own recordings, the full one given the mini recordings."""
    mini_v2 = bimanual_bench.load_dataset("bimacs-sim-mini-v2", progress=False)
    dataset = None if "Mini" in env_id else Dataset("bimacs-sim-v2", mini_v2.recordings, mini_v2.content_hash)
    env = _check(gym.make(env_id, fold=1, split="test", **({"dataset": dataset} if dataset else {})), "both")
    assert env.unwrapped.dataset.id == ("bimacs-sim-mini-v2" if "Mini" in env_id else "bimacs-sim-v2")
    assert len(env.unwrapped.keys) == 12


@pytest.mark.parametrize("split", SPLITS)
@pytest.mark.parametrize("wrap", WRAPS)
def test_check_env_sim_full_id(mini, split, wrap):
    """``BimanualBench/BimacsSim-v1`` with a dataset argument: the mini recordings are bimacs-sim-v1's own."""
    subset = Dataset("bimacs-sim-v1", mini[0].recordings, mini[0].content_hash)
    env = _check(gym.make("BimanualBench/BimacsSim-v1", dataset=subset, fold=2, split=split), wrap)
    assert env.unwrapped.dataset is subset
    assert all(parse_key(k)[0] == 2 for k in env.unwrapped.keys) == (split == "test")


@pytest.mark.parametrize("split", SPLITS)
@pytest.mark.parametrize("wrap", WRAPS)
def test_check_env_real_id(kit_root, split, wrap):
    env = _check(gym.make("BimanualBench/Bimacs-v1", fold=1, split=split, root=str(kit_root)), wrap)
    expected = {"train": KIT_KEYS[2:4] + KIT_KEYS[5:], "validation": KIT_KEYS[4:5], "test": KIT_KEYS[:2]}[split]
    assert env.unwrapped.keys == expected


def test_real_id_needs_a_root():
    with pytest.raises(DatasetError, match="pass root="):
        gym.make("BimanualBench/Bimacs-v1", fold=1, split="test")
