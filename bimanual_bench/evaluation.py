"""The evaluation runner: an agent through every test episode of the chosen folds, with per-frame latency.

An *agent* is any object with ``act(observation, info) -> scores [2, 14]`` (row 0 = right hand, row 1 = left
hand): the protocol :class:`~bimanual_bench.agents.Agent`. Optional attributes: ``window`` (frames of temporal
context the agent wants, default 1: the runner makes the environment with that ``window``), ``include_boxes``
(default False), ``context`` (the context nodes its graphs need, e.g. ``("table",)``; default none: the paper's
graphs), ``reset(recording_key)`` (called at every episode start) and ``act_batch(observations, infos) -> [B, 2,
14]`` (a whole episode at once, :class:`~bimanual_bench.agents.BatchAgent`; used with ``batched=True``, it must give
the same scores as ``act``). :func:`evaluate` checks the agent first (:func:`~bimanual_bench.agents.check_agent`).

Latency is the wall time of the agent's call per frame (the environment's own time is not counted); in the batched
path it is the episode's call time divided by its frames. The leaderboard records the online median and p95.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from tqdm.auto import tqdm

from .agents import Agent, check_agent
from .atomic import atomic_write
from .data import Dataset, resolve_dataset
from .env import BimanualActionsEnv, both_hands, check_window
from .graphs import (
    BOX_FEATURE_MODES,
    FEATURE_MODES,
    MIRRORING,
    GraphBatch,
    check_context,
    check_mirroring,
    class_count,
)
from .jsonread import open_regular_file
from .registry import DEFAULT_DATASET
from .scoring.report import PredictionsError
from .splits import FOLDS, check_fold
from .vocab import NUM_ACTIONS


@dataclass(frozen=True)
class EvaluationResult:
    """Scores per test recording (``[T, 2, 14]`` float32) and the agent's per-frame latency in milliseconds."""

    predictions: dict[str, np.ndarray]
    latencies_ms: np.ndarray
    batched: bool

    @property
    def latency_ms_median(self) -> float:
        return float(np.median(self.latencies_ms)) if len(self.latencies_ms) else float("nan")

    @property
    def latency_ms_p95(self) -> float:
        return float(np.percentile(self.latencies_ms, 95)) if len(self.latencies_ms) else float("nan")

    def save(self, path: str | Path) -> Path:
        """Save the predictions as one compressed ``.npz`` (see :func:`save_predictions`)."""
        return save_predictions(path, self.predictions)


