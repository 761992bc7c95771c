"""Every baseline, one :class:`BaselineSpec` each: its name, model family, configuration, leaderboard text and code.

``reproduce``, ``submit``, ``study``, ``robustness``, ``predict`` and the checkpoint loader look a model up here and
call its family (:class:`baselines.family.ModelFamily`); none of them names a family. Adding a baseline is its
family's code plus one :func:`register` call (a test registers a toy baseline from the test module alone:
``tests/baselines/test_baselines_registry.py``). Every entry of the committed leaderboards is a baseline here.

An experiment is one *model* (the reference or an ablation) under one *preset* (``paper`` or ``quick``). The
ablations are configurations of the same network, not copies of it:

=============  ================  ======  ====================================================================
model          features          window  what changes (the paper's Table II)
=============  ================  ======  ====================================================================
reference      ``all``           10      nothing: every relation, 10-frame temporal concatenation
contact        ``contact``       10      spatial relations other than *contact* are zeroed (temporal edges stay)
centroids      ``centroids``     10      no spatial relations; nodes also carry the 3D box centroid (metres)
no-temporal    ``all``           1       a single frame's scene graph, no temporal concatenation
sizes          ``sizes``         10      the released code's centroid variant, which produced the paper's Table II
                                         *centroids* number: no spatial relations; nodes carry the box's three
                                         side lengths (metres) instead of its centroid
=============  ================  ======  ====================================================================

Beyond the paper (:data:`EXTENDED_MODELS`, not part of :data:`MODELS`, the default of ``reproduce``), the paper's future
work as models:

=============  ================  ======  ====================================================================
model          features          window  what changes
=============  ================  ======  ====================================================================
table-node     ``all``           10      the scene graphs get the *table* context node (:mod:`bimanual_bench.graphs`)
head-node      ``all``           10      the scene graphs get the subject's *head* context node
long-context   ``all``           10      the reference's graph network, frozen, embeds every frame; a causal GRU
                                         over the whole recording so far scores it (:mod:`baselines.long_context`,
                                         sized by :class:`~baselines.long_context.config.SequenceConfig`)
=============  ================  ======  ====================================================================

The per-frame baselines ``template`` and ``logistic`` (:class:`~baselines.family.FrameFamily`) have no preset: they are
trained inside ``submit`` (and their own sub-commands), not by ``reproduce``.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path

import torch

from bimanual_bench.errors import BimanualBenchError

from . import pyg_gine
from .experiment import ConfigError, ExperimentConfig, ModelConfig, SequenceConfig, TrainConfig, check_values
from .family import AgentClassFamily, FrameFamily, ModelFamily, ModuleFamily
from .graph_network import training as graph_network_training
from .graph_network.agent import GraphNetworkAgent
from .logistic import LogisticAgent
from .long_context import training as long_context_training
from .long_context.agent import LongContextAgent
from .presets import PRESETS
from .template import TemplateAgent

GRAPH_NETWORK = ModuleFamily(graph_network_training, "baselines/graph_network", GraphNetworkAgent)
"""The graph network: the reference, the paper's ablations and the context-node models."""
LONG_CONTEXT = ModuleFamily(long_context_training, "baselines/long_context", LongContextAgent)
"""The long-context model (built on the graph network)."""
PYG_GINE = ModuleFamily(pyg_gine, "baselines/pyg_gine.py", pyg_gine.agent)
"""The PyTorch Geometric GINE model."""
TEMPLATE = AgentClassFamily(
    TemplateAgent, "baselines/template.py", "template", lambda a: sum(p.numel() for p in a.net.parameters())
)
LOGISTIC = AgentClassFamily(LogisticAgent, "baselines/logistic.py", "logistic", lambda a: a.parameters)

RELATIONS_ONLY = {"symbolic_relations": True, "boxes_3d": False, "poses": False, "rgb": False}
"""A leaderboard entry's ``inputs`` for a model that reads the symbolic relations only."""


@dataclass(frozen=True)
class BaselineSpec:
    """One baseline: what it is (family and configuration), where it runs, and what its leaderboard entry says.

    ``model`` and ``train`` are :class:`~baselines.experiment.ModelConfig` / :class:`~baselines.experiment.TrainConfig`
    fields the model sets over every preset's; ``sequence``: the model has the long-context sequence stage (its
    :class:`~baselines.experiment.SequenceConfig` comes from the preset). ``presets``: the presets ``reproduce`` runs
    it under (empty for a per-frame baseline, trained by ``submit``). ``paper``: one of Table II's models (the
    default of ``reproduce``). ``method``, ``description``, ``inputs``: the entry's metadata; ``code`` the entry's
    code path (default: the family's).
    """

    name: str
    family: ModelFamily | FrameFamily
    method: str
    description: str
    model: dict = field(default_factory=dict)
    train: dict = field(default_factory=dict)
    sequence: bool = False
    presets: tuple[str, ...] = tuple(PRESETS)
    paper: bool = False
    inputs: dict = field(default_factory=lambda: dict(RELATIONS_ONLY))
    code: str | None = None

    @property
    def code_path(self) -> str:
        return self.code or self.family.code


