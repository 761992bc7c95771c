"""Training and prediction of the long-context model, under the paper's protocol, in two stages.

1. **Frame encoder**: the graph network of ``config.model`` trained exactly as the paper's models are
   (:func:`baselines.graph_network.train`: samples of both hands of the fold's training recordings, the paper's
   in-batch filtering, early stopping on the validation take), then frozen.
2. **Sequence model**: the frozen encoder embeds every frame of the training and validation recordings, both hands
   (the left hand on the mirrored graph); a GRU is trained over those (recording, hand) sequences
   (:class:`~.model.LongContextModel`).

Stage 2's samples are sequences, so the paper's filters move from the inputs to the loss: every frame stays in the
input (a sequence must stay contiguous; an edgeless frame is embedded like any other), and the loss counts the
frames that are labelled and, of each subsampled action (*idle*, *hold*), the 1st, 4th, 7th … frame along the
(recording, hand) sequence (``keep_one_in`` applied per sequence in time order). A training batch is ``seq_batch``
sequences drawn by seeded random permutations (an epoch walk, as for the frames); a sequence longer than
``seq_max_frames`` is cut to a random window of that length, and a window that does not start at the recording's
first frame leaves its first ``BURN_IN_FRAMES`` out of the loss (the GRU state needs them to settle; at prediction it
starts at frame 0). The loss is the masked cross-entropy, plus ``seq_smoothing`` times MS-TCN's smoothing loss
(:func:`smoothing_loss`, over every pair of consecutive frames) where that weight is not 0. Adam, gradient norm
clipped at 1. Every ``seq_eval_every`` iterations the mean cross-entropy over the validation sequences (whole,
filtered the same way; no smoothing term) is computed; the state with the lowest is kept and training stops after
``seq_patience`` checks without a new minimum or at ``seq_iterations``.

The test subject is never read by :func:`train` (it reads ``fold.train`` and ``fold.validation`` only). Prediction
runs the GRU over each test recording from its first frame: causal, so the scores of frame ``t`` are those the
online agent (:class:`~.agent.LongContextAgent`) gives after seeing frames ``0..t``.

Seeds: stage 1 gets ``seed`` (so with the same configuration it is the same model as the graph network trained
alone with that seed); stage 2's initialisation draws from torch's generator seeded from ``SeedSequence([seed, 3])``
(the global state is restored afterwards) and its batches from ``numpy.random.default_rng([seed, 4])``.
"""

from __future__ import annotations

import time
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import torch
from torch.nn import functional as F
from tqdm.auto import tqdm

from baselines.early_stopping import EarlyStopping
from baselines.experiment import ExperimentConfig
from baselines.graph_network.graph_tables import sample_batch, scene_graphs
from baselines.graph_network.model import GraphInputs
from baselines.graph_network.training import hand_samples, keep_one_in
from baselines.graph_network.training import train as train_frames
from baselines.trainer import TrainResult, by_recording
from bimanual_bench import vocab
from bimanual_bench.splits import check_disjoint

from .model import LongContextModel, build_model

BURN_IN_FRAMES = 30
"""Frames at the start of a training window that starts mid-recording whose loss is not counted."""


# -- frame embeddings ---------------------------------------------------------------------------------------------
@torch.no_grad()
def frame_embeddings(
    model: LongContextModel,
    dataset,
    keys,
    config: ExperimentConfig,
    *,
    device: str | torch.device = "cpu",
    progress: bool = False,
    desc: str = "embed",
    dtype: torch.dtype | None = None,
) -> dict[str, torch.Tensor]:
    """``key -> float32 [T, 2, E]``: the frozen encoder's embedding of every frame of ``keys``, both hands (the left
    hand on the mirrored graph), on ``device`` (``dtype``: see :meth:`LongContextModel.embed`)."""
    model.eval()
    graphs = scene_graphs(dataset, config)
    keys = list(keys)
    samples = hand_samples(dataset, keys)  # all right-hand samples, then all left-hand ones
    n = len(samples)
    out = torch.zeros((n, model.embedding_size), dtype=torch.float32, device=device)
    chunk = config.train.predict_batch
    starts = list(range(0, n, chunk))

    def build(start: int):
        part = samples.take(slice(start, start + chunk))
        b = sample_batch(graphs, part, config)
        return GraphInputs.from_batch(b, device).prepare(config.model.num_steps, training=False)

    bar = tqdm(total=n, desc=desc, unit="sample", disable=not progress, leave=False)
    with ThreadPoolExecutor(max_workers=1, thread_name_prefix="batches") as loader:
        upcoming = loader.submit(build, starts[0]) if starts else None
        for i, start in enumerate(starts):
            inputs = upcoming.result()
            if i + 1 < len(starts):
                upcoming = loader.submit(build, starts[i + 1])
            out[start : start + inputs.num_graphs] = model.embed(inputs, dtype)
            bar.update(inputs.num_graphs)
    bar.close()
    return by_recording(out, dataset, keys)


