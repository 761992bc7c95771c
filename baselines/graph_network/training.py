"""Training and prediction: one sample is one hand of one frame, the paper's recipe, early stopping on validation.

Samples: every frame of a split gives a right-hand sample (its windowed scene graph) and a left-hand sample (the
mirrored graph, target = the left hand's action). Training walks seeded random permutations of all samples of the
training recordings in chunks of ``batch_size``; within each chunk, as the paper does, samples without a label and
graphs without edges are dropped, then 2 of every 3 *idle* and 2 of every 3 *hold* samples (the 1st, 4th, 7th …
of each are kept), so a batch holds at most ``batch_size`` samples. Adam; the loss is the mean over the step outputs
of the softmax cross-entropy.

Validation: a fixed set of samples of the validation recordings (take 7 of the training subjects) filtered the same
way, drawn once with the run's seed (all of them, or ``val_samples``). Every ``eval_every`` iterations the last
step's cross-entropy on it is computed; the state with the lowest value is kept and training stops after
``patience`` checks without improvement or at ``max_iterations``. The test subject's recordings are never touched
by :func:`train` — it is given the fold and reads only ``fold.train`` and ``fold.validation``.

Prediction: softmax of the last step's logits for both hands of every frame; a graph without edges gets no
prediction in the original code, i.e. an all-zero score vector (the scorer then ranks *idle* first).

Graphs: the dataset's scene graphs, with the table or head context node where the configuration asks for it
(``table-node``, ``head-node``; :mod:`.graph_tables`).

Batches are built (and their sparse matrices sorted) in one loader thread while the model trains on the previous
one; every random draw happens in that thread in order, so a seed gives the same batches. Results are bit-for-bit
repeatable for the same seed and torch version on **one** torch thread (``--threads 1``); with more threads they
are not (two runs of one seed measured apart: ``docs/performance.md``).
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import torch
from torch.nn import functional as F
from tqdm.auto import tqdm

from bimanual_bench import vocab
from bimanual_bench.graphs import BOX_FEATURE_MODES

# the sample types and the idle/hold rule are the benchmark's (shared with bimanual_bench.torch); re-exported here
from bimanual_bench.samples import LEFT, RIGHT, Samples, hand_samples, keep_one_in, recording_frames  # noqa: F401

from ..experiment import ExperimentConfig
from ..trainer import TrainResult, by_recording, start_training, training_stopping
from .graph_tables import sample_batch, scene_graphs
from .model import NUM_ACTIONS, EncodeProcessDecode, GraphInputs, training_loss
from .split_weights import resolve_precision


def build_model(config: ExperimentConfig) -> EncodeProcessDecode:
    m = config.model
    return EncodeProcessDecode(m.node_size, latent_size=m.latent_size, num_layers=m.num_layers, num_steps=m.num_steps)


def _filtered(graphs, samples: Samples, config: ExperimentConfig):
    """The chunk's batch after the paper's filtering: ``(GraphBatch, keep mask over its graphs, labelled samples)``,
    or ``None`` when nothing is labelled."""
    t = config.train
    samples = samples.take(samples.labels >= 0)
    if len(samples) == 0:
        return None
    batch = sample_batch(graphs, samples, config)
    keep = batch.n_edge > 0
    sub = tuple(vocab.ACTION_ID[a] for a in t.subsampled_actions)
    keep[keep] = keep_one_in(samples.labels[keep], sub, t.keep_one_in)
    return batch, keep, samples


def make_batch(graphs, samples: Samples, config: ExperimentConfig, device="cpu"):
    """The paper's in-batch filtering of a chunk of samples; returns ``(GraphInputs, labels, kept Samples)``.

    Drops unlabelled samples and edgeless graphs, then keeps 1 in ``keep_one_in`` of each subsampled action.
    ``(None, None, empty)`` when nothing is left.
    """
    f = _filtered(graphs, samples, config)
    if f is None:
        return None, None, samples.take(samples.labels >= 0)
    batch, keep, samples = f
    if not keep.any():
        return None, None, samples.take(keep)
    inputs = GraphInputs.from_batch(batch, device, keep=keep)
    kept = samples.take(keep)
    return inputs, torch.from_numpy(kept.labels).to(device), kept


def edge_groups(n_edge: np.ndarray, max_edges: int | None) -> list[np.ndarray]:
    """Consecutive groups of graph indices, each with at most ``max_edges`` edges in all (a larger graph alone);
    one group of everything when ``max_edges`` is None."""
    n_edge = np.asarray(n_edge, dtype=np.int64)
    if max_edges is None or n_edge.sum() <= max_edges:
        return [np.arange(len(n_edge))]
    groups, start, total = [], 0, 0
    for i, n in enumerate(n_edge.tolist()):
        if total and total + n > max_edges:
            groups.append(np.arange(start, i))
            start, total = i, 0
        total += n
    groups.append(np.arange(start, len(n_edge)))
    return groups


def piece_edges(config: ExperimentConfig) -> int | None:
    """The most edges of one pass of ``config``'s model (``train.max_batch_edges``), or None (no limit) for a
    1-step model on symbolic nodes: it evaluates its only edge update once per distinct (pattern, receiver type,
    sender type) triple and holds no per-edge tensor, so pieces would only repeat that work (measured: 2x slower)."""
    if config.model.num_steps == 1 and config.model.features not in BOX_FEATURE_MODES:
        return None
    return config.train.max_batch_edges


def forward_groups(n_edge: np.ndarray, config: ExperimentConfig) -> list[np.ndarray]:
    """Consecutive groups of samples for forward passes without autograd: at most ``train.predict_batch`` samples
    and :func:`piece_edges` edges each (a larger graph alone), so every pass stays in cache-sized tensors."""
    groups, limit, size = [], piece_edges(config), config.train.predict_batch
    for start in range(0, len(n_edge), size):
        groups += [start + g for g in edge_groups(n_edge[start : start + size], limit)]
    return groups


def batch_passes(
    batch, rows: np.ndarray, config: ExperimentConfig, device="cpu"
) -> list[tuple[GraphInputs, np.ndarray]]:
    """The graphs ``rows`` of ``batch`` as passes of at most :func:`piece_edges` edges: ``[(inputs, their rows)]``,
    in order (none for no rows)."""
    passes = []
    for group in edge_groups(batch.n_edge[rows], piece_edges(config)) if len(rows) else []:
        keep = np.zeros(batch.num_graphs, dtype=bool)
        keep[rows[group]] = True
        passes.append((GraphInputs.from_batch(batch, device, keep=keep), rows[group]))
    return passes


def make_pieces(
    graphs, samples: Samples, config: ExperimentConfig, device="cpu"
) -> list[tuple[GraphInputs, torch.Tensor]]:
    """:func:`make_batch`'s batch as pieces of at most :func:`piece_edges` edges (one piece without a limit);
    ``[]`` when nothing is left. The training step adds up the pieces' gradients, weighted by their share of the
    samples: the batch's gradient, with the activation memory of one piece."""
    f = _filtered(graphs, samples, config)
    if f is None or not f[1].any():
        return []
    batch, keep, samples = f
    return [
        (inputs, torch.from_numpy(samples.labels[rows]).to(device))
        for inputs, rows in batch_passes(batch, np.flatnonzero(keep), config, device)
    ]


