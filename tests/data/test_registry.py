"""The dataset registry: one spec per id, every id loads (or is refused) as its spec says, the environments are
registered from it, a loaded dataset carries its spec and root, and dataset ids are defined nowhere else."""

from __future__ import annotations

import ast
import re
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from builders import REPO, tiny_dataset, unpin_sim_datasets

import bimanual_bench
from bimanual_bench import cache, data, registry, sim
from bimanual_bench.context_boxes import ContextError, context_provider, table_from_cam_norm
from bimanual_bench.data import Dataset, DatasetError, load_dataset
from bimanual_bench.leaderboard import MetadataError, make_submission
from bimanual_bench.registry import KIT, SIM, SPECS

KEYS = ("subject_2/task_3_k_pouring/take_1", "subject_3/task_3_k_pouring/take_0")
"""Two short recordings, in every simulated dataset."""
CLEAN = "bimacs-sim-clean-v1"


class FewKeys:
    """Stands in for ``sim.generate_dataset``: the real simulator, but only :data:`KEYS` (records the ids asked)."""

    def __init__(self):
        self.ids = []

    def __call__(self, name, **kwargs):
        self.ids.append(name)
        return [sim.generate_recording(name, key) for key in KEYS]


@pytest.fixture
def few_keys(tmp_path, monkeypatch):
    monkeypatch.setenv(cache.CACHE_ENV, str(tmp_path / "cache"))
    generator = FewKeys()
    monkeypatch.setattr(sim, "generate_dataset", generator)
    unpin_sim_datasets(monkeypatch)
    return generator


@pytest.fixture(scope="module")
def kit_root(tmp_path_factory):
    """:data:`KEYS` of the simulator written as a KIT tree (with its cam-norm file)."""
    root = tmp_path_factory.mktemp("kit")
    recordings = [sim.generate_recording("bimacs-sim-v1", key) for key in KEYS]
    assert sim.write_kit_tree(root, recordings, seed=registry.DEFAULT_SEED) == len(KEYS)
    return root


# --- the table ---------------------------------------------------------------------------------------------------


def test_one_spec_per_id():
    assert registry.DATASETS == tuple(SPECS) and len(set(registry.DATASETS)) == len(SPECS)
    assert all(spec.id == dataset_id for dataset_id, spec in SPECS.items())
    assert registry.DEFAULT_DATASET in SPECS
    assert set(registry.SIM_DATASETS) | set(registry.REAL_DATASETS) == set(SPECS)
    for spec in SPECS.values():
        assert spec.kind in (SIM, KIT) and spec.description
        assert spec.needs_root == (spec.kind == KIT)
        assert (spec.sim is not None) == (spec.kind == SIM)
        assert not spec.label_fixes or spec.kind == KIT
    assert SPECS[registry.REAL_DATASET].label_fixes is False
    assert SPECS[registry.FIXED_LABELS_DATASET].label_fixes is True
    # the data layer re-exports the registry's names rather than keeping its own
    for name in ("DATASETS", "DEFAULT_DATASET", "REAL_DATASET", "FIXED_LABELS_DATASET", "REAL_DATASETS"):
        assert getattr(data, name) is getattr(registry, name)
    assert data.DatasetError is registry.DatasetError


def test_the_simulator_reads_its_ids_from_the_registry():
    assert not hasattr(sim, "SIM_DATASETS") and not hasattr(sim, "get_dataset")  # one table: the registry's
    for dataset_id in registry.SIM_DATASETS:
        params = registry.get_sim_spec(dataset_id).sim
        assert params is SPECS[dataset_id].sim
        assert len(params.keys) == len(params.subjects) * len(params.tasks) * len(params.takes)
        assert params.keys[0] == registry.recording_key(params.subjects[0], params.tasks[0], params.takes[0])
    assert len(SPECS["bimacs-sim-v1"].sim.keys) == 540 and len(SPECS["bimacs-sim-mini-v1"].sim.keys) == 72
    assert SPECS[CLEAN].sim.keys == SPECS["bimacs-sim-v1"].sim.keys
    assert SPECS["bimacs-sim-mini-v1"].sim.keys[:2] == (
        "subject_1/task_1_k_cooking/take_0",
        "subject_1/task_1_k_cooking/take_1",
    )
    with pytest.raises(registry.DatasetError, match="unknown simulated dataset 'bimacs-v1'; known ids: bimacs-sim-v2"):
        registry.get_sim_spec("bimacs-v1")  # a KIT id is no simulated one


def test_bad_specs_are_refused():
    with pytest.raises(ValueError, match="needs sim="):
        registry.DatasetSpec("x", SIM, None, "no parameters")
    with pytest.raises(ValueError, match="takes no sim="):
        registry.DatasetSpec("x", KIT, None, "parameters", sim=registry.SimParameters(1, "default"))
    with pytest.raises(ValueError, match="label fixes"):
        registry.DatasetSpec("x", SIM, None, "fixes", sim=registry.SimParameters(1, "default"), label_fixes=True)
    with pytest.raises(DatasetError, match="unknown dataset 'bimacs-v0'"):
        registry.get_spec("bimacs-v0")


