"""Edge bits and mirroring: the feature modes' edge rule, bit masks to dense features and back, the mirror image.

The bit layout of edges and the mirror tables are :mod:`bimanual_bench.vocab`'s; the rules are the package
docstring's (:mod:`bimanual_bench.graphs`).
"""

from __future__ import annotations

import numpy as np

from .. import vocab
from .context import CONTEXT_CLASS

FEATURE_MODES: tuple[str, ...] = ("all", "contact", "centroids", "sizes")
BOX_FEATURE_MODES: tuple[str, ...] = ("centroids", "sizes")
"""The modes whose nodes carry three box coordinates after the class one-hot (:func:`box_features`)."""

TEMPORAL_BIT = np.uint16(vocab.TEMPORAL_BIT)
_CONTACT_BIT = np.uint16(vocab.EDGE_BIT[vocab.RELATION_ID["contact"]])
_KEEP_BITS = {
    "all": np.uint16(vocab.RELATION_BITS | vocab.TEMPORAL_BIT),
    "contact": np.uint16(_CONTACT_BIT | TEMPORAL_BIT),
    "centroids": TEMPORAL_BIT,
    "sizes": TEMPORAL_BIT,
}
_MIRROR_EDGE_MOVES = tuple((r, m) for r, m in enumerate(vocab.MIRROR_EDGE) if r != m)  # (bit, bit it becomes)
_MIRROR_EDGE_KEEP = np.uint16(sum(vocab.EDGE_BIT) & ~sum(vocab.EDGE_BIT[r] for r, _ in _MIRROR_EDGE_MOVES))
_MIRROR_CLASS = np.array([*vocab.MIRROR_OBJECT, *CONTEXT_CLASS.values()], dtype=np.int8)  # context classes stay

MIRRORINGS: tuple[str, ...] = ("mirror-image", "lateral-bits")
"""The mirroring rules: ``"mirror-image"`` (the default: boxes reflected too) and ``"lateral-bits"`` (v1's: one-hots
and *left of*/*right of* bits only); see the module docstring."""
MIRRORING: str = "mirror-image"
"""The default mirroring rule."""
LEGACY_MIRRORING: str = "lateral-bits"
"""v1's mirroring rule (what a record without a ``mirroring`` field used)."""
LATERAL_AXIS: int = 0
"""The axis the mirror negates: x, the camera's lateral axis (box columns ``x0, x1`` = 0, 1; centroid column 0)."""
_LATERAL_FLIP = np.array([-1.0, 1.0, 1.0], dtype=np.float32)  # a centroid's (x, y, z) in the mirror image


def check_mirroring(mirroring: str) -> str:
    """``mirroring`` if it is one of :data:`MIRRORINGS`; ``ValueError`` naming the field otherwise."""
    if mirroring not in MIRRORINGS:
        raise ValueError(f"unknown mirroring {mirroring!r}; expected one of {list(MIRRORINGS)}")
    return mirroring


def mirror_boxes(boxes: np.ndarray) -> np.ndarray:
    """Boxes ``[..., 6]`` ``(x0, x1, y0, y1, z0, z1)`` (any unit) in the mirror image: ``(-x1, -x0, y0, y1, z0, z1)``.

    The reflection ``x -> -x`` of the relations' frame (:data:`LATERAL_AXIS`; see the module docstring): the lateral
    interval flips and keeps ``x0 <= x1``, side lengths are unchanged, NaN stays NaN. Exact in floating point, and
    its own inverse. The one rule every mirror of boxes uses (the graphs, the environment's observations).
    """
    boxes = np.asarray(boxes)
    if boxes.shape[-1:] != (6,):
        raise ValueError(f"boxes: expected [..., 6] (x0, x1, y0, y1, z0, z1), got shape {boxes.shape}")
    out = boxes.copy()
    out[..., 0] = -boxes[..., 1]
    out[..., 1] = -boxes[..., 0]
    return out


def mirror_classes(class_ids: np.ndarray) -> np.ndarray:
    """Swap the LeftHand and RightHand class ids (:data:`vocab.MIRROR_OBJECT`); every other class (context classes
    included) is unchanged."""
    class_ids = np.asarray(class_ids)
    return _MIRROR_CLASS.take(class_ids).astype(class_ids.dtype, copy=False)


def filter_edges(
    senders: np.ndarray, receivers: np.ndarray, bits: np.ndarray, per_graph: np.ndarray, features: str
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The edges of feature mode ``features`` from all-relation edges (flat over graphs of ``per_graph`` edges each).

    The rule of the ablations: each edge keeps only its mode's bits (``contact``: contact and temporal;
    ``centroids``, ``sizes``: temporal), and an edge exists iff some bit is left. Returns the kept edges and the new
    counts.
    """
    if features not in _KEEP_BITS:
        raise ValueError(f"unknown feature mode {features!r}; expected one of {list(FEATURE_MODES)}")
    bits = np.asarray(bits) & _KEEP_BITS[features]
    keep = bits != 0
    edge_graph = np.repeat(np.arange(len(per_graph)), per_graph)
    counts = np.bincount(edge_graph[keep], minlength=len(per_graph)).astype(np.int64)
    return np.asarray(senders)[keep], np.asarray(receivers)[keep], bits[keep], counts


def mirror_bits(bits: np.ndarray) -> np.ndarray:
    """Swap the *left of* and *right of* bits of uint16 edge bit masks (:data:`vocab.MIRROR_EDGE`); every other bit
    is unchanged."""
    bits = np.asarray(bits, dtype=np.uint16)
    out = bits & _MIRROR_EDGE_KEEP
    for r, m in _MIRROR_EDGE_MOVES:
        out |= ((bits >> np.uint16(r)) & np.uint16(1)) << np.uint16(m)
    return out


def edge_multi_hot(bits: np.ndarray, dtype: np.dtype = np.float32) -> np.ndarray:
    """Dense edge features ``[E, 16]`` of uint16 bit masks: column ``r`` is bit ``r`` (:data:`vocab.EDGE_BIT`)."""
    # 16 features = the mask's 2 bytes, low byte first: one flat unpacking (much faster than a per-row one)
    masks = np.ascontiguousarray(bits, dtype="<u2").reshape(-1).view(np.uint8)
    flags = np.unpackbits(masks, bitorder="little").reshape(-1, vocab.NUM_EDGE_FEATURES)
    return flags if np.dtype(dtype) == np.uint8 else flags.astype(dtype)


def edge_bits_of(edges: np.ndarray) -> np.ndarray:
    """The uint16 bit masks of dense edge features ``[E, 16]`` (bit ``r`` set where column ``r`` is positive): the
    inverse of :func:`edge_multi_hot`."""
    edges = np.asarray(edges)
    if edges.ndim != 2 or edges.shape[1] != vocab.NUM_EDGE_FEATURES:
        raise ValueError(f"edge features must be [E, {vocab.NUM_EDGE_FEATURES}], got shape {edges.shape}")
    return as_bits(pack_edges(edges))


def pack_edges(edges: np.ndarray) -> np.ndarray:
    """The bytes of the bit masks of dense edge features ``[E, 16]``: packed flat, each row's 16 flags are its two
    bytes, low byte first (much faster than packing row by row)."""
    return np.packbits(edges > 0, bitorder="little")


def as_bits(packed: np.ndarray) -> np.ndarray:
    """The uint16 bit masks of bytes packed by :func:`pack_edges`."""
    return packed.view("<u2").astype(np.uint16, copy=False)