PREPARED_VALIDATION_EDGES = 2_000_000
"""Validation sets with up to this many edges are kept as prepared batches; larger ones (the ``paper`` preset's,
≈10 million edges, 1.2 GB prepared) are rebuilt batch by batch at each check, which at that model size costs a few
seconds against the check's many minutes of forward passes."""


class ValidationBatches(Sequence):
    """The validation batches ``(GraphInputs, labels)``, prepared once or (large sets) built on each access."""

    def __init__(self, graphs, parts: list[Samples], config: ExperimentConfig, device, prepared: bool) -> None:
        self._graphs, self._parts, self._config, self._device = graphs, parts, config, device
        self._prepared = [self._build(p) for p in parts] if prepared else None

    def _build(self, part: Samples):
        mc = self._config.model
        b = sample_batch(self._graphs, part, self._config)
        inputs = GraphInputs.from_batch(b, self._device).prepare(mc.num_steps, training=False)
        return inputs, torch.from_numpy(part.labels).to(self._device)

    @property
    def prepared(self) -> bool:
        return self._prepared is not None

    def __len__(self) -> int:
        return len(self._parts)

    def __getitem__(self, i):
        if isinstance(i, slice):
            return [self[k] for k in range(*i.indices(len(self)))]
        return self._prepared[i] if self._prepared is not None else self._build(self._parts[i])


