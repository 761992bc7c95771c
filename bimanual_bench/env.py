"""The Gymnasium environment: one episode = one recording, one step = one frame, both hands scored per step."""

from __future__ import annotations

import math
import operator
from collections.abc import Mapping
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from . import vocab
from .context_boxes import context_provider
from .data import Dataset, resolve_dataset
from .graphs import (
    INSTANCE_BOX_FEATURES,
    MIRRORING,
    NODE_CLASSES,
    WINDOW,
    GraphBatch,
    GraphInstance,
    GraphInstances,
    SceneGraphs,
    check_context,
    check_mirroring,
    class_count,
    mirror_boxes,
)
from .registry import DEFAULT_DATASET
from .splits import SPLITS, SplitError, check_fold
from .vocab import NUM_ACTIONS

NUM_CLASSES = len(vocab.OBJECTS)
BOX_FEATURES = INSTANCE_BOX_FEATURES  # x0, x1, y0, y1, z0, z1 in metres, then 1 where the box is finite (else 0)


def _graph_space(include_boxes: bool, num_classes: int = NUM_CLASSES) -> spaces.Graph:
    width = num_classes + (BOX_FEATURES if include_boxes else 0)
    low = np.zeros(width, np.float32)
    high = np.ones(width, np.float32)
    if include_boxes:
        low[num_classes : num_classes + 6], high[num_classes : num_classes + 6] = -np.inf, np.inf
    return spaces.Graph(
        node_space=spaces.Box(low, high, dtype=np.float32),
        edge_space=spaces.Box(0.0, 1.0, (vocab.NUM_EDGE_FEATURES,), dtype=np.float32),
    )


MAX_WINDOW = 3000
"""The most frames a window may hold (100 s at 30 fps, longer than any recording): a window's buffers grow with it
(``window=100000`` took 1.5 GB on the mini dataset)."""


def check_window(window: int) -> int:
    """``window`` as an int of 1 to :data:`MAX_WINDOW` frames; ``TypeError``/``ValueError`` saying what was expected."""
    try:
        frames = operator.index(window)
    except TypeError:
        raise TypeError(f"window must be a whole number of frames, got {window!r}") from None
    if frames < 1:
        raise ValueError(f"window must be at least 1 frame, got {frames}")
    if frames > MAX_WINDOW:
        raise ValueError(f"window must be at most {MAX_WINDOW} frames, got {frames}")
    return frames


class _Episode:
    """What a step needs of the current recording, looked up once per reset."""

    def __init__(self, rec, reveal_labels: bool, context: tuple[str, ...] = ()) -> None:
        self.key = rec.key
        self.fps = rec.fps
        self.num_frames = rec.num_frames
        self.labels = rec.labels.astype(np.int64) if reveal_labels else None
        self.label_rows = self.labels.T.tolist() if reveal_labels else None
        self.names = rec.instance_names
        self.ids = rec.instance_ids.tolist()
        self.offsets = rec.frame_offsets.tolist()
        self.context = list(context)

    def frame_names(self, t: int) -> list[str]:
        names = self.names
        return [names[i] for i in self.ids[self.offsets[t] : self.offsets[t + 1]]] + self.context


