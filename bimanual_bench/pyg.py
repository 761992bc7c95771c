"""PyTorch Geometric adapters: the benchmark's flat batches as ``torch_geometric.data.Batch`` and back.

Needs the ``[pyg]`` extra (``pip install -e ".[pyg]"``: ``torch-geometric``); ``import bimanual_bench`` does not
import it, and this module imports it on first use, so the package imports without it.

- :func:`to_pyg`: a :class:`~bimanual_bench.graphs.GraphBatch` (or the :class:`~bimanual_bench.torch.GraphTensors`
  a :class:`~bimanual_bench.torch.HandSamples` loader yields) as one PyG ``Batch``: ``x`` the node features
  (:meth:`GraphBatch.node_features`), ``edge_index`` senders over receivers, ``edge_attr`` the 16-wide edge
  multi-hot, ``y`` the labels where given, ``mirrored`` per graph, and ``batch``/``ptr``. Built in one go from the
  flat arrays (no per-graph ``Data`` in between), with the slice tables PyG needs, so ``get_example`` and
  ``to_data_list`` give each graph back.
- :func:`from_pyg`: a ``Batch`` (or ``Data``) back to a ``GraphBatch`` (classes, edges, mirrored flags), through
  :meth:`GraphBatch.from_instances`, so it is checked like an observation.
- :func:`to_data`: one observation of the environment (:data:`~bimanual_bench.graphs.GraphInstance`) as a ``Data``,
  encoded exactly as training graphs are (online use: :class:`bimanual_bench.torch.TorchAgent` with
  ``to_input=to_pyg``).

Why no ``InMemoryDataset`` of a fold: its graphs would be materialised once per sample, and a sample is a 10-frame
window, so every frame's nodes and edges are stored ten times over (twice more for the two hands): ≈ 30 kB per
sample in PyG's float32 layout (≈ 56 nodes, ≈ 330 edges × 16 features on ``bimacs-sim-mini-v1``), ≈ 0.6 GB for one
fold's training samples of the mini dataset alone, and collating ``Data`` objects per batch is a Python loop. The
flat batch cuts a batch of windows from per-frame tables in a few vectorised gathers on the fly
(:meth:`SceneGraphs.batch`; ``benchmarks/test_bench_torch.py``), so use ``HandSamples`` and convert each batch::

    for batch in HandSamples(dataset, fold=1, window=10, seed=0).loader(512, seed=0):
        data = to_pyg(batch)                       # torch_geometric.data.Batch
        logits = model(data.x, data.edge_index, data.edge_attr, data.batch)
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np
import torch

from .errors import BimanualBenchError
from .graphs import NUM_NODE_CLASSES, GraphBatch, GraphInstance

if TYPE_CHECKING:
    from torch_geometric.data import Batch, Data

    from .torch import GraphTensors


def _pyg():
    try:
        import torch_geometric.data as pyg_data
    except ImportError:
        raise BimanualBenchError(
            'bimanual_bench.pyg needs PyTorch Geometric: pip install -e ".[pyg]" (torch-geometric)'
        ) from None
    return pyg_data


def to_pyg(batch: GraphBatch | GraphTensors, labels: np.ndarray | Sequence[int] | None = None) -> Batch:
    """``batch`` as one ``torch_geometric.data.Batch`` (``x``, ``edge_index``, ``edge_attr``, ``y`` where labels are
    given or ``batch`` is a :class:`GraphTensors`, ``mirrored``, ``batch``, ``ptr``)."""
    from .torch import GraphTensors, graph_tensors

    pyg = _pyg()
    if isinstance(batch, GraphBatch):
        t = graph_tensors(batch, labels)
        has_labels = labels is not None
    elif isinstance(batch, GraphTensors):
        t, has_labels = batch, True
        if labels is not None:
            raise ValueError("to_pyg: GraphTensors carry their labels; pass labels only with a GraphBatch")
    else:
        raise TypeError(f"to_pyg expects a GraphBatch or GraphTensors, got {type(batch).__name__}")
    b = t.num_graphs
    zeros = torch.zeros(b, dtype=torch.long)
    ptr = torch.cat([zeros[:1], torch.cumsum(t.n_node, 0)])
    eptr = torch.cat([zeros[:1], torch.cumsum(t.n_edge, 0)])
    gptr = torch.arange(b + 1)
    out = pyg.Batch(_base_cls=pyg.Data)
    out.x, out.edge_index, out.edge_attr = t.nodes, t.edge_index, t.edges
    out.mirrored = t.mirrored
    slices = {"x": ptr, "edge_index": eptr, "edge_attr": eptr, "mirrored": gptr}
    incs = {"x": zeros, "edge_index": ptr[:-1], "edge_attr": zeros, "mirrored": zeros}
    if has_labels:
        out.y = t.labels
        slices["y"], incs["y"] = gptr, zeros
    out.batch, out.ptr = t.node_graph, ptr
    out._num_graphs, out._slice_dict, out._inc_dict = b, slices, incs
    return out


def from_pyg(
    data: Batch | Data,
    *,
    features: str = "all",
    num_classes: int = NUM_NODE_CLASSES,
) -> GraphBatch:
    """A PyG ``Batch`` (or one ``Data``) of scene graphs as a :class:`GraphBatch`: node classes from ``x``'s first
    ``num_classes`` columns (a one-hot), edges from ``edge_index`` and ``edge_attr`` (the 16-wide multi-hot),
    ``mirrored`` where the batch has it. The graphs' boxes are not recovered (``x`` of a box feature mode holds
    centroids or sizes, not the boxes), so ``features`` is one of the modes without boxes."""
    pyg = _pyg()
    graphs = data.to_data_list() if isinstance(data, pyg.Batch) else [data]
    observations, mirrored = [], []
    for i, g in enumerate(graphs):
        for name in ("x", "edge_index", "edge_attr"):
            if getattr(g, name, None) is None:
                raise ValueError(f"graph {i}: no {name!r}; expected x, edge_index and edge_attr (as to_pyg writes)")
        x = g.x.detach().cpu().numpy()
        if x.ndim != 2 or x.shape[1] != num_classes:
            raise ValueError(
                f"graph {i}: x of shape {tuple(x.shape)}, expected [n, {num_classes}] (the class one-hot; box feature "
                "modes cannot be converted back)"
            )
        links = g.edge_index.detach().cpu().numpy().T.astype(np.int64)
        observations.append(GraphInstance(x.astype(np.float32), g.edge_attr.detach().cpu().numpy(), links))
        m = getattr(g, "mirrored", None)
        mirrored.append(bool(m.reshape(-1)[0]) if torch.is_tensor(m) else bool(m))
    return GraphBatch.from_instances(observations, features=features, num_classes=num_classes, mirrored=mirrored)


def to_data(
    observation: GraphInstance,
    *,
    features: str = "all",
    num_classes: int = NUM_NODE_CLASSES,
    include_boxes: bool = False,
    mirrored: bool = False,
) -> Data:
    """One observation (the environment's :data:`GraphInstance`; ``num_classes`` and ``include_boxes`` as the
    environment was made) as a PyG ``Data``, encoded as :func:`to_pyg` encodes training graphs of ``features``."""
    batch = GraphBatch.from_instances(
        [observation], features=features, num_classes=num_classes, include_boxes=include_boxes, mirrored=mirrored
    )
    return to_pyg(batch).get_example(0)


__all__ = ["from_pyg", "to_data", "to_pyg"]