def validation_set(dataset, keys, config: ExperimentConfig, rng: np.random.Generator, device="cpu"):
    """The fixed validation batches (:class:`ValidationBatches`) and their sample count.

    All samples of ``keys`` in a seeded random order, through the training filters (unlabelled and edgeless
    dropped, 1 in ``keep_one_in`` idle/hold kept, counted over the whole ordered set), the first ``val_samples``.
    """
    tc, mc = config.train, config.model
    graphs = scene_graphs(dataset, config)
    samples = hand_samples(dataset, keys)
    samples = samples.take(rng.permutation(len(samples)))
    samples = samples.take(samples.labels >= 0)
    sub = tuple(vocab.ACTION_ID[a] for a in tc.subsampled_actions)
    n_edge = np.zeros(len(samples), dtype=np.int64)
    step = 4096
    for start in range(0, len(samples), step):
        part = samples.take(slice(start, start + step))
        # mirroring swaps bits but never clears one, so it cannot change how many edges a graph has
        n_edge[start : start + step] = graphs.batch(part.frames, window=mc.window, features=mc.features).n_edge
        kept = n_edge[: start + step] > 0
        if (
            tc.val_samples is not None
            and keep_one_in(samples.labels[: start + step][kept], sub, tc.keep_one_in).sum() >= tc.val_samples
        ):
            break
    has_edges = n_edge > 0
    samples, n_edge = samples.take(has_edges), n_edge[has_edges]
    keep = keep_one_in(samples.labels, sub, tc.keep_one_in)
    samples, n_edge = samples.take(keep), n_edge[keep]
    if tc.val_samples is not None:
        samples, n_edge = samples.take(slice(0, tc.val_samples)), n_edge[: tc.val_samples]
    parts = [samples.take(group) for group in forward_groups(n_edge, config)]
    prepared = int(n_edge.sum()) <= PREPARED_VALIDATION_EDGES
    return ValidationBatches(graphs, parts, config, device, prepared), len(samples)


@torch.no_grad()
def validation_loss(model, batches) -> float:
    """Mean cross-entropy of the last step over the validation samples."""
    model.eval()
    inference = model.inference()
    total, n = 0.0, 0
    for inputs, labels in batches:
        logits = inference(inputs)[-1]
        total += float(F.cross_entropy(logits, labels, reduction="sum"))
        n += len(labels)
    model.train()
    return total / max(n, 1)


