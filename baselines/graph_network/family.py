"""The graph network as a model family of :mod:`baselines.registry`: the reference, the paper's ablations and the
context-node models are configurations of it."""

from __future__ import annotations

from ..experiment import ExperimentConfig
from ..family import TorchFamily
from . import training
from .agent import GraphNetworkAgent
from .model import EncodeProcessDecode


class GraphNetworkFamily(TorchFamily):
    """:func:`.training.train`, :func:`.training.predict`, :class:`.agent.GraphNetworkAgent`."""

    code = "baselines/graph_network"

    def build(self, config: ExperimentConfig) -> EncodeProcessDecode:
        return training.build_model(config)

    def train(self, dataset, fold, config: ExperimentConfig, **kwargs) -> training.TrainResult:
        return training.train(dataset, fold, config, **kwargs)

    def predict(self, model, dataset, keys, config: ExperimentConfig, **kwargs):
        return training.predict(model, dataset, keys, config, **kwargs)

    def agent(self, model, config: ExperimentConfig, device: str = "cpu") -> GraphNetworkAgent:
        return GraphNetworkAgent(model, config, device=device)


FAMILY = GraphNetworkFamily()
