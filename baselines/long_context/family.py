"""The long-context model as a model family of :mod:`baselines.registry` (built on the graph network)."""

from __future__ import annotations

from ..experiment import ExperimentConfig
from ..family import TorchFamily
from ..trainer import TrainResult
from . import training
from .agent import LongContextAgent
from .model import LongContextModel, build_model


class LongContextFamily(TorchFamily):
    """:func:`.training.train`, :func:`.training.predict`, :class:`.agent.LongContextAgent`."""

    code = "baselines/long_context"

    def build(self, config: ExperimentConfig) -> LongContextModel:
        return build_model(config)

    def train(self, dataset, fold, config: ExperimentConfig, **kwargs) -> TrainResult:
        return training.train(dataset, fold, config, **kwargs)

    def predict(self, model, dataset, keys, config: ExperimentConfig, **kwargs):
        return training.predict(model, dataset, keys, config, **kwargs)

    def agent(self, model, config: ExperimentConfig, device: str = "cpu") -> LongContextAgent:
        return LongContextAgent(model, config, device=device)


FAMILY = LongContextFamily()
