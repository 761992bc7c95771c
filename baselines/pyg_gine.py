"""``pyg-gine``: a PyTorch Geometric graph network (GINEConv layers with edge attributes, pooled), under the paper's
protocol, built only on the benchmark's adapters (:mod:`bimanual_bench.torch`, :mod:`bimanual_bench.pyg`,
:class:`bimanual_bench.torch.TorchAgent`), as a new user's PyG model would be.

Model (:class:`GINEClassifier`): a linear embedding of the node features, ``num_steps`` ``GINEConv`` layers (each
with an MLP of ``num_layers`` Linear layers of ``latent_size`` units; the 16-wide edge multi-hot projected per
layer), then the sum and the mean of the node states per graph, an MLP read-out and 14 logits. The sizes are the
configuration's ``ModelConfig`` fields (``latent_size``, ``num_layers``; ``num_steps`` = convolution layers).

Training (:func:`train`), the same protocol as the reference: samples of both hands of the fold's training
recordings (the left hand on the mirrored graph), labelled and with edges, 1 in ``keep_one_in`` of *idle* and of
*hold* kept (:class:`~bimanual_bench.torch.HandSamples`; the rule counted over a seeded order of the whole set rather
than per chunk, so every batch holds exactly ``batch_size`` samples instead of at most that many); seeded shuffled
batches; Adam at ``learning_rate``; the mean cross-entropy. Validation: ``val_samples`` fixed samples of the
fold's validation take (take 7 of the training subjects) under the same filters, drawn with the run's seed; every
``eval_every`` iterations its mean cross-entropy is computed, the best state is kept and training stops after
``patience`` checks without a new minimum or at ``max_iterations`` (:class:`baselines.early_stopping.EarlyStopping`).
The test subject's recordings are never read by :func:`train`.

Prediction (:func:`predict`): softmax of the logits for both hands of every frame, edgeless graphs included (the
model pools over the nodes; :class:`~bimanual_bench.torch.TorchAgent`, the online agent, gives the same scores).
"""

from __future__ import annotations

import time

import numpy as np
import torch
from torch import nn
from torch.nn import functional as F

from bimanual_bench.errors import BimanualBenchError
from bimanual_bench.samples import hand_samples
from bimanual_bench.torch import HandSamples, TorchAgent, graph_tensors

from .experiment import ExperimentConfig
from .graph_network.graph_tables import sample_batch, scene_graphs
from .graph_network.model import NUM_ACTIONS
from .trainer import TrainResult, by_recording, start_training, training_stopping


def _pyg():
    try:
        from torch_geometric import nn as pyg_nn

        from bimanual_bench.pyg import to_pyg
    except ImportError:
        raise BimanualBenchError('the pyg-gine baseline needs PyTorch Geometric: pip install -e ".[pyg]"') from None
    return pyg_nn, to_pyg


def _mlp(sizes: list[int]) -> nn.Sequential:
    layers: list[nn.Module] = []
    for a, b in zip(sizes[:-1], sizes[1:]):
        layers += [nn.Linear(a, b), nn.ReLU()]
    return nn.Sequential(*layers)


class GINEClassifier(nn.Module):
    """GINEConv layers over a PyG batch of scene graphs -> logits ``[num_graphs, 14]`` (see the module docstring)."""

    def __init__(self, node_size: int = 16, *, latent_size: int = 64, num_layers: int = 2, num_steps: int = 3) -> None:
        super().__init__()
        pyg_nn, _ = _pyg()
        h = latent_size
        self.embed = nn.Linear(node_size, h)
        self.convs = nn.ModuleList(
            pyg_nn.GINEConv(_mlp([h] * (num_layers + 1)), edge_dim=16, train_eps=True) for _ in range(num_steps)
        )
        self.readout = nn.Sequential(nn.Linear(2 * h, h), nn.ReLU(), nn.Linear(h, NUM_ACTIONS))
        self._pool = (pyg_nn.global_add_pool, pyg_nn.global_mean_pool)

    def forward(self, data) -> torch.Tensor:
        x = self.embed(data.x)
        for conv in self.convs:
            x = conv(x, data.edge_index, data.edge_attr)
        size = data.num_graphs
        pooled = torch.cat([pool(x, data.batch, size=size) for pool in self._pool], dim=1)
        return self.readout(pooled)


def build_model(config: ExperimentConfig) -> GINEClassifier:
    m = config.model
    return GINEClassifier(m.node_size, latent_size=m.latent_size, num_layers=m.num_layers, num_steps=m.num_steps)


