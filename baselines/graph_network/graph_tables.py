"""The graph network on scene graphs with context nodes (``table-node``, ``head-node``): which graphs it reads.

Graphs with a table or head node use the extended 18-class vocabulary (:data:`bimanual_bench.graphs.NODE_CLASSES`);
:meth:`~.model.GraphInputs.from_batch` sizes its class one-hot by the batch's ``num_classes``, so the same inputs
serve both vocabularies.
"""

from __future__ import annotations

from bimanual_bench.samples import LEFT


def scene_graphs(dataset, config):
    """The dataset's scene-graph tables for ``config``: with its context nodes (built on first use), else the plain
    :attr:`~bimanual_bench.data.Dataset.scene_graphs`."""
    context = config.model.context
    return dataset.context_scene_graphs(context) if context else dataset.scene_graphs


def sample_batch(graphs, samples, config):
    """The :class:`~bimanual_bench.graphs.GraphBatch` of ``samples`` (:class:`bimanual_bench.samples.Samples`) as
    ``config``'s model reads them: its window and feature mode, the left hand's samples on the mirrored graph by
    its mirroring rule (every per-sample family's training and prediction batches)."""
    m = config.model
    return graphs.batch(
        samples.frames, window=m.window, mirror=samples.hands == LEFT, features=m.features, mirroring=m.mirroring
    )
