"""Stage 3: the 15 spatial relations between 3D boxes, and their ``spatial_relations`` JSON form.

Relations of one frame are a boolean array ``[N, N, 15]`` (``[i, j, r]`` true iff "object i *r* object j") or,
packed, a uint16 array ``[N, N]`` whose bit ``r`` is relation ``r``.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from .. import vocab
from ..errors import KitFormatError

_BIT = (np.uint16(1) << np.arange(len(vocab.RELATIONS), dtype=np.uint16)).astype(np.uint16)


def pack_relations(mask: np.ndarray) -> np.ndarray:
    """Pack a boolean ``[..., 15]`` relation array into uint16 bit masks ``[...]`` (bit r = relation r)."""
    mask = np.asarray(mask, dtype=bool)
    if mask.shape[-1:] != (len(vocab.RELATIONS),):
        raise ValueError(f"expected a last axis of {len(vocab.RELATIONS)} relations, got shape {mask.shape}")
    return (mask.astype(np.uint16) * _BIT).sum(axis=-1, dtype=np.uint16)


def unpack_relations(bits: np.ndarray) -> np.ndarray:
    """Unpack uint16 bit masks ``[...]`` into a boolean ``[..., 15]`` relation array."""
    bits = np.asarray(bits, dtype=np.uint16)
    return (bits[..., None] & _BIT) != 0


def relations_to_json(relations: np.ndarray) -> list[dict]:
    """The ``spatial_relations`` list of one frame from a ``[N, N, 15]`` bool or ``[N, N]`` uint16 array.

    Entries are in canonical order: by subject index, then object index, then relation id.
    """
    relations = np.asarray(relations)
    bits = relations if relations.dtype == np.uint16 else pack_relations(relations)
    if bits.ndim != 2 or bits.shape[0] != bits.shape[1]:
        raise ValueError(f"expected one frame's [N, N] relations, got shape {bits.shape}")
    subj, obj, rel = np.nonzero(unpack_relations(bits))
    return [
        {"object_index": int(j), "relation_name": vocab.RELATIONS[r], "subject_index": int(i)}
        for i, j, r in zip(subj.tolist(), obj.tolist(), rel.tolist())
    ]


def relations_from_json(
    entries: Sequence[dict], num_objects: int, *, file: str | None = None, frame: int | None = None
) -> np.ndarray:
    """Packed uint16 ``[N, N]`` relations of one frame from its ``spatial_relations`` list.

    ``num_objects`` is the length of the same frame's ``3d_objects`` list (the indices point into it). Unknown
    relation names, indices out of range, self-relations and malformed entries raise :class:`KitFormatError`
    naming the file and frame.
    """
    if not isinstance(entries, list):
        raise KitFormatError(
            f"expected a list of relations, got {type(entries).__name__}", file=file, frame=frame
        )
    bits = np.zeros((num_objects, num_objects), dtype=np.uint16)
    if not entries:
        return bits
    try:
        subj = np.fromiter((e["subject_index"] for e in entries), dtype=np.int64, count=len(entries))
        obj = np.fromiter((e["object_index"] for e in entries), dtype=np.int64, count=len(entries))
        names = [e["relation_name"] for e in entries]
    except (KeyError, TypeError, ValueError) as exc:
        for k, e in enumerate(entries):
            if not isinstance(e, dict):
                raise KitFormatError(f"entry {k} is not an object", file=file, frame=frame) from None
            for key in ("object_index", "relation_name", "subject_index"):
                if key not in e:
                    raise KitFormatError(f"entry {k} lacks {key!r}", file=file, frame=frame, field=key) from None
                if key != "relation_name" and (not isinstance(e[key], int) or isinstance(e[key], bool)):
                    raise KitFormatError(
                        f"entry {k}: expected an integer index, got {e[key]!r}", file=file, frame=frame, field=key
                    ) from None
        raise KitFormatError(f"malformed relation entries: {exc}", file=file, frame=frame) from None
    for k, name in enumerate(names):
        if name not in vocab.RELATION_ID:
            raise KitFormatError(
                f"entry {k}: unknown relation_name {name!r}; expected one of {list(vocab.RELATIONS)}",
                file=file,
                frame=frame,
                field="relation_name",
            )
    bad = (subj < 0) | (subj >= num_objects) | (obj < 0) | (obj >= num_objects)
    if bad.any():
        k = int(np.argmax(bad))
        raise KitFormatError(
            f"entry {k}: index out of range (subject_index {subj[k]}, object_index {obj[k]}); "
            f"the frame's 3d_objects list has {num_objects} entries, so expected 0..{num_objects - 1}",
            file=file,
            frame=frame,
        )
    same = subj == obj
    if same.any():
        k = int(np.argmax(same))
        raise KitFormatError(
            f"entry {k}: relation of object {subj[k]} to itself", file=file, frame=frame
        )
    rel = np.fromiter((vocab.RELATION_ID[n] for n in names), dtype=np.int64, count=len(names))
    np.bitwise_or.at(bits, (subj, obj), _BIT[rel])
    return bits