def save_predictions(path: str | Path, predictions: dict[str, np.ndarray]) -> Path:
    """Write predictions (key → scores ``[T, 2, 14]``) to a compressed ``.npz``, atomically (a reader never sees a
    partial file; :mod:`bimanual_bench.atomic`; its folder is created); float32 is kept as is."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_write(path) as fh:
        np.savez_compressed(fh, **{k: np.asarray(v, dtype=np.float32) for k, v in predictions.items()})
    return path


def load_predictions(path: str | Path) -> dict[str, np.ndarray]:
    """Read predictions written by :func:`save_predictions`; a damaged file raises :class:`PredictionsError`."""
    path = Path(path)
    try:
        with (
            open_regular_file(path, what="predictions .npz", error=PredictionsError) as fh,
            np.load(fh, allow_pickle=False) as z,
        ):
            names = z.zip.namelist()
            if len(set(names)) != len(names):  # np.load keeps the last of them: submit's rule, refuse
                dup = next(n for n in names if names.count(n) > 1)
                raise PredictionsError(f"{path}: member {dup!r} appears more than once in the archive")
            return {k: z[k] for k in z.files}
    except PredictionsError:
        raise
    except Exception as exc:
        raise PredictionsError(f"{path}: not a readable predictions .npz ({type(exc).__name__}: {exc})") from None


def _folds(folds: Iterable[int]) -> tuple[int, ...]:
    out = tuple(check_fold(f) for f in folds)
    if not out:
        raise PredictionsError("no folds given")
    return out


def evaluate(
    agent: Agent,
    dataset: str | Dataset = DEFAULT_DATASET,
    *,
    folds: Iterable[int] = FOLDS,
    batched: bool = False,
    recordings: Sequence[str] | None = None,
    split: str = "test",
    root: str | None = None,
    progress: bool = True,
    corruption: str | None = None,
    severity: int | None = None,
) -> EvaluationResult:
    """Run ``agent`` through the test episodes of ``folds`` and collect its scores and latency.

    ``batched=True`` hands each whole episode to ``agent.act_batch`` instead of stepping frame by frame. The agent
    is checked against :class:`~bimanual_bench.agents.Agent` (``BatchAgent`` if batched) before anything runs: a
    ``TypeError`` names what is missing.
    ``recordings`` restricts the run to these test recordings of ``folds`` (e.g. to measure the online latency on a
    few episodes); the predictions then cover only them, so score or submit a run over all of them.
    ``split="validation"`` runs the folds' validation recordings instead (a submission's validation scores,
    :func:`bimanual_bench.scoring.recording_scores`); those are no fold's test set, so they are not scored by
    :func:`~bimanual_bench.scoring.score`.
    ``corruption`` and ``severity`` run the test episodes of the robustness track's corrupted version of a v2 id
    (:data:`bimanual_bench.registry.CORRUPTIONS`); score the predictions against the id's labels as usual
    (:func:`bimanual_bench.scoring.robustness.score_cell`).
    """
    settings = check_agent(agent, batched=batched)
    dataset = resolve_dataset(dataset, root=root, corruption=corruption, severity=severity)
    reset = getattr(agent, "reset", None)
    predictions: dict[str, np.ndarray] = {}
    latencies: list[float] = []
    folds = _folds(folds)
    if split not in ("test", "validation"):
        raise PredictionsError(f"split must be 'test' or 'validation', got {split!r}")
    episodes = {f: list(dataset.fold(f).split(split)) for f in folds}
    if recordings is not None:
        wanted = list(dict.fromkeys(recordings))
        known = {k for keys in episodes.values() for k in keys}
        stray = [k for k in wanted if k not in known]
        if stray or not wanted:
            raise PredictionsError(
                f"recordings must be {split} recordings of folds {list(folds)}; "
                f"not among them: {stray[:3] or 'none given'}"
            )
        chosen = set(wanted)
        episodes = {f: [k for k in keys if k in chosen] for f, keys in episodes.items()}
    total = sum(len(keys) for keys in episodes.values())
    bar = tqdm(total=total, desc=f"evaluate {dataset.id}", unit="rec", disable=not progress)
    for fold in folds:
        if not episodes[fold]:
            continue
        env = BimanualActionsEnv(
            dataset,
            fold=fold,
            split=split,
            include_boxes=settings.include_boxes,
            context=settings.context,
            window=settings.window,
        )
        for key in episodes[fold]:
            n = dataset[key].num_frames
            scores = np.empty((n, 2, NUM_ACTIONS), dtype=np.float32)
            if reset is not None:
                reset(key)
            obs, info = env.reset(options={"recording": key})
            if batched:
                observations, infos = [obs], [info]
                zeros = np.zeros((2, NUM_ACTIONS), np.float32)
                for _ in range(n - 1):
                    obs, _, _, _, info = env.step(zeros)
                    observations.append(obs)
                    infos.append(info)
                t0 = time.perf_counter()
                out = np.asarray(agent.act_batch(observations, infos), dtype=np.float32)
                elapsed = (time.perf_counter() - t0) * 1000.0
                if out.shape != scores.shape:
                    raise PredictionsError(f"{key}: act_batch returned shape {out.shape}, expected {scores.shape}")
                scores[:] = out
                latencies.extend([elapsed / n] * n)
            else:
                for t in range(n):
                    t0 = time.perf_counter()
                    action = agent.act(obs, info)
                    latencies.append((time.perf_counter() - t0) * 1000.0)
                    next_obs, _, _, _, next_info = env.step(action)  # validates the action's shape and values
                    scores[t] = action
                    obs, info = next_obs, next_info
            predictions[key] = scores
            bar.update(1)
    bar.close()
    return EvaluationResult(predictions, np.asarray(latencies), batched)


class TorchAgent:
    """Any ``torch.nn.Module`` that maps a batch of graphs to logits ``[num_graphs, 14]`` as an agent of
    :func:`evaluate`, online (``act``) and batched (``act_batch``).

    Both hands of a frame are one batch of two graphs, the observation (right hand) and its mirror image (left
    hand, :func:`bimanual_bench.env.both_hands`), as in the paper and the training samples of
    :class:`bimanual_bench.torch.HandSamples`; ``to_input`` turns that :class:`~bimanual_bench.graphs.GraphBatch`
    into the model's input: :func:`bimanual_bench.torch.graph_tensors` by default (the tensors ``HandSamples``
    batches carry), :func:`bimanual_bench.pyg.to_pyg` for a PyTorch Geometric model, or any callable. ``window``,
    ``context`` and ``features`` say which graphs the model was trained on (the runner makes the environment with
    them; a box feature mode asks it for the boxes); ``mirroring`` is the rule the left hand's view was made by in
    training (:data:`bimanual_bench.graphs.MIRRORINGS`: the mirror image by default). The scores are the softmax
    of the logits, computed without autograd in evaluation mode on ``device``, at most ``chunk`` frames per forward
    pass (memory only). torch is imported when the agent is used, not when this module is.
    """

    def __init__(
        self,
        model,
        *,
        window: int = 10,
        context: Sequence[str] = (),
        features: str = "all",
        to_input: Callable[[GraphBatch], Any] | None = None,
        device: str = "cpu",
        chunk: int = 256,
        mirroring: str = MIRRORING,
    ) -> None:
        self.mirroring = check_mirroring(mirroring)
        if features not in FEATURE_MODES:
            raise ValueError(f"unknown feature mode {features!r}; expected one of {list(FEATURE_MODES)}")
        if chunk < 1:
            raise ValueError(f"chunk must be at least 1 frame, got {chunk}")
        self.window = check_window(window)
        self.context = check_context(context)
        self.features = features
        self.include_boxes = features in BOX_FEATURE_MODES
        self.num_classes = class_count(self.context)
        if to_input is None:
            from .torch import graph_tensors as to_input
        self.to_input = to_input
        self.device, self.chunk = device, chunk
        self.model = model.to(device).eval()

    def _scores(self, observations: Sequence) -> np.ndarray:
        import torch

        batch = both_hands(
            observations,
            features=self.features,
            num_classes=self.num_classes,
            include_boxes=self.include_boxes,
            mirroring=self.mirroring,
        )
        inputs = self.to_input(batch)
        if hasattr(inputs, "to"):
            inputs = inputs.to(self.device)
        with torch.no_grad():
            logits = self.model(inputs)
        if tuple(logits.shape) != (batch.num_graphs, NUM_ACTIONS):
            raise PredictionsError(
                f"{type(self.model).__name__} returned logits of shape {tuple(logits.shape)}, expected "
                f"[{batch.num_graphs}, {NUM_ACTIONS}] (one row per graph: both hands of {len(observations)} frames)"
            )
        scores = torch.softmax(logits.float(), dim=-1).cpu().numpy()
        return scores.reshape(len(observations), 2, NUM_ACTIONS)

    def act_batch(self, observations: Sequence, infos: Sequence[dict]) -> np.ndarray:
        parts = [self._scores(observations[i : i + self.chunk]) for i in range(0, len(observations), self.chunk)]
        return np.concatenate(parts) if parts else np.zeros((0, 2, NUM_ACTIONS), dtype=np.float32)

    def act(self, observation, info: dict) -> np.ndarray:
        return self._scores([observation])[0]
