"""Scene graphs: the classifier's input, built as one flat batch of many graphs.

The paper's scene graph of a frame has one node per tracked instance (in the frame's list order, feature one-hot over
the 16 classes) and one directed edge *subject → object* per ordered pair with at least one relation (feature
multi-hot over 16: the 15 relations and the temporal bit). For a hand's sample at frame ``t`` the graphs of frames
``t - window + 1 .. t`` (fewer at a recording's start) form one disjoint-union graph, oldest frame first; *temporal
edges* link each node of frame ``k`` to the node of the same instance in frame ``k - 1`` (directed current → past,
feature: the temporal bit only). Spatial and temporal edges are mutually exclusive.

Mirroring gives the left hand's view as a true mirror image (:data:`MIRRORING`, ``"mirror-image"``): the scene is
reflected in the plane ``x = 0`` of the frame the relations are computed in (the dataset's camera frame after the
tilt correction: +x image-right, +y up, +z toward the camera; the tilt is a rotation about x, so x is the camera's own
lateral axis and the plane ``x = 0`` holds the optical axis, in front of the subject's body). That reflection is what
turns the subject's left hand into a right hand: the LeftHand/RightHand one-hots swap, every box's lateral interval
``(x0, x1)`` becomes ``(-x1, -x0)`` (:func:`mirror_boxes`; y and z, hence the box's side lengths, unchanged), and
the relation rules, whose only lateral asymmetry is *left of* ``s.x1 < o.x0`` / *right of* ``s.x0 > o.x1``, give
exactly the relations with *left of*/*right of* swapped (:func:`mirror_bits`), so the stored relations are swapped
rather than recomputed. ``mirroring="lateral-bits"`` is v1's rule, kept so v1's entries can be reproduced: one-hots
and bits swap, boxes stay where they are (not a mirror image once boxes are on the nodes: the ``centroids`` mode,
observations with boxes, context nodes' boxes). With symbolic features only (``all``, ``contact``) both rules give
the same graphs.

Context nodes (off by default; the paper's future work): ``SceneGraphs(..., context=("table", "head"))`` adds to
every frame, after its tracked instances, one node per named context object — the *table* (class 16) and the
subject's *head* (class 17) of :data:`NODE_CLASSES` — with the recording's static box (the caller supplies the
boxes, e.g. :func:`bimanual_bench.context_boxes.context_provider`). Their edges are the relation engine's
(:func:`bimanual_bench.perception.relations.compute_relation_bits`, ``mode="kit"`` like the dataset's files, a
static box being its own past box), and they get temporal edges like any instance. Any context node switches the
node one-hot to the extended 18-class vocabulary (the table-only graph has an all-zero head column), so class id
and one-hot column stay the same thing; with no context the graphs, their arrays and their 16-wide features are
exactly the paper's. Mirroring treats context nodes like objects: class unchanged, box mirrored (not under
``"lateral-bits"``), *left of*/*right of* bits of their edges swapped.

Feature modes (the paper's ablations), one rule for all of them: a mode keeps a subset of the 16 edge bits, and an
edge exists iff it keeps at least one bit (as in the full graph, where an edge exists iff a relation holds).

- ``"all"``: every relation (the reference model).
- ``"contact"``: only the *contact* bit of spatial edges; temporal edges stay.
- ``"centroids"``: no spatial relations at all (only temporal edges); nodes carry the instance's 3D box centroid
  (in metres, after the 16 class one-hots; an instance whose box is NaN gets a zero centroid, and
  :attr:`GraphBatch.node_box_valid` says which).
- ``"sizes"``: the variant of the paper's released code that produced its Table II *centroids* number: only
  temporal edges, and nodes carry the box's three side lengths ``(x1 - x0, y1 - y0, z1 - z0)`` in metres (zero
  where the box is NaN) instead of its centroid.
- single frame (the *no temporal* ablation) is ``window=1`` with any mode.

A batch is one flat structure like Graph Nets' ``GraphsTuple`` or PyG's ``Batch``: concatenated nodes and edges,
``senders``/``receivers`` indexing the batch's nodes, and per-graph offsets. :class:`SceneGraphs` precomputes the
per-frame edge tables of whole recordings once, so cutting a batch of windows is a few vectorised gathers. Like PyG's
``Batch``, :class:`GraphBatch` owns its conversions: :meth:`~GraphBatch.select` (a sub-batch),
:meth:`~GraphBatch.instance` (one graph as the environment's observation, :data:`GraphInstance`) and
:meth:`~GraphBatch.from_instances` (observations stacked back into one batch), so the environment, the agents and the
models share one encoding. The bit layout of edges and the mirror table are :mod:`bimanual_bench.vocab`'s.

The package's modules, lowest first (as PyTorch Geometric splits ``data/batch.py``, ``collate.py``, ``separate.py``):
:mod:`.ranges` (index arithmetic), :mod:`.context` (context nodes), :mod:`.edges` (edge bits, feature modes,
mirroring), :mod:`.collate` (the observations' layout, observations into a batch), :mod:`.batch`
(:class:`GraphBatch`, its graphs as observations), :mod:`.scene` (:class:`SceneGraphs`). Every public name is
importable from ``bimanual_bench.graphs``.
"""

from .batch import GraphBatch, GraphInstances, box_features, node_feature_size
from .collate import INSTANCE_BOX_FEATURES, GraphInstance, collate_instances
from .context import (
    CONTEXT_CLASS,
    CONTEXT_NODES,
    NODE_CLASSES,
    NUM_NODE_CLASSES,
    ContextBoxes,
    check_context,
    class_count,
    with_context_objects,
)
from .edges import (
    BOX_FEATURE_MODES,
    FEATURE_MODES,
    LATERAL_AXIS,
    LEGACY_MIRRORING,
    MIRRORING,
    MIRRORINGS,
    TEMPORAL_BIT,
    check_mirroring,
    edge_bits_of,
    edge_multi_hot,
    filter_edges,
    mirror_bits,
    mirror_boxes,
    mirror_classes,
)
from .scene import WINDOW, SceneGraphs, scene_graph

__all__ = [
    "BOX_FEATURE_MODES",
    "CONTEXT_CLASS",
    "CONTEXT_NODES",
    "FEATURE_MODES",
    "INSTANCE_BOX_FEATURES",
    "LATERAL_AXIS",
    "LEGACY_MIRRORING",
    "MIRRORING",
    "MIRRORINGS",
    "NODE_CLASSES",
    "NUM_NODE_CLASSES",
    "TEMPORAL_BIT",
    "WINDOW",
    "ContextBoxes",
    "GraphBatch",
    "GraphInstance",
    "GraphInstances",
    "SceneGraphs",
    "box_features",
    "check_context",
    "check_mirroring",
    "class_count",
    "collate_instances",
    "edge_bits_of",
    "edge_multi_hot",
    "filter_edges",
    "mirror_bits",
    "mirror_boxes",
    "mirror_classes",
    "node_feature_size",
    "scene_graph",
    "with_context_objects",
]
