"""Spatial relations as bits and as JSON: the packed uint16 form and the ``spatial_relations`` files' entries.

A frame's relations are a boolean array ``[N, N, 15]`` (``[i, j, r]`` true iff "object i *r* object j", ``r`` a
relation id of :data:`bimanual_bench.vocab.RELATIONS`) or, packed, a uint16 array ``[N, N]`` whose bit ``r`` is
relation ``r`` (:data:`vocab.EDGE_BIT`; bit 15, the graphs' temporal bit, is never a relation). The names and the bit
layout are :mod:`bimanual_bench.vocab`'s; this module is the one encoding of them that the dataset formats
(``kit/``: reading and writing ``spatial_relations`` files) and the relation engine
(:mod:`bimanual_bench.perception.relations`, which computes the relations from boxes) share. It imports nothing of
the package but the vocabulary and the errors, so ``kit/`` need not import ``perception/``.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from . import vocab
from .errors import KitFormatError

NUM_RELATIONS: int = vocab.NUM_RELATIONS
"""15: the spatial relations (bits 0..14)."""
RELATION_MASK = np.uint16(vocab.RELATION_BITS)
"""Every relation's bit set (the temporal bit not)."""
_BIT = np.array(vocab.EDGE_BIT[:NUM_RELATIONS], dtype=np.uint16)  # the bit of each relation (vocab's layout)
_UNPACK = ((np.arange(1 << NUM_RELATIONS)[:, None] >> np.arange(NUM_RELATIONS)) & 1).astype(bool)
_UNPACK.flags.writeable = False


def pack_relations(mask: np.ndarray) -> np.ndarray:
    """Pack a boolean ``[..., 15]`` relation array into uint16 bit masks ``[...]`` (bit r = relation r)."""
    mask = np.asarray(mask, dtype=bool)
    if mask.shape[-1:] != (NUM_RELATIONS,):
        raise ValueError(f"expected a last axis of {NUM_RELATIONS} relations, got shape {mask.shape}")
    packed = np.packbits(mask, axis=-1, bitorder="little")  # [..., 2] bytes, low byte first
    return packed[..., 0].astype(np.uint16) | (packed[..., 1].astype(np.uint16) << np.uint16(8))


def unpack_relations(bits: np.ndarray) -> np.ndarray:
    """Unpack uint16 bit masks ``[...]`` into a boolean ``[..., 15]`` relation array (bit 15, temporal, ignored)."""
    bits = np.asarray(bits, dtype=np.uint16)
    return np.take(_UNPACK, bits & RELATION_MASK, axis=0)


def relations_to_json(relations: np.ndarray) -> list[dict]:
    """The ``spatial_relations`` list of one frame from a ``[N, N, 15]`` bool or ``[N, N]`` uint16 array.

    Entries are in canonical order: by subject index, then object index, then relation id. A relation of an object
    to itself raises ``ValueError`` (the files never hold one, and :func:`relations_from_json` rejects it).
    """
    relations = np.asarray(relations)
    bits = relations if relations.dtype == np.uint16 else pack_relations(relations)
    if bits.ndim != 2 or bits.shape[0] != bits.shape[1]:
        raise ValueError(f"expected one frame's [N, N] relations, got shape {bits.shape}")
    self_related = np.flatnonzero(np.diagonal(bits) & RELATION_MASK)
    if self_related.size:
        raise ValueError(f"object {int(self_related[0])} has a relation to itself")
    subj, obj, rel = np.nonzero(unpack_relations(bits))
    return [
        {"object_index": int(j), "relation_name": vocab.RELATIONS[r], "subject_index": int(i)}
        for i, j, r in zip(subj.tolist(), obj.tolist(), rel.tolist())
    ]


def _is_index(value: object) -> bool:
    """A JSON integer (``bool`` is not one, nor ``1.0``)."""
    return isinstance(value, int) and not isinstance(value, bool)