class RegistryError(BimanualBenchError, ValueError):
    """A baseline registered twice, or looked up under a name no baseline has."""


_SPECS: dict[str, BaselineSpec] = {}


def register(spec: BaselineSpec) -> BaselineSpec:
    """Add ``spec`` (its name must be new; its presets known); returns it."""
    if spec.name in _SPECS:
        raise RegistryError(f"baseline {spec.name!r} is registered already")
    unknown = [p for p in spec.presets if p not in PRESETS]
    if unknown:
        raise RegistryError(f"baseline {spec.name!r}: unknown presets {unknown}; expected from {list(PRESETS)}")
    _SPECS[spec.name] = spec
    return spec


def unregister(name: str) -> None:
    """Remove a baseline (for tests that register their own)."""
    _SPECS.pop(name, None)


def get(name: str) -> BaselineSpec:
    """The spec of baseline ``name``; a :class:`RegistryError` naming the known ones otherwise."""
    try:
        return _SPECS[name]
    except KeyError:
        raise RegistryError(f"unknown baseline {name!r}; expected one of {list(_SPECS)}") from None


def names() -> tuple[str, ...]:
    """Every baseline, in registration order (the leaderboard's metadata order)."""
    return tuple(_SPECS)


def reproducible() -> tuple[str, ...]:
    """The baselines ``reproduce`` trains (those with presets): the paper's models first."""
    return tuple(n for n, s in _SPECS.items() if s.presets)


def frame_baselines() -> tuple[str, ...]:
    """The per-frame baselines, trained inside ``submit`` (no preset)."""
    return tuple(n for n, s in _SPECS.items() if not s.presets)


def family(name: str) -> ModelFamily:
    """The family whose ``train`` / ``predict`` / ``agent`` run model ``name``."""
    return get(name).family


def load_checkpoint(directory: str | Path, **expected) -> tuple[torch.nn.Module, dict]:
    """``(model, meta)`` of any baseline's checkpoint folder, built by its model's family; ``expected`` as for
    :func:`baselines.graph_network.load_checkpoint` (a checkpoint of a model not registered here is refused there)."""
    from .graph_network.checkpoint import CheckpointError, read_meta

    name = read_meta(directory).get("config", {}).get("model_name")
    spec = _SPECS.get(name)
    if spec is None or not spec.presets:
        raise CheckpointError(
            f"{Path(directory) / 'checkpoint.json'}: model {name!r} is not a registered baseline "
            f"({list(reproducible())})"
        )
    return spec.family.load(directory, **expected)


for _spec in (
    BaselineSpec(
        "reference",
        GRAPH_NETWORK,
        "Graph network (Dreher et al. 2020)",
        "The paper's encode-process-decode graph network on 10-frame scene graphs with every "
        "spatial relation (baselines/graph_network).",
        model={"features": "all", "window": 10},
        paper=True,
    ),
    BaselineSpec(
        "contact",
        GRAPH_NETWORK,
        "Graph network, contact only",
        "The paper's contact-only ablation: spatial relations other than contact zeroed, temporal edges kept.",
        model={"features": "contact", "window": 10},
        paper=True,
    ),
    BaselineSpec(
        "centroids",
        GRAPH_NETWORK,
        "Graph network, centroids",
        "The paper's centroid ablation: no spatial relations, 3D box centroids on the nodes (the paper's definition).",
        model={"features": "centroids", "window": 10},
        paper=True,
        inputs={**RELATIONS_ONLY, "boxes_3d": True},
    ),
    BaselineSpec(
        "sizes",
        GRAPH_NETWORK,
        "Graph network, box sizes (released code's centroid variant)",
        "The variant of the paper's centroid ablation in its released code, which produced the paper's "
        "Table II centroids number: no spatial relations, the 3D boxes' side lengths on the nodes.",
        model={"features": "sizes", "window": 10},
        paper=True,
        inputs={**RELATIONS_ONLY, "boxes_3d": True},
    ),
    BaselineSpec(
        "no-temporal",
        GRAPH_NETWORK,
        "Graph network, no temporal",
        "The paper's no-temporal ablation: a single frame's scene graph.",
        model={"features": "all", "window": 1},
        paper=True,
    ),
    BaselineSpec(
        "table-node",
        GRAPH_NETWORK,
        "Graph network + table node",
        "The reference graph network with the table as one more node in every frame (its box and "
        "the relation engine's edges to it): the paper's future-work reference point.",
        model={"features": "all", "window": 10, "table_node": True},
    ),
    BaselineSpec(
        "head-node",
        GRAPH_NETWORK,
        "Graph network + head node",
        "The reference graph network with the subject's head as one more node in every frame (its "
        "box and the relation engine's edges to it): the paper's future-work idea for drink. The "
        "simulator knows the head; on real data it comes from the body pose and depth.",
        model={"features": "all", "window": 10, "head_node": True},
        inputs={**RELATIONS_ONLY, "poses": True},
    ),
    # its frame encoder's graphs are the reference's, so stage 1 of a fold is the reference model of that fold
    BaselineSpec(
        "long-context",
        LONG_CONTEXT,
        "Graph network + causal GRU (long context)",
        "The reference graph network embeds every frame; a causal GRU over the whole recording so "
        "far scores it (baselines/long_context): the paper's long-term sequence idea.",
        model={"features": "all", "window": 10},
        sequence=True,
    ),
    # its sizes are its own in every preset (latent_size units, num_layers Linear layers per convolution, num_steps
    # GINEConv layers), sized so that its 6 folds train in minutes on 2 CPU cores; it learns at 3x the graph
    # network's rate (at 1e-3 its validation loss was still falling steadily after 250 iterations on fold 1 of
    # bimacs-sim-v1, too slow for its 6 folds to fit in minutes); the protocol (folds, validation take, filters,
    # stopping rule, batch size, checks) is the preset's
    BaselineSpec(
        "pyg-gine",
        PYG_GINE,
        "PyTorch Geometric GINE network",
        "GINEConv layers with the edge relations as edge attributes, sum and mean pooling, on the "
        "paper's 10-frame scene graphs, trained under the paper's protocol through the benchmark's PyTorch and PyG "
        "adapters (baselines/pyg_gine.py: bimanual_bench.torch.HandSamples, bimanual_bench.pyg.to_pyg, TorchAgent).",
        model={"features": "all", "window": 10, "latent_size": 32, "num_layers": 2, "num_steps": 2},
        train={"learning_rate": 3e-3},
    ),
    BaselineSpec(
        "logistic",
        LOGISTIC,
        "Logistic regression on the current frame's hand relations",
        "scikit-learn's multinomial logistic regression on the template's bag of hand relations of "
        "the current frame only (baselines/logistic.py; fit on every 4th training frame, both hands): the linear "
        "reference point a temporal graph network has to beat.",
        presets=(),
    ),
    BaselineSpec(
        "template",
        TEMPLATE,
        "Template: bag of hand relations + MLP",
        "The template baseline (baselines/template.py): a per-frame MLP over the relation bits "
        "between each hand and each object class.",
        presets=(),
    ),
):
    register(_spec)