class BimanualActionsEnv(gym.Env):
    """Bimanual action recognition on the KIT Bimanual Actions dataset (real or simulated), frame by frame.

    ## Description

    One episode is one recording of a subject performing a kitchen or workshop task with both hands. At every step
    the agent sees the scene graph of the current frame (the objects and hands tracked in it and the spatial
    relations between them) and answers with scores for the 14 actions of each hand. The benchmark implements
    Dreher, Wächter and Asfour, *Learning Object-Action Relations from Bimanual Human Demonstration Using Graph
    Networks* (RA-L 2020).

    ## Action Space

    ``Box(-inf, inf, (2, 14), float32)``: row 0 scores the subject's right hand, row 1 the left hand; higher = more
    likely. Top-1 and top-3 predictions follow from the scores (the top-1 tie goes to the lower action id; a tie
    across the third and fourth place gives no top-3 credit: :mod:`bimanual_bench.scoring.framewise`).

    ## Observation Space

    ``Graph``: one node per tracked instance of the frame (hands included) with the one-hot of its 16 classes
    (``vocab.OBJECTS``), optionally followed by its 3D box in metres and a validity flag (``include_boxes=True``);
    with ``context`` (``("table",)``, ``("head",)`` or both; off by default) every frame also has those context
    nodes after its instances, and the class one-hot is 18 wide (``graphs.NODE_CLASSES``: table 16, head 17);
    one edge subject → object per ordered pair with at least one relation, multi-hot over the 15 relations and the
    temporal bit (``vocab.RELATIONS``, ``vocab.TEMPORAL``); ``edge_links`` hold (subject, object) node indices
    (:data:`bimanual_bench.graphs.GraphInstance`). With ``window=k`` (the paper's is 10; default 1, the current frame
    alone) the observation is the frames ``t - k + 1 .. t`` (fewer at the start) as one disjoint-union graph, oldest
    first, with temporal edges linking each instance to itself one frame earlier (current → past). Use
    :class:`~bimanual_bench.wrappers.Mirror` for the left hand's view. ``info`` holds the recording key, the frame
    index, the fps and the node instance names.

    ## Rewards

    On the ``train`` and ``validation`` splits: the number of hands (0, 1 or 2) whose top-1 action equals the label
    of the frame just scored; the labels (−1 = unlabelled) are in ``info["labels"]`` after the step. On the
    ``test`` split labels are never revealed during an episode: the reward is always 0 and ``info`` holds no labels;
    scores come only from the official scorer (:func:`bimanual_bench.evaluate`, :func:`bimanual_bench.scoring.score`).

    ## Starting State

    ``reset(options={"recording": key})`` starts the recording ``key`` of the split (any other option key is an
    error, not ignored); without it the split's
    recordings are visited in their fixed dataset order, one per episode, cycling; a seeded reset restarts that order.
    The first observation is frame 0. The seed also seeds ``np_random``; the environment itself is deterministic.

    ## Episode End

    The episode terminates after the step that scores the recording's last frame. It is never truncated.

    ## Arguments

    ``gymnasium.make("BimanualBench/BimacsSim-v2", fold=1, split="test", window=10, include_boxes=False)``; the
    real dataset ``BimanualBench/Bimacs-v1`` also needs ``root=<KIT folder>`` (also for its context nodes).
    ``dataset`` may also be a loaded :class:`~bimanual_bench.data.Dataset`. ``window`` is the temporal window in
    frames (default 1). ``context=("table", "head")`` adds the context nodes (:mod:`bimanual_bench.graphs`; the
    paper's future work). ``corruption`` and ``severity`` (the robustness track,
    :data:`bimanual_bench.registry.CORRUPTIONS`) serve a v2 id's recordings with that failure of perception
    raised; labels and keys stay the id's. All are fixed for the environment's life: each recording's observations
    are built once, as one flat batch (:meth:`~bimanual_bench.graphs.GraphBatch.instances`).

    ## Version History

    * v2: ``BimacsSim-v2`` and ``BimacsSimMini-v2`` serve ``bimacs-sim-v2`` (the simulator's perception as the
      real pipeline's: stage 2's geometry and noise calibrated to the paper's tables), the default.
    * v1: first release (datasets ``bimacs-sim-v1``, ``bimacs-sim-mini-v1``, ``bimacs-v1``; fixed
      leave-one-subject-out folds). The simulated v1 ids are superseded by v2 and keep working unchanged.
    """

    metadata = {"render_modes": []}

    def __init__(
        self,
        dataset: str | Dataset = DEFAULT_DATASET,
        *,
        fold: int = 1,
        split: str = "test",
        root: str | None = None,
        include_boxes: bool = False,
        context: tuple[str, ...] | list[str] = (),
        window: int = WINDOW,
        corruption: str | None = None,
        severity: int | None = None,
    ) -> None:
        if split not in SPLITS:
            raise SplitError(f"unknown split {split!r}; expected one of {list(SPLITS)}")
        self._window = check_window(window)
        if not isinstance(include_boxes, bool | np.bool_):  # 'no' is truthy: it turned the boxes on
            raise TypeError(f"include_boxes must be True or False, got {include_boxes!r}")
        self.dataset = resolve_dataset(dataset, root=root, corruption=corruption, severity=severity)
        self.fold = check_fold(fold)
        self.split = split
        self.root = root if root is not None else self.dataset.root  # the KIT folder, if any
        self.include_boxes = bool(include_boxes)
        self.context = check_context(context)
        self._context_boxes = None
        if self.context:
            self._context_boxes = context_provider(self.dataset, self.context, root=root)
        self.keys = self.dataset.fold(fold).split(split)
        if not self.keys:
            raise SplitError(f"{self.dataset.id}: fold {fold} has no {split} recordings")
        self.observation_space = _graph_space(include_boxes, class_count(self.context))
        self.action_space = spaces.Box(-np.inf, np.inf, (2, NUM_ACTIONS), dtype=np.float32)
        self._episode = 0
        self._key: str | None = None
        self._t = 0
        self._cache: dict[str, GraphInstances] = {}
        self._ep: _Episode | None = None
        self._graphs: GraphInstances | None = None  # the current episode's

    @property
    def window(self) -> int:
        """The temporal window in frames (the ``window`` argument; 1 = the current frame only)."""
        return self._window

    # -- the episode's data ---------------------------------------------------------------------------------------
    def episode_graphs(self) -> GraphInstances:
        """The current recording's observations, frame by frame (built once per recording, as one flat batch)."""
        if self._key is None:
            raise RuntimeError("call reset() first")
        if self._key not in self._cache:
            self._cache = {}  # one recording at a time
            rec = self.dataset[self._key]
            graphs = SceneGraphs([rec], context=self.context, context_boxes=self._context_boxes)
            batch = graphs.batch(np.arange(rec.num_frames), window=self._window, boxes=self.include_boxes)
            self._cache[self._key] = batch.instances(include_boxes=self.include_boxes)
        return self._cache[self._key]

    def _info(self) -> dict[str, Any]:
        ep = self._ep
        return {
            "recording": ep.key,
            "frame": self._t,
            "fps": ep.fps,
            "instance_ids": ep.frame_names(self._t),
        }

    def current_observation(self) -> GraphInstance:
        if self._graphs is None:
            self._graphs = self.episode_graphs()
        return self._graphs[self._t]

    # -- Gymnasium API ----------------------------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if seed is not None:
            self._episode = 0  # a seeded reset restarts the fixed visiting order
        key = _reset_options(options).get("recording")
        if key is None:
            key = self.keys[self._episode % len(self.keys)]
            self._episode += 1
        elif key not in self.keys:
            raise SplitError(f"{self.dataset.id}: recording {key!r} is not in fold {self.fold}'s {self.split} split")
        if self._ep is None or self._ep.key != key:
            rec = self.dataset[key]
            self._ep = _Episode(
                rec, reveal_labels=self.split != "test" and rec.labels is not None, context=self.context
            )
        self._key, self._t = key, 0
        self._graphs = None
        return self.current_observation(), self._info()

    def step(self, action):
        if self._key is None:
            raise RuntimeError("call reset() before step()")
        ep = self._ep
        scored = self._t
        if scored >= ep.num_frames:
            raise RuntimeError(f"{self._key}: the episode has ended; call reset()")
        raw = np.asarray(action)
        if raw.dtype.kind not in "biuf":  # a complex part or text would be dropped or parsed silently
            raise ValueError(
                f"{self._key}, frame {scored}: the action must be real-valued scores, got dtype {raw.dtype}"
            )
        scores = raw.astype(np.float32, copy=False)
        # finite scores <=> a finite float64 sum (NaN and inf propagate; 28 float32 values cannot overflow it)
        if scores.shape != (2, NUM_ACTIONS) or not math.isfinite(scores.sum(dtype=np.float64)):
            raise ValueError(
                f"{self._key}, frame {scored}: the action must be finite scores of shape (2, {NUM_ACTIONS}) "
                f"(right hand, left hand), got shape {scores.shape}"
            )
        reward = 0.0
        labels = None
        if ep.labels is not None:
            labels = ep.labels[:, scored].copy()
            right, left = ep.label_rows[scored]
            best_right, best_left = scores.argmax(axis=1).tolist()
            reward = float((right >= 0 and best_right == right) + (left >= 0 and best_left == left))
        terminated = scored + 1 >= ep.num_frames
        if not terminated:
            self._t = scored + 1
        info = self._info()
        info["scored_frame"] = scored
        if labels is not None:
            info["labels"] = labels
        obs = self.current_observation()
        if terminated:
            self._t = ep.num_frames  # no further step
            info["frame"] = scored
        return obs, reward, terminated, False, info


