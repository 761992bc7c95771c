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
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from tqdm.auto import tqdm

from .agents import Agent, check_agent
from .data import Dataset, resolve_dataset
from .env import BimanualActionsEnv
from .predictions import PredictionsError, save_predictions
from .registry import DEFAULT_DATASET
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
        """Save the predictions as one compressed ``.npz`` (:func:`bimanual_bench.predictions.save_predictions`)."""
        return save_predictions(path, self.predictions)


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


__all__ = ["EvaluationResult", "evaluate"]
