"""Configurations: the model's sizes, the training recipe, the ablations and the presets.

An experiment is one *model* (the reference or an ablation) under one *preset* (``paper`` or ``quick``). The
ablations are configurations of the same network, not copies of it:

=============  ================  ======  ====================================================================
model          features          window  what changes (the paper's Table II)
=============  ================  ======  ====================================================================
reference      ``all``           10      nothing: every relation, 10-frame temporal concatenation
contact        ``contact``       10      spatial relations other than *contact* are zeroed (temporal edges stay)
centroids      ``centroids``     10      no spatial relations; nodes also carry the 3D box centroid (metres)
no-temporal    ``all``           1       a single frame's scene graph, no temporal concatenation
=============  ================  ======  ====================================================================

``paper`` is the paper's recipe exactly: 2 × 256 MLPs, 10 processing steps, batches of at most 512, Adam with
learning rate 0.001, up to 3000 iterations with a validation check every 100, the best-validation state kept.
The stopping rule — "training stops when the validation loss starts rising" — is read as: stop after
``patience`` consecutive checks without a new minimum (3 for ``paper``: one noisy rise is not overfitting).

``quick`` is a smaller configuration sized so that ``bimanual-bench-baselines reproduce --preset quick`` (4 models ×
6 folds on ``bimacs-sim-v1``) runs on two CPU cores within 15 minutes; its numbers are the README's. It changes only
sizes and budgets (latent size, steps, iterations, validation sample count), never the protocol. Measured choices
(2 shared cores): one processing step — two steps at half the latent size cost twice as much and scored lower
(0.50 vs 0.63 top-1 macro F1, folds 1-2, 300 batches of 256); latent 64 rather than 32 (0.65 vs 0.55, six folds);
300 iterations of at most 512 samples (about 13 minutes in all; 200 iterations gave 0.61).
"""

from __future__ import annotations

import dataclasses
from dataclasses import asdict, dataclass, field

from bimanual_bench.errors import BimanualBenchError


class ConfigError(BimanualBenchError, ValueError):
    """An unknown model, preset or configuration field."""


@dataclass(frozen=True)
class ModelConfig:
    """The network and its input: sizes of the encode-process-decode model, the graphs' feature mode and window."""

    features: str = "all"
    window: int = 10
    latent_size: int = 256
    num_layers: int = 2
    num_steps: int = 10

    @property
    def node_size(self) -> int:
        return 16 + (3 if self.features == "centroids" else 0)


@dataclass(frozen=True)
class TrainConfig:
    """The training recipe (the paper's, in the ``paper`` preset)."""

    batch_size: int = 512
    learning_rate: float = 1e-3
    max_iterations: int = 3000
    eval_every: int = 100
    patience: int = 3
    subsampled_actions: tuple[str, ...] = ("idle", "hold")
    keep_one_in: int = 3
    val_samples: int | None = None  # None: every validation sample; else a fixed, seeded subset of this size
    predict_batch: int = 512  # samples per forward pass at prediction (memory only; no effect on the scores)


@dataclass(frozen=True)
class ExperimentConfig:
    """One model under one preset: everything that determines a trained model, besides the data and the seed."""

    model_name: str
    preset: str
    model: ModelConfig
    train: TrainConfig

    def to_dict(self) -> dict:
        d = asdict(self)
        d["train"]["subsampled_actions"] = list(self.train.subsampled_actions)
        return d

    @classmethod
    def from_dict(cls, d: dict) -> ExperimentConfig:
        try:
            train = dict(d["train"])
            train["subsampled_actions"] = tuple(train["subsampled_actions"])
            return cls(d["model_name"], d["preset"], ModelConfig(**d["model"]), TrainConfig(**train))
        except (KeyError, TypeError) as exc:
            raise ConfigError(f"not an experiment configuration: {exc}") from None


ABLATIONS: dict[str, dict] = {
    "reference": {"features": "all", "window": 10},
    "contact": {"features": "contact", "window": 10},
    "centroids": {"features": "centroids", "window": 10},
    "no-temporal": {"features": "all", "window": 1},
}
"""The models of the paper's Table II, as feature mode and window of the same network."""

MODELS: tuple[str, ...] = tuple(ABLATIONS)


@dataclass(frozen=True)
class Preset:
    name: str
    description: str
    model: dict = field(default_factory=dict)
    train: TrainConfig = field(default_factory=TrainConfig)


PRESETS: dict[str, Preset] = {
    "paper": Preset(
        "paper",
        "the paper's hyperparameters exactly: 2 x 256 MLPs, 10 steps, Adam 1e-3, batches <= 512, early stopping",
        model={"latent_size": 256, "num_layers": 2, "num_steps": 10},
        train=TrainConfig(),
    ),
    "quick": Preset(
        "quick",
        "small and short, for 2 CPU cores: 2 x 64 MLPs, 1 step, up to 300 iterations, 2048 validation samples",
        model={"latent_size": 64, "num_layers": 2, "num_steps": 1},
        train=TrainConfig(max_iterations=300, eval_every=25, patience=3, val_samples=2048, predict_batch=1024),
    ),
}


def experiment(model_name: str, preset: str = "quick", **overrides) -> ExperimentConfig:
    """The configuration of ``model_name`` (reference or an ablation) under ``preset``.

    ``overrides`` replace fields of the model or training configuration by name (for tests and experiments;
    a preset's name then no longer describes the run, so the checkpoint records the overrides too).
    """
    if model_name not in ABLATIONS:
        raise ConfigError(f"unknown model {model_name!r}; expected one of {list(MODELS)}")
    if preset not in PRESETS:
        raise ConfigError(f"unknown preset {preset!r}; expected one of {list(PRESETS)}")
    p = PRESETS[preset]
    model_fields = {f.name for f in dataclasses.fields(ModelConfig)}
    train_fields = {f.name for f in dataclasses.fields(TrainConfig)}
    unknown = set(overrides) - model_fields - train_fields
    if unknown:
        raise ConfigError(f"unknown configuration fields {sorted(unknown)}")
    model = ModelConfig(**{**p.model, **ABLATIONS[model_name]})
    model = dataclasses.replace(model, **{k: v for k, v in overrides.items() if k in model_fields})
    train = dataclasses.replace(p.train, **{k: v for k, v in overrides.items() if k in train_fields})
    if model.window < 1 or model.latent_size < 1 or model.num_layers < 1 or model.num_steps < 1:
        raise ConfigError(f"window, latent_size, num_layers and num_steps must be positive: {model}")
    if not 1 <= train.batch_size <= 512:
        raise ConfigError(f"batch_size must be in 1..512 (the paper's maximum), got {train.batch_size}")
    return ExperimentConfig(model_name, preset, model, train)