# -- training ---------------------------------------------------------------------------------------------------------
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
    """Train ``config``'s model on ``fold.train``, selecting the state by validation loss on ``fold.validation``.

    ``fold`` is a :class:`bimanual_bench.splits.Fold`; its test recordings are not read.
    """
    model, t0 = start_training(fold, config, build_model, seed=seed, device=device)
    tc = config.train
    # the fused implementation is the same Adam in one kernel (much less per-step overhead than the loop)
    optimizer = torch.optim.Adam(model.parameters(), lr=tc.learning_rate, fused=True)
    sample_rng = np.random.default_rng([seed, 1])
    val_batches, n_val = validation_set(dataset, fold.validation, config, np.random.default_rng([seed, 2]), device)
    if n_val == 0:
        raise ValueError(f"fold {fold.fold}: no usable validation samples (labelled, with edges)")
    graphs = scene_graphs(dataset, config)
    pool = hand_samples(dataset, fold.train)
    state = {"order": sample_rng.permutation(len(pool)), "cursor": 0, "empty": 0}
    steps = config.model.num_steps

    def next_batch():
        """The next usable batch of the epoch walk (runs in the loader thread, so draws stay in order)."""
        while True:
            if state["cursor"] >= len(state["order"]):
                state["order"], state["cursor"] = sample_rng.permutation(len(pool)), 0
            chunk = pool.take(state["order"][state["cursor"] : state["cursor"] + tc.batch_size])
            state["cursor"] += tc.batch_size
            pieces = make_pieces(graphs, chunk, config, device)
            if pieces:
                state["empty"] = 0
                return [(inputs.prepare(steps, training=True), labels) for inputs, labels in pieces]
            state["empty"] += 1
            if state["empty"] > len(pool) // tc.batch_size + 1:  # a whole epoch without a usable sample
                raise ValueError(f"fold {fold.fold}: no training sample is labelled and has edges")

    stop = training_stopping(model, tc, progress=progress, desc=desc)
    model.train()
    with ThreadPoolExecutor(max_workers=1, thread_name_prefix="batches") as loader:
        upcoming = loader.submit(next_batch)
        while not stop.done:
            pieces = upcoming.result()
            if stop.iteration + 1 < tc.max_iterations:
                upcoming = loader.submit(next_batch)  # built while this one trains
            n = sum(len(labels) for _, labels in pieces)
            optimizer.zero_grad(set_to_none=True)
            loss_sum = 0.0
            for inputs, labels in pieces:  # one piece unless the batch has more than max_batch_edges edges
                loss = training_loss(model(inputs), labels) * (len(labels) / n)  # x 1.0 for one piece: exact
                loss.backward()
                loss_sum += float(loss.detach())
                del loss
            optimizer.step()
            if stop.step(loss_sum, n):
                stop.check(validation_loss(model, val_batches))
        upcoming.cancel()
    stop.finish()
    return TrainResult.from_stopping(model, stop, time.perf_counter() - t0)


# -- prediction -------------------------------------------------------------------------------------------------------
@torch.no_grad()
def predict(
    model: EncodeProcessDecode,
    dataset,
    keys,
    config: ExperimentConfig,
    *,
    device: str | torch.device = "cpu",
    progress: bool = True,
    desc: str = "predict",
    precision: str = "float32",
) -> dict[str, np.ndarray]:
    """Scores ``[T, 2, 14]`` (softmax of the last step; all zeros for an edgeless graph) for every frame of ``keys``.

    ``precision``: ``float32`` (the protocol's), or ``bfloat16``/``auto`` for the reduced-precision path.
    """
    model.eval()
    inference = model.inference(resolve_precision(precision))
    graphs = scene_graphs(dataset, config)
    keys = list(keys)
    samples = hand_samples(dataset, keys)
    n = len(samples)
    scores = np.zeros((n, NUM_ACTIONS), dtype=np.float32)
    chunk = config.train.predict_batch
    bar = tqdm(total=n, desc=desc, unit="sample", disable=not progress, leave=False)
    t0 = time.perf_counter()

    def build(start: int):
        """The chunk's graphs with edges, as forward passes of at most :func:`piece_edges` edges:
        ``[(inputs, rows of the chunk)]``."""
        part = samples.take(slice(start, start + chunk))
        b = sample_batch(graphs, part, config)
        passes = batch_passes(b, np.flatnonzero(b.n_edge > 0), config, device)
        return [(inputs.prepare(config.model.num_steps, training=False), rows) for inputs, rows in passes]

    starts = list(range(0, n, chunk))
    with ThreadPoolExecutor(max_workers=1, thread_name_prefix="batches") as loader:
        upcoming = loader.submit(build, starts[0]) if starts else None
        for i, start in enumerate(starts):
            passes = upcoming.result()
            if i + 1 < len(starts):
                upcoming = loader.submit(build, starts[i + 1])
            for inputs, rows in passes:
                scores[start + rows] = torch.softmax(inference(inputs)[-1], dim=-1).cpu().numpy()
            done = min(start + chunk, n)
            bar.update(done - start)
            bar.set_postfix(sps=f"{done / (time.perf_counter() - t0):.0f}")
    bar.close()
    return by_recording(scores, dataset, keys)