RESET_OPTIONS: tuple[str, ...] = ("recording",)
"""The keys ``reset(options=...)`` accepts."""


def _reset_options(options: Any) -> dict:
    """``options`` of ``reset`` checked: None or a dict of :data:`RESET_OPTIONS` keys (never silently ignored)."""
    if options is None:
        return {}
    if not isinstance(options, Mapping):
        raise TypeError(
            f"reset(options=...) must be a dict such as {{'recording': key}} or None, got {type(options).__name__}"
        )
    unknown = [k for k in options if k not in RESET_OPTIONS]
    if unknown:
        raise ValueError(
            f"unknown reset option(s) {unknown}; accepted: {list(RESET_OPTIONS)} (the fold, split, boxes and context "
            "are arguments of the environment: gymnasium.make(id, fold=..., split=...))"
        )
    return dict(options)


# the columns that move under mirroring: column c's values go to column MIRROR[c]
_NODE_FROM = [c for c, m in enumerate(vocab.MIRROR_OBJECT) if c != m]
_NODE_TO = [vocab.MIRROR_OBJECT[c] for c in _NODE_FROM]
_EDGE_FROM = [r for r, m in enumerate(vocab.MIRROR_EDGE) if r != m]
_EDGE_TO = [vocab.MIRROR_EDGE[r] for r in _EDGE_FROM]