def relations_from_json(
    entries: Sequence[dict], num_objects: int, *, file: str | None = None, frame: int | None = None
) -> np.ndarray:
    """Packed uint16 ``[N, N]`` relations of one frame from its ``spatial_relations`` list.

    ``num_objects`` is the length of the same frame's ``3d_objects`` list (the indices point into it). Unknown
    relation names, indices out of range or not integers, self-relations and malformed entries raise
    :class:`KitFormatError` naming the file and frame.
    """
    if not isinstance(entries, list):
        raise KitFormatError(f"expected a list of relations, got {type(entries).__name__}", file=file, frame=frame)
    if not _is_index(num_objects) or num_objects < 0:
        raise ValueError(f"num_objects must be a non-negative integer, got {num_objects!r}")
    bits = np.zeros((num_objects, num_objects), dtype=np.uint16)
    if not entries:
        return bits
    try:
        subj_list = [e["subject_index"] for e in entries]
        obj_list = [e["object_index"] for e in entries]
        rel_list = [vocab.RELATION_ID[e["relation_name"]] for e in entries]
        ok = all(type(v) is int for v in subj_list) and all(type(v) is int for v in obj_list)
    except (KeyError, TypeError):
        ok = False
    if not ok:  # find the first bad entry and say what is wrong with it
        for k, e in enumerate(entries):
            if not isinstance(e, dict):
                raise KitFormatError(
                    f"entry {k} is not an object, got {type(e).__name__}", file=file, frame=frame
                ) from None
            for key in ("object_index", "relation_name", "subject_index"):
                if key not in e:
                    raise KitFormatError(f"entry {k} lacks {key!r}", file=file, frame=frame, field=key) from None
            for key in ("object_index", "subject_index"):
                if not _is_index(e[key]):
                    raise KitFormatError(
                        f"entry {k}: expected an integer index, got {e[key]!r}", file=file, frame=frame, field=key
                    ) from None
            name = e["relation_name"]
            if not isinstance(name, str) or name not in vocab.RELATION_ID:
                raise KitFormatError(
                    f"entry {k}: unknown relation_name {name!r}; expected one of {list(vocab.RELATIONS)}",
                    file=file,
                    frame=frame,
                    field="relation_name",
                ) from None
        raise KitFormatError("malformed relation entries", file=file, frame=frame)  # pragma: no cover
    try:
        subj = np.asarray(subj_list, dtype=np.int64)
        obj = np.asarray(obj_list, dtype=np.int64)
    except OverflowError:  # an index beyond int64 is out of range; name the first one
        k = next(k for k, (i, j) in enumerate(zip(subj_list, obj_list)) if max(abs(i), abs(j)) >= 2**63 - 1)
        raise KitFormatError(
            f"entry {k}: index out of range (subject_index {subj_list[k]}, object_index {obj_list[k]}); "
            f"the frame's 3d_objects list has {num_objects} entries, so expected 0..{num_objects - 1}",
            file=file,
            frame=frame,
        ) from None
    bad = (subj < 0) | (subj >= num_objects) | (obj < 0) | (obj >= num_objects)
    if bad.any():
        k = int(np.argmax(bad))
        raise KitFormatError(
            f"entry {k}: index out of range (subject_index {subj_list[k]}, object_index {obj_list[k]}); "
            f"the frame's 3d_objects list has {num_objects} entries, so expected 0..{num_objects - 1}",
            file=file,
            frame=frame,
        )
    same = subj == obj
    if same.any():
        k = int(np.argmax(same))
        raise KitFormatError(f"entry {k}: relation of object {subj[k]} to itself", file=file, frame=frame)
    np.bitwise_or.at(bits, (subj, obj), _BIT[np.asarray(rel_list, dtype=np.intp)])
    return bits


__all__ = [
    "NUM_RELATIONS",
    "RELATION_MASK",
    "pack_relations",
    "relations_from_json",
    "relations_to_json",
    "unpack_relations",
]