MODELS: tuple[str, ...] = tuple(n for n, s in _SPECS.items() if s.paper)
"""The paper's models (the default of ``reproduce``)."""
EXTENDED_MODELS: tuple[str, ...] = tuple(n for n, s in _SPECS.items() if s.presets and not s.paper)
"""Beyond the paper: the reference with a context node, the causal long-context model and the GINE model."""
ALL_MODELS: tuple[str, ...] = MODELS + EXTENDED_MODELS
"""Every built-in model ``reproduce`` trains."""


def experiment(model_name: str, preset: str = "quick", **overrides) -> ExperimentConfig:
    """The configuration of ``model_name`` (the reference, an ablation or an extended model) under ``preset``.

    ``overrides`` replace fields of the model, training or sequence configuration by name (for tests and
    experiments; a preset's name then no longer describes the run, so the checkpoint records the overrides too).
    Sequence fields (``seq_*``) only apply to the long-context model and are ignored by the others, so one set of
    overrides can serve a whole ``reproduce`` run.
    """
    spec = _SPECS.get(model_name)
    if spec is None or not spec.presets:
        raise ConfigError(f"unknown model {model_name!r}; expected one of {list(reproducible())}")
    if preset not in PRESETS:
        raise ConfigError(f"unknown preset {preset!r}; expected one of {list(PRESETS)}")
    p = PRESETS[preset]
    model_fields = {f.name for f in dataclasses.fields(ModelConfig)}
    train_fields = {f.name for f in dataclasses.fields(TrainConfig)}
    sequence_fields = {f.name for f in dataclasses.fields(SequenceConfig)}
    unknown = set(overrides) - model_fields - train_fields - sequence_fields
    if unknown:
        raise ConfigError(f"unknown configuration fields {sorted(unknown)}")
    model = ModelConfig(**{**p.model, **spec.model})
    model = dataclasses.replace(model, **{k: v for k, v in overrides.items() if k in model_fields})
    train = dataclasses.replace(p.train, **spec.train)
    train = dataclasses.replace(train, **{k: v for k, v in overrides.items() if k in train_fields})
    sequence = None
    if spec.sequence:
        sequence = dataclasses.replace(p.sequence, **{k: v for k, v in overrides.items() if k in sequence_fields})
        if min(sequence.seq_hidden, sequence.seq_layers, sequence.seq_batch, sequence.seq_max_frames) < 1:
            raise ConfigError(f"seq_hidden, seq_layers, seq_batch and seq_max_frames must be positive: {sequence}")
    check_values(model, train)
    if model.window < 1 or model.latent_size < 1 or model.num_layers < 1 or model.num_steps < 1:
        raise ConfigError(f"window, latent_size, num_layers and num_steps must be positive: {model}")
    if not 1 <= train.batch_size <= 512:
        raise ConfigError(f"batch_size must be in 1..512 (the paper's maximum), got {train.batch_size}")
    return ExperimentConfig(model_name, preset, model, train, sequence)
