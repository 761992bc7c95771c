"""What a model family implements to be run by ``reproduce``, ``submit``, ``study`` and ``robustness``.

A *family* is the code of one kind of model (the graph network, the long-context model, the GINE model, or a
baseline of your own); a *baseline* is one named configuration of a family (:class:`baselines.registry.BaselineSpec`).
The commands never ask which family a model is: they call these methods of its spec's family.

:class:`ModelFamily` is the protocol of the families trained per (model, fold) pair by ``reproduce``; a family whose
models are trained inside ``submit`` from the training recordings alone (the per-frame ``template`` and ``logistic``)
implements :class:`FrameFamily` instead. :class:`TorchFamily` gives a torch family its checkpoint loader;
:class:`ModuleFamily` makes a family of one module's ``build_model`` / ``train`` / ``predict`` (the graph network, the
long-context model, pyg-gine), :class:`AgentClassFamily` one of an agent class with ``fit`` (template, logistic).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType
from typing import Any, Protocol, runtime_checkable

import numpy as np
import torch

from .experiment import ExperimentConfig


@runtime_checkable
class ModelFamily(Protocol):
    """Build, train, predict, run online and load the checkpoints of one family's models.

    ``train`` reads ``fold.train`` and ``fold.validation`` only and returns a :class:`baselines.trainer.TrainResult`
    (its ``model`` is what ``predict``, ``agent`` and the checkpoint hold); ``predict`` gives scores ``[T, 2, 14]``
    for every frame of ``keys``; ``agent`` is the online agent of :func:`bimanual_bench.evaluate`; ``load`` reads a
    checkpoint folder written by ``reproduce`` (:func:`baselines.graph_network.save_checkpoint`).
    """

    code: str
    """The family's code path in the repository (a leaderboard entry's ``code`` field)."""

    def build(self, config: ExperimentConfig) -> torch.nn.Module: ...

    def train(
        self, dataset, fold, config: ExperimentConfig, *, seed: int, device: str, progress: bool, desc: str
    ) -> Any: ...

    def predict(
        self, model, dataset, keys: Sequence[str], config: ExperimentConfig, *, device: str, progress: bool, **kw
    ) -> dict[str, np.ndarray]: ...

    def agent(self, model, config: ExperimentConfig, device: str = "cpu") -> Any: ...

    def load(self, directory: str | Path, **expected) -> tuple[torch.nn.Module, dict]: ...


class TorchFamily:
    """A torch family's checkpoint: ``weights.pt`` + ``checkpoint.json`` (the graph network's format), loaded into
    the family's own :meth:`build` after every check of :func:`baselines.graph_network.load_checkpoint`."""

    code = ""

    def build(self, config: ExperimentConfig) -> torch.nn.Module:
        raise NotImplementedError

    def load(self, directory: str | Path, **expected) -> tuple[torch.nn.Module, dict]:
        from .graph_network.checkpoint import load_checkpoint

        return load_checkpoint(directory, build=self.build, **expected)


class ModuleFamily(TorchFamily):
    """A torch family whose ``build_model``, ``train`` and ``predict`` are functions of one module (looked up at
    each call, so a test's monkeypatch of the module applies), with ``agent(model, config, device=...)``."""

    def __init__(self, module: ModuleType, code: str, agent: Callable) -> None:
        self.module, self.code, self._agent = module, code, agent

    def __repr__(self) -> str:
        return f"ModuleFamily({self.module.__name__})"

    def build(self, config: ExperimentConfig) -> torch.nn.Module:
        return self.module.build_model(config)

    def train(self, dataset, fold, config: ExperimentConfig, **kwargs):
        return self.module.train(dataset, fold, config, **kwargs)

    def predict(self, model, dataset, keys, config: ExperimentConfig, **kwargs) -> dict[str, np.ndarray]:
        return self.module.predict(model, dataset, keys, config, **kwargs)

    def agent(self, model, config: ExperimentConfig, device: str = "cpu"):
        return self._agent(model, config, device=device)


@runtime_checkable
class FrameFamily(Protocol):
    """A per-frame baseline trained inside ``submit`` (and ``robustness``) from a fold's training recordings.

    ``fit`` returns an agent of :func:`bimanual_bench.evaluate` that also has ``predict(dataset, keys)`` (batched
    scores of every frame); ``parameters`` counts a fitted agent's parameters; ``command`` is the
    ``bimanual-bench-baselines`` sub-command that trains the same models.
    """

    code: str
    command: str

    def fit(self, dataset, keys: Sequence[str], *, seed: int) -> Any: ...

    def parameters(self, agent) -> int: ...


@dataclass
class AgentClassFamily:
    """A :class:`FrameFamily` of an agent class with ``fit(dataset, keys, *, seed)`` (the template, logistic);
    ``count`` gives a fitted agent's parameter count."""

    agent_class: type
    code: str
    command: str
    count: Callable[[Any], int]

    def fit(self, dataset, keys: Sequence[str], *, seed: int):
        return self.agent_class.fit(dataset, keys, seed=seed)

    def parameters(self, agent) -> int:
        return self.count(agent)