_CLASS_WIDTHS = (NUM_CLASSES, len(NODE_CLASSES))  # the class one-hot without / with context nodes


def mirror_observation(obs: GraphInstance, *, mirroring: str = MIRRORING) -> GraphInstance:
    """The left hand's view of an observation, as :meth:`SceneGraphs.batch(..., mirror=True)
    <bimanual_bench.graphs.SceneGraphs.batch>` gives it: hand one-hots and the *left of*/*right of* bits swap
    (:data:`vocab.MIRROR_OBJECT`, :data:`vocab.MIRROR_EDGE`) and, under ``mirroring="mirror-image"`` (the default;
    :data:`bimanual_bench.graphs.MIRRORINGS`), the boxes of an observation with boxes (``include_boxes``, told by
    the node width: 16 or 18 class columns plus 7) are mirrored too (:func:`bimanual_bench.graphs.mirror_boxes`;
    rows without a valid box stay zero). ``"lateral-bits"`` is v1's rule: boxes unchanged."""
    check_mirroring(mirroring)
    width = obs.nodes.shape[1] if obs.nodes.ndim == 2 else -1
    if width not in _CLASS_WIDTHS and width - INSTANCE_BOX_FEATURES not in _CLASS_WIDTHS:
        raise ValueError(
            f"observation nodes: {width} columns, expected the {list(_CLASS_WIDTHS)}-class one-hot, optionally "
            f"followed by the {INSTANCE_BOX_FEATURES} box columns"
        )
    nodes = obs.nodes.copy()
    nodes[:, _NODE_TO] = obs.nodes[:, _NODE_FROM]
    if mirroring == "mirror-image" and width not in _CLASS_WIDTHS:
        c = width - INSTANCE_BOX_FEATURES
        valid = obs.nodes[:, c + 6] > 0
        nodes[valid, c : c + 6] = mirror_boxes(obs.nodes[valid, c : c + 6])
    edges = obs.edges.copy()
    edges[:, _EDGE_TO] = obs.edges[:, _EDGE_FROM]
    return GraphInstance(nodes, edges, obs.edge_links)


def both_hands(observations, *, mirroring: str = MIRRORING, **layout) -> GraphBatch:
    """The batch of both hands' views of each observation: the observation (right hand), then its mirror image
    (left hand, ``mirrored``; :func:`mirror_observation` by ``mirroring``), so graph ``2 t + h`` is hand ``h`` of
    frame ``t``; ``layout`` is :meth:`~bimanual_bench.graphs.GraphBatch.from_instances`'s (``features``,
    ``num_classes``, ``include_boxes``)."""
    views = [v for obs in observations for v in (obs, mirror_observation(obs, mirroring=mirroring))]
    return GraphBatch.from_instances(views, mirrored=np.arange(len(views)) % 2 == 1, **layout)


__all__ = ["BimanualActionsEnv", "both_hands", "check_window", "mirror_observation"]
