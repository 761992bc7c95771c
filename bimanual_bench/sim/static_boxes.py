"""The simulator's static context geometry: the table slab and the subject's head of a recording.

Both are fixed for a whole recording. :func:`table_box` and :func:`head_box` are the boxes
:class:`~.render.Renderer` draws (``Renderer.table``, ``Renderer.head``; the renderer may import them from here);
:func:`context_boxes` recomputes them from a recording's key and the dataset seed alone, drawing the body exactly as
:func:`~.generate.simulate` does (the first draws of the recording's ``scene`` stream), so nothing has to be stored
in the generated recordings and no cached dataset or content hash changes.

This module is not one of the generator's output modules (``_OUTPUT_MODULES``): editing it never changes a dataset
version.
"""

from __future__ import annotations

import numpy as np

from .. import vocab
from ..recording import parse_key
from .generate import camera_setup, streams
from .subjects import SUBJECTS
from .world import TABLE_CENTRE_Z, TABLE_HALF_X, TABLE_HALF_Z, Body, make_body

TABLE_THICKNESS_MM = 30.0
"""The rendered table slab's thickness (its top is the body's ``table_y``)."""
HEAD_HALF_WIDTH_MM = 75.0
HEAD_BOTTOM_ABOVE_SHOULDER_MM = 40.0
HEAD_TOP_ABOVE_SHOULDER_MM = 260.0
HEAD_FORWARD_MM = 10.0
"""The head box: 150 mm wide over the body's centre, 40..260 mm above the shoulders (the torso's top), as deep as
the torso and 10 mm in front of it."""


def table_box(body: Body) -> np.ndarray:
    """The table slab ``(x0, x1, y0, y1, z0, z1)`` in mm: centred on the body in x, top at ``body.table_y``."""
    bx, ty = body.table_x, body.table_y
    return np.array(
        [
            bx - TABLE_HALF_X,
            bx + TABLE_HALF_X,
            ty - TABLE_THICKNESS_MM,
            ty,
            TABLE_CENTRE_Z - TABLE_HALF_Z,
            TABLE_CENTRE_Z + TABLE_HALF_Z,
        ]
    )


def head_box(body: Body) -> np.ndarray:
    """The subject's head ``(x0, x1, y0, y1, z0, z1)`` in mm, above the torso box."""
    bx, t = body.table_x, body.torso
    shoulder_y = t[3]
    return np.array(
        [
            bx - HEAD_HALF_WIDTH_MM,
            bx + HEAD_HALF_WIDTH_MM,
            shoulder_y + HEAD_BOTTOM_ABOVE_SHOULDER_MM,
            shoulder_y + HEAD_TOP_ABOVE_SHOULDER_MM,
            t[4] + HEAD_FORWARD_MM,
            t[5] + HEAD_FORWARD_MM,
        ]
    )


def recording_body(key: str, *, seed: int) -> Body:
    """The body of a simulated recording, as :func:`~.generate.simulate` draws it (same stream, same order)."""
    subject_id, _, _ = parse_key(key)
    subject = SUBJECTS[vocab.SUBJECTS[subject_id - 1]]
    table_y = camera_setup(seed, subject_id)["offset_h"] + 10.0
    return make_body(subject, table_y, streams(seed, key)["scene"])


def context_boxes(key: str, *, seed: int) -> dict[str, np.ndarray]:
    """``{"table": box, "head": box}`` of a simulated recording (float64 ``[6]`` each, mm)."""
    body = recording_body(key, seed=seed)
    return {"table": table_box(body), "head": head_box(body)}