def test_ids_are_defined_in_the_registry_only():
    """No module but the registry holds a collection of dataset ids, makes a dataset with a literal ``id=`` or has a
    module-level dataset-id constant (docstrings, help texts and single default arguments may name an id)."""
    dataset_id = re.compile(r"^bimacs-[a-z0-9-]*v\d+[a-z0-9-]*$")
    found = []
    for package in ("bimanual_bench", "baselines"):
        for path in sorted((REPO / package).rglob("*.py")):
            if path == REPO / "bimanual_bench" / "registry.py":
                continue
            tree = ast.parse(path.read_text(encoding="utf-8"))
            for node in ast.walk(tree):
                if isinstance(node, (ast.Tuple, ast.List, ast.Set)):
                    items, what = node.elts, "a collection of dataset ids"
                elif isinstance(node, ast.Dict):
                    items, what = [*node.keys, *node.values], "a collection of dataset ids"
                elif isinstance(node, ast.Call):
                    items, what = [k.value for k in node.keywords if k.arg == "id"], "a dataset made with id="
                else:
                    continue
                if any(isinstance(i, ast.Constant) and dataset_id.match(str(i.value)) for i in items):
                    found.append(f"{path.relative_to(REPO)}:{node.lineno}: {what}")
            for node in tree.body:
                value = getattr(node, "value", None) if isinstance(node, (ast.Assign, ast.AnnAssign)) else None
                if isinstance(value, ast.Constant) and dataset_id.match(str(value.value)):
                    found.append(f"{path.relative_to(REPO)}:{node.lineno}: a dataset-id constant")
    assert not found, "dataset ids defined outside bimanual_bench/registry.py:\n" + "\n".join(found)


# --- every id loads, or is refused, as its spec says ---------------------------------------------------------------


@pytest.mark.parametrize("dataset_id", registry.DATASETS)
def test_every_spec_loads_or_is_refused_consistently(dataset_id, few_keys, kit_root, tmp_path):
    spec = SPECS[dataset_id]
    if spec.needs_root:
        with pytest.raises(DatasetError, match="pass root="):
            load_dataset(dataset_id, progress=False)
        dataset = load_dataset(dataset_id, root=kit_root, progress=False)
        assert dataset.root == Path(kit_root) and few_keys.ids == []
    else:
        with pytest.raises(DatasetError, match="is simulated and takes no root"):
            load_dataset(dataset_id, root=tmp_path, progress=False)
        dataset = load_dataset(dataset_id, progress=False)
        assert dataset.root is None and few_keys.ids == [dataset_id]
        assert load_dataset(dataset_id, progress=False).content_hash == dataset.content_hash  # from the cache
        assert few_keys.ids == [dataset_id]
    assert dataset.id == dataset_id and dataset.spec is spec and dataset.keys == KEYS
    # what the spec says about context nodes holds without passing the root again
    boxes = context_provider(dataset, ["table"])(dataset[KEYS[0]])
    assert boxes["table"].shape == (6,)


def test_a_dataset_carries_its_spec_and_root():
    tiny = tiny_dataset(subjects=(1,), takes=(0,))
    assert tiny.spec is None and tiny.root is None  # a hand-made dataset of no registered id
    named = Dataset("bimacs-sim-mini-v1", tiny.recordings, tiny.content_hash)
    assert named.spec is SPECS["bimacs-sim-mini-v1"]
    with pytest.raises(DatasetError, match="given the spec of 'bimacs-v1'"):
        Dataset("bimacs-sim-mini-v1", tiny.recordings, tiny.content_hash, spec=SPECS["bimacs-v1"])
    with pytest.raises(ContextError, match="no context boxes are known"):
        context_provider(tiny, ["table"])


def test_a_loaded_kit_dataset_reads_its_context_from_its_own_root(kit_root):
    dataset = load_dataset("bimacs-v1", root=kit_root, progress=False)
    entry = sim.cam_norm(registry.DEFAULT_SEED)["map"]["180"]  # subject 2's session
    graphs = dataset.context_scene_graphs(("table",))  # no root= beside the dataset
    assert graphs is dataset.context_scene_graphs(("table",), root=kit_root)  # the same, kept per (context, root)
    assert np.array_equal(context_provider(dataset, ["table"])(dataset[KEYS[0]])["table"], table_from_cam_norm(entry))
    bare = Dataset("bimacs-v1", dataset.recordings, dataset.content_hash)  # built by hand: no root known
    with pytest.raises(ContextError, match="pass root"):
        context_provider(bare, ["table"])
    assert context_provider(bare, ["table"], root=kit_root)  # a root given explicitly still works


# --- the environments ----------------------------------------------------------------------------------------------


def test_environments_are_registered_from_the_registry():
    assert bimanual_bench.ENV_IDS is registry.ENV_IDS
    assert registry.ENV_IDS == {s.env_id: i for i, s in SPECS.items() if s.env_id is not None}
    for env_id, dataset_id in registry.ENV_IDS.items():
        spec = gym.spec(env_id)
        assert spec.kwargs == {"dataset": dataset_id} and spec.entry_point == "bimanual_bench.env:BimanualActionsEnv"
    ours = {env_id for env_id in gym.registry if env_id.startswith("BimanualBench/")}
    assert ours == set(registry.ENV_IDS), "a BimanualBench environment that is not in the registry"


