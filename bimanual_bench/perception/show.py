"""Drawing one frame for a person to look at: 2D boxes, projected 3D boxes and the relation graph over the RGB frame.

The picture is the RGB frame with, on top of it,

- every 2D box of the frame (thin; hands from their keypoints), labelled with its top class; a detection that got
  no 3D box is drawn grey and marked "no 3D";
- every tracked instance's 3D box projected into the image (its 12 edges, thick, in the instance's colour) and
  its past box (thin), labelled with the instance name;
- the relation graph: a node at each instance's projected box centre (numbered as in the frame's list), a thick
  white line between instances in contact and a thin grey one between other related instances;

and, to the right, a panel listing the instances and each ordered pair's relations (``i -> j: left of, contact``);
the picture grows taller when the list needs it.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .. import vocab
from ..relation_bits import unpack_relations
from .camera import BOX_EDGES, Camera, box_corners

PANEL_WIDTH = 420
_GREY = (150, 150, 150)
_WHITE = (255, 255, 255)


@dataclass(frozen=True, eq=False)
class FrameDrawing:
    """What is drawn for one frame (boxes in the dataset's 3D frame, colours as ``[r, g, b]``)."""

    names: tuple[str, ...]  # [k] instance names
    class_ids: np.ndarray  # [k]
    colours: np.ndarray  # uint8 [k, 3]
    boxes: np.ndarray  # float64 [k, 6]
    past_boxes: np.ndarray  # float64 [k, 6]
    relations: np.ndarray  # uint16 [k, k]
    boxes_2d: np.ndarray  # float64 [m, 4] (x, y, w, h) image fractions
    labels_2d: tuple[str, ...]  # [m]
    colours_2d: np.ndarray  # uint8 [m, 3]
    has_3d: np.ndarray  # bool [m]


def _bgr(colour: Sequence[int]) -> tuple[int, int, int]:
    r, g, b = (int(c) for c in colour)
    return b, g, r


def _text(image: np.ndarray, text: str, org: tuple[int, int], colour, scale: float = 0.4) -> None:
    import cv2

    x, y = org
    cv2.putText(image, text, (x + 1, y + 1), cv2.FONT_HERSHEY_SIMPLEX, scale, (0, 0, 0), 2, cv2.LINE_AA)
    cv2.putText(image, text, (x, y), cv2.FONT_HERSHEY_SIMPLEX, scale, colour, 1, cv2.LINE_AA)


def _draw_box_3d(image: np.ndarray, camera: Camera, box: np.ndarray, colour, thickness: int) -> np.ndarray | None:
    """Draw a projected 3D box; returns its projected corners ``[8, 2]`` or ``None`` if not drawable."""
    import cv2

    if not np.isfinite(box).all():
        return None
    uv = camera.project(box_corners(box))
    if np.isnan(uv).any():
        return None
    pts = np.round(uv).astype(np.int64)
    for a, b in BOX_EDGES:
        cv2.line(image, tuple(pts[a].tolist()), tuple(pts[b].tolist()), colour, thickness, cv2.LINE_AA)
    return uv


def render(rgb: np.ndarray, drawing: FrameDrawing, camera: Camera, *, title: str = "") -> np.ndarray:
    """The annotated picture (BGR uint8: the frame, then a :data:`PANEL_WIDTH` px panel to its right) of a frame."""
    import cv2

    frame = np.ascontiguousarray(rgb, dtype=np.uint8).copy()
    h, w = frame.shape[:2]

    for box, label, colour, ok in zip(
        drawing.boxes_2d, drawing.labels_2d, drawing.colours_2d, drawing.has_3d, strict=True
    ):
        if not np.isfinite(box).all():
            continue
        x, y, bw, bh = box
        p0 = (int(round((x - bw / 2) * w)), int(round((y - bh / 2) * h)))
        p1 = (int(round((x + bw / 2) * w)), int(round((y + bh / 2) * h)))
        col = _bgr(colour) if ok else _GREY
        cv2.rectangle(frame, p0, p1, col, 1, cv2.LINE_AA)
        _text(frame, label if ok else f"{label} (no 3D)", (p0[0], max(p0[1] - 3, 10)), col, 0.35)

    centres: list[tuple[int, int] | None] = []
    for name, box, past, colour in zip(drawing.names, drawing.boxes, drawing.past_boxes, drawing.colours, strict=True):
        col = _bgr(colour)
        _draw_box_3d(frame, camera, past, col, 1)
        uv = _draw_box_3d(frame, camera, box, col, 2)
        if uv is None:
            centres.append(None)
            continue
        centre = camera.project(((box[0::2] + box[1::2]) / 2)[None])[0]
        c = (int(round(centre[0])), int(round(centre[1])))
        centres.append(c)
        top = uv[np.argmin(uv[:, 1])]
        _text(frame, name, (int(top[0]), max(int(top[1]) - 4, 10)), col, 0.4)

    rel = unpack_relations(drawing.relations) if len(drawing.names) else np.zeros((0, 0, 15), dtype=bool)
    k = len(drawing.names)
    contact = vocab.RELATION_ID["contact"]
    for i in range(k):
        for j in range(i + 1, k):
            if (rel[i, j].any() or rel[j, i].any()) and centres[i] and centres[j]:
                touching = rel[i, j, contact]
                cv2.line(frame, centres[i], centres[j], _WHITE if touching else _GREY, 2 if touching else 1,
                         cv2.LINE_AA)  # fmt: skip
    for i, c in enumerate(centres):
        if c:
            cv2.circle(frame, c, 5, _bgr(drawing.colours[i]), -1, cv2.LINE_AA)
            cv2.circle(frame, c, 5, (0, 0, 0), 1, cv2.LINE_AA)
            _text(frame, str(i), (c[0] + 6, c[1] - 6), _WHITE, 0.4)

    lines: list[tuple[str, tuple[int, int, int]]] = []
    if title:
        lines.append((title, _WHITE))
    for i, name in enumerate(drawing.names):
        lines.append((f"{i}: {name} ({vocab.OBJECTS[int(drawing.class_ids[i])]})", _bgr(drawing.colours[i])))
    lines.append(("", _WHITE))
    for i in range(k):
        for j in range(k):
            names = [vocab.RELATIONS[r] for r in np.flatnonzero(rel[i, j])] if i != j else []
            if names:
                lines.append((f"{i} -> {j}: {', '.join(names)}", (220, 220, 220)))
    height = max(h, 16 + 13 * len(lines))
    panel = np.full((height, PANEL_WIDTH, 3), 32, dtype=np.uint8)
    for n, (text, colour) in enumerate(lines):
        _text(panel, text, (6, 16 + 13 * n), colour, 0.36)
    if height > h:
        frame = np.concatenate([frame, np.zeros((height - h, w, 3), dtype=np.uint8)])
    return np.concatenate([frame, panel], axis=1)


def drawing_of(names, objects, relations, detections) -> FrameDrawing:
    """A :class:`FrameDrawing` of a frame's 3D objects (``class_ids``, ``colours``, ``boxes``, ``past_boxes``: tracked
    or read from ``3d_objects``), their ``names``, relations and 2D ``detections`` (unclassified ones: ``?``)."""
    return FrameDrawing(
        names=names,
        class_ids=objects.class_ids,
        colours=objects.colours,
        boxes=objects.boxes,
        past_boxes=objects.past_boxes,
        relations=relations,
        boxes_2d=detections.boxes_2d,
        labels_2d=tuple(vocab.OBJECTS[c] if c >= 0 else "?" for c in detections.classes.tolist()),
        colours_2d=detections.colours,
        has_3d=detections.has_box,
    )


def drawing_from_result(result) -> FrameDrawing:
    """A :class:`FrameDrawing` of a :class:`~bimanual_bench.perception.pipeline.FrameResult`."""
    return drawing_of(result.tracked.names, result.tracked, result.relations, result.detections)