def _loss_mask(labels: np.ndarray, config: ExperimentConfig) -> np.ndarray:
    """Frames of one sequence that count in the loss: labelled, and 1 in ``keep_one_in`` of each subsampled action."""
    sub = tuple(vocab.ACTION_ID[a] for a in config.train.subsampled_actions)
    return (labels >= 0) & keep_one_in(labels, sub, config.train.keep_one_in)


class _Sequences:
    """The (recording, hand) sequences of some recordings: embeddings, targets and loss masks."""

    def __init__(self, embeddings: dict[str, torch.Tensor], dataset, config: ExperimentConfig) -> None:
        self.inputs, self.targets, self.masks = [], [], []
        for key, emb in embeddings.items():
            labels = dataset.labels(key)
            for hand in (0, 1):
                self.inputs.append(emb[:, hand])
                self.targets.append(torch.from_numpy(np.maximum(labels[hand], 0).astype(np.int64)))
                self.masks.append(torch.from_numpy(_loss_mask(labels[hand], config)))

    def __len__(self) -> int:
        return len(self.inputs)

    def batch(self, index, windows=None, device="cpu"):
        """Time-major padded ``(inputs [L, B, E], targets [L, B], mask [L, B])``; ``windows``: (start, length)."""
        parts = []
        for b, i in enumerate(index):
            start, length = (0, len(self.inputs[i])) if windows is None else windows[b]
            mask = self.masks[i][start : start + length].clone()
            if start > 0:
                mask[:BURN_IN_FRAMES] = False
            parts.append((self.inputs[i][start : start + length], self.targets[i][start : start + length], mask))
        size = max(len(p[0]) for p in parts)
        emb = parts[0][0]
        x = emb.new_zeros((size, len(parts), emb.shape[-1]))
        y = torch.zeros((size, len(parts)), dtype=torch.int64)
        m = torch.zeros((size, len(parts)), dtype=torch.bool)
        present = torch.zeros((size, len(parts)), dtype=torch.bool)
        for b, (xi, yi, mi) in enumerate(parts):
            x[: len(xi), b], y[: len(yi), b], m[: len(mi), b] = xi, yi, mi
            present[: len(xi), b] = True
        return x.to(device), y.to(device), m.to(device), present.to(device)