# --- the noise-free simulated dataset -----------------------------------------------------------------------------


def test_the_clean_id_behaves_as_its_spec_says(few_keys, tmp_path):
    spec = SPECS[CLEAN]
    assert spec.kind == SIM and spec.sim.noise == "noise_free" and spec.sim.seed == SPECS["bimacs-sim-v1"].sim.seed
    assert spec.env_id is None and CLEAN not in registry.ENV_IDS.values()  # no environment of its own
    clean = load_dataset(CLEAN, progress=False)  # loads through the simulator, cached under its own id
    assert few_keys.ids == [CLEAN] and (tmp_path / "cache" / f"{CLEAN}.npz").is_file()
    noisy = load_dataset("bimacs-sim-v1", progress=False)
    for key in KEYS:  # the same scripts, without the noise
        assert clean[key].label_keyframes == noisy[key].label_keyframes
        assert not np.array_equal(clean[key].boxes, noisy[key].boxes) or len(clean[key].boxes) != len(noisy[key].boxes)
    # context boxes from the simulator (same seed: the same world as bimacs-sim-v1)
    assert np.array_equal(
        context_provider(clean, ["table"])(clean[KEYS[0]])["table"],
        context_provider(noisy, ["table"])(noisy[KEYS[0]])["table"],
    )
    # the environment takes it as a dataset argument; the leaderboard has no board for it
    env = gym.make("BimanualBench/BimacsSim-v1", dataset=clean, fold=2, split="test")
    assert env.unwrapped.dataset is clean and list(env.unwrapped.keys) == [KEYS[0]]
    env.close()
    assert spec.leaderboard is False and CLEAN not in registry.LEADERBOARD_DATASETS
    with pytest.raises(MetadataError, match="'bimacs-sim-clean-v1' has no leaderboard"):
        make_submission({}, {}, tmp_path / "p.npz", dataset=CLEAN)


def test_the_generator_version_follows_the_simulated_specs_values(monkeypatch):
    """A simulated spec's seed, noise or subset shapes the output: changing one changes the caches' generator tag
    (so stale caches are rebuilt); the registry's text and its real-data specs do not enter it."""
    import dataclasses

    from bimanual_bench import registry, sim

    before = sim._generator_version()
    spec = registry.SPECS["bimacs-sim-mini-v1"]
    reseeded = dataclasses.replace(spec, sim=dataclasses.replace(spec.sim, seed=spec.sim.seed + 1))
    monkeypatch.setattr(sim, "SPECS", {**registry.SPECS, spec.id: reseeded})
    assert sim._generator_version() != before
    real = {k: v for k, v in registry.SPECS.items() if v.sim is None}
    monkeypatch.setattr(sim, "SPECS", {k: v for k, v in registry.SPECS.items() if k not in real})
    assert sim._generator_version() == before


# --- the robustness track's corruptions (the registry holds them, as it holds the datasets) -----------------------


def test_severities_are_the_ints_one_to_five_and_nothing_else():
    assert registry.SEVERITIES == (1, 2, 3, 4, 5)
    for s in registry.SEVERITIES:
        got = registry.check_severity(s)
        assert got == s and type(got) is int
    for bad in (0, 6, -1, True, False, 3.0, "3", None):
        with pytest.raises(
            registry.DatasetError, match=rf"severity must be one of \[1, 2, 3, 4, 5\], got {re.escape(repr(bad))}"
        ):
            registry.check_severity(bad)


def test_a_corruptions_level_is_its_severitys_entry():
    spec = registry.get_corruption("depth-jitter")
    assert [spec.level(s) for s in registry.SEVERITIES] == list(spec.levels) == [1.5, 2.0, 3.0, 4.0, 6.0]
    with pytest.raises(registry.DatasetError, match="severity must be one of"):
        spec.level(0)
    with pytest.raises(registry.DatasetError, match=r"unknown corruption 'fog'; expected one of \['depth-jitter'"):
        registry.get_corruption("fog")
    with pytest.raises(ValueError, match="corruption x: 5 rising levels expected, got \\(1.0, 2.0\\)"):
        registry.CorruptionSpec("x", ("jitter_mm",), "scale", (1.0, 2.0), False, "")
    with pytest.raises(ValueError, match="corruption x: 5 rising levels expected"):
        registry.CorruptionSpec("x", ("jitter_mm",), "scale", (1.0, 3.0, 2.0, 4.0, 5.0), False, "")
    with pytest.raises(ValueError, match="corruption x: unknown rule 'add'"):
        registry.CorruptionSpec("x", ("jitter_mm",), "add", (1.0, 2.0, 3.0, 4.0, 5.0), False, "")


def test_the_real_datas_id_with_and_without_the_label_fixes():
    assert registry.real_dataset_id() == registry.REAL_DATASET == "bimacs-v1"
    assert registry.real_dataset_id(fixed_labels=True) == registry.FIXED_LABELS_DATASET == "bimacs-v1-fixed-labels"