def agent(model: GINEClassifier, config: ExperimentConfig, device: str = "cpu") -> TorchAgent:
    """The online agent of a trained model: :class:`~bimanual_bench.torch.TorchAgent` on PyG batches."""
    _, to_pyg = _pyg()
    m = config.model
    return TorchAgent(model, window=m.window, context=m.context, features=m.features, to_input=to_pyg, device=device)


def _samples(dataset, fold, split: str, config: ExperimentConfig, seed) -> HandSamples:
    m, t = config.model, config.train
    return HandSamples(
        dataset,
        fold,
        split,
        window=m.window,
        features=m.features,
        context=m.context,
        subsampled=t.subsampled_actions,
        keep_one_in=t.keep_one_in,
        seed=seed,
    )


@torch.no_grad()
def _loss(model, batches) -> float:
    model.eval()
    total, n = 0.0, 0
    for data in batches:
        total += float(F.cross_entropy(model(data), data.y, reduction="sum"))
        n += int(data.num_graphs)
    model.train()
    return total / max(n, 1)


def train(
    dataset,
    fold,
    config: ExperimentConfig,
    *,
    seed: int,
    device: str | torch.device = "cpu",
    progress: bool = True,
    desc: str = "train",
) -> TrainResult:
    """Train ``config``'s GINE model on ``fold.train``, selecting the state by validation loss on ``fold.validation``
    (``fold``: a :class:`bimanual_bench.splits.Fold`; its test recordings are not read)."""
    _, to_pyg = _pyg()
    model, t0 = start_training(fold, config, build_model, seed=seed, device=device)
    tc = config.train
    optimizer = torch.optim.Adam(model.parameters(), lr=tc.learning_rate)
    train_set = _samples(dataset, fold, "train", config, seed)
    val_set = _samples(dataset, fold, "validation", config, seed + 1)
    if len(train_set) == 0 or len(val_set) == 0:
        raise ValueError(f"fold {fold.fold}: no usable training or validation samples (labelled, with edges)")
    rows = np.random.default_rng([seed, 2]).permutation(len(val_set))[: tc.val_samples]
    val = val_set.samples.take(np.sort(rows))
    val_batches = [
        to_pyg(val_set.collate(val.take(slice(s, s + tc.predict_batch)))).to(device)
        for s in range(0, len(val), tc.predict_batch)
    ]
    stop = training_stopping(model, tc, progress=progress, desc=desc)
    model.train()
    epoch = 0
    while not stop.done:
        whole = len(train_set) > tc.batch_size  # full batches only, unless the whole set is smaller than one
        for batch in train_set.loader(tc.batch_size, seed=seed * 1000 + epoch, drop_last=whole):
            data = to_pyg(batch).to(device)
            loss = F.cross_entropy(model(data), data.y)
            optimizer.zero_grad(set_to_none=True)
            loss.backward()
            optimizer.step()
            if stop.step(float(loss.detach()), int(data.num_graphs)):
                stop.check(_loss(model, val_batches))
            if stop.done:
                break
        epoch += 1
    stop.finish()
    return TrainResult.from_stopping(model, stop, time.perf_counter() - t0)


@torch.no_grad()
def predict(
    model: GINEClassifier,
    dataset,
    keys,
    config: ExperimentConfig,
    *,
    device: str | torch.device = "cpu",
    progress: bool = True,
    desc: str = "predict",
    precision: str = "float32",
) -> dict[str, np.ndarray]:
    """Scores ``[T, 2, 14]`` (softmax) for every frame of ``keys``; the same signature as the graph network's
    ``predict`` (``precision``: only ``float32``)."""
    if precision != "float32":
        raise ValueError(f"pyg-gine predicts in float32 only, got precision {precision!r}")
    _, to_pyg = _pyg()
    model.eval()
    graphs = scene_graphs(dataset, config)
    keys = list(keys)
    samples = hand_samples(dataset, keys)
    scores = np.zeros((len(samples), NUM_ACTIONS), dtype=np.float32)
    chunk = config.train.predict_batch
    for start in range(0, len(samples), chunk):
        part = samples.take(slice(start, start + chunk))
        batch = sample_batch(graphs, part, config)
        data = to_pyg(graph_tensors(batch)).to(device)
        scores[start : start + len(part)] = torch.softmax(model(data), -1).cpu().numpy()
    return by_recording(scores, dataset, keys)