def _masked_ce(logits: torch.Tensor, targets: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    ce = F.cross_entropy(logits.reshape(-1, logits.shape[-1]), targets.reshape(-1), reduction="none")
    return ce[mask.reshape(-1)].mean()


def smoothing_loss(logits: torch.Tensor, present: torch.Tensor, tau: float = 4.0) -> torch.Tensor:
    """MS-TCN's smoothing loss: the mean over consecutive frame pairs (both present) of the squared change of the
    log-probabilities, each term truncated at ``tau²``, the earlier frame detached (Farha & Gall 2019)."""
    logp = F.log_softmax(logits, dim=-1)
    change = (logp[1:] - logp[:-1].detach()) ** 2
    pairs = present[1:] & present[:-1]
    return change.clamp(max=tau * tau).mean(dim=-1)[pairs].mean()


def _train_sequence(model, train_seqs: _Sequences, val_batch, s, rng, device, progress: bool, desc: str):
    """Stage 2: the GRU trained on the frozen encoder's embeddings of ``train_seqs`` until its stopping rule, with
    ``rng``'s windows and batches; the finished :class:`~baselines.early_stopping.EarlyStopping` (best state
    loaded)."""
    params = [p for p in model.parameters() if p.requires_grad]
    optimizer = torch.optim.Adam(params, lr=s.seq_learning_rate)

    @torch.no_grad()
    def validate() -> float:
        model.eval()
        logits, _ = model(val_batch[0])
        model.train()
        return float(_masked_ce(logits, val_batch[1], val_batch[2]))

    lengths = np.array([len(x) for x in train_seqs.inputs])
    order, cursor = rng.permutation(len(train_seqs)), 0
    stop = EarlyStopping(
        model,
        patience=s.seq_patience,
        max_iterations=s.seq_iterations,
        eval_every=s.seq_eval_every,
        progress=progress,
        desc=f"{desc} sequence",
        tags={"stage": "sequence"},
    )
    stop.start(validate())
    while not stop.done:
        if cursor >= len(order):
            order, cursor = rng.permutation(len(train_seqs)), 0
        index = order[cursor : cursor + s.seq_batch]
        cursor += s.seq_batch
        windows = []
        for i in index:
            length = min(int(lengths[i]), s.seq_max_frames)
            windows.append((int(rng.integers(0, lengths[i] - length + 1)), length))
        x, y, m, present = train_seqs.batch(index, windows, device)
        if not bool(m.any()):
            continue
        logits, _ = model(x)
        loss = _masked_ce(logits, y, m)
        if s.seq_smoothing:
            loss = loss + s.seq_smoothing * smoothing_loss(logits, present)
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(params, 1.0)
        optimizer.step()
        if stop.step(float(loss.detach()), int(m.sum())):
            stop.check(validate())
    stop.finish()
    return stop


# -- training -----------------------------------------------------------------------------------------------------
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
    """Train the long-context model on ``fold.train``, selecting states by validation loss on ``fold.validation``.

    Same signature and result type as :func:`baselines.graph_network.train` (``result.model`` is a
    :class:`~.model.LongContextModel`; ``history`` holds both stages' checks, tagged by ``"stage"``).
    """
    if config.sequence is None:
        raise ValueError(f"{config.model_name!r} has no sequence configuration; use baselines.graph_network.train")
    check_disjoint(fold)
    t0 = time.perf_counter()
    s = config.sequence

    # stage 1: the frame encoder, by the paper's recipe
    frames = train_frames(dataset, fold, config, seed=seed, device=device, progress=progress, desc=f"{desc} frames")
    with torch.random.fork_rng(devices=[]):  # the GRU's initialisation from its own seed, global state untouched
        torch.manual_seed(int(np.random.SeedSequence([seed, 3]).generate_state(1)[0]))
        model = build_model(config)
    model.load_frame_model(frames.model)
    model.to(device)

    # stage 2: the GRU on the frozen encoder's embeddings
    emb = frame_embeddings(model, dataset, fold.train, config, device=device, progress=progress, desc=f"{desc} embed")
    train_seqs = _Sequences(emb, dataset, config)
    val_emb = frame_embeddings(model, dataset, fold.validation, config, device=device)
    val_seqs = _Sequences(val_emb, dataset, config)
    val_batch = val_seqs.batch(range(len(val_seqs)), device=device)
    if not bool(val_batch[2].any()):
        raise ValueError(f"fold {fold.fold}: no usable validation frames (labelled)")
    stop = _train_sequence(model, train_seqs, val_batch, s, np.random.default_rng([seed, 4]), device, progress, desc)
    return TrainResult(
        model,
        stop.best_iteration,
        stop.best_loss,
        frames.iterations + stop.iteration,
        frames.samples_seen + stop.samples_seen,
        time.perf_counter() - t0,
        stop.stopped_early,
        [{"stage": "frames", **h} for h in frames.history] + stop.history,
    )


# -- prediction ---------------------------------------------------------------------------------------------------
@torch.no_grad()
def predict(
    model: LongContextModel,
    dataset,
    keys,
    config: ExperimentConfig,
    *,
    device: str | torch.device = "cpu",
    progress: bool = True,
    desc: str = "predict",
    precision: str = "float32",
) -> dict[str, np.ndarray]:
    """Scores ``[T, 2, 14]`` (softmax) for every frame of ``keys``: the GRU run over each recording from frame 0.

    Same signature and result as :func:`baselines.graph_network.predict`. Every frame gets a prediction (edgeless
    frames included: the GRU carries the context). ``precision`` other than ``float32`` runs the frame encoder on the
    graph network's reduced-precision path (where the installed graph network has one); the GRU stays float32.
    """
    model.eval()
    keys = list(keys)
    dtype = None
    if precision != "float32":
        from baselines.graph_network.split_weights import resolve_precision

        dtype = resolve_precision(precision)
    embeddings = frame_embeddings(
        model, dataset, keys, config, device=device, progress=progress, desc=desc, dtype=dtype
    )
    out = {}
    for key in keys:
        logits, _ = model(embeddings[key])  # [T, 2, E] is time-major with the two hands as the batch
        out[key] = torch.softmax(logits, dim=-1).float().cpu().numpy()
    return out
