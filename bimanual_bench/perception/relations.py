"""Stage 3: the 15 spatial relations between 3D boxes, and their ``spatial_relations`` JSON form.

Relations of one frame are a boolean array ``[N, N, 15]`` (``[i, j, r]`` true iff "object i *r* object j", ``r`` a
relation id of :data:`bimanual_bench.vocab.RELATIONS`) or, packed, a uint16 array ``[N, N]`` whose bit ``r`` is
relation ``r``.

The rules (:func:`compute_relations`)
-------------------------------------
A box is ``(x0, x1, y0, y1, z0, z1)`` in mm (+x image-right, +y up, +z toward the camera), ``c(B)`` its centre,
``δ(A, B) = ‖c(A) − c(B)‖`` and ``ζ`` the threshold (30 mm). ``coll(A, B)`` holds iff the boxes overlap on all three
axes, inclusively (touching faces collide). Pairs are evaluated for ``i < j`` with subject ``s = i`` and object
``o = j``; each rule sets its relation on ``(i, j)`` and the converse (:data:`vocab.CONVERSE`) on ``(j, i)``.

- *contact*: ``coll(Bi, Bj)``.
- *left of* ``s.x1 < o.x0``, else *right of* ``s.x0 > o.x1``; *below* ``s.y1 < o.y0``, else *above*
  ``s.y0 > o.y1``; *behind of* ``s.z1 < o.z0``, else *in front of* ``s.z0 > o.z1`` (the axes are independent).
- *inside*: ``o.x0 < s.x0 ∧ s.x1 < o.x1 ∧ o.z0 < s.z0 ∧ s.z1 < o.z1 ∧ o.y0 < s.y0 ≤ o.y1`` (s lies strictly
  within o in x and z and its bottom is within o's height: a spoon in a bowl may stick out above); else *surround*
  (see quirk 3 for its rule).
- Dynamic, with ``P`` the past boxes: ``p1`` = in contact now and before, ``p2`` = apart now and before; an object
  "stayed still" iff ``‖c(B) − c(P)‖ < ζ/2``; ``Δ = δ(Bi, Bj) − δ(Pi, Pj)``. If ``p1``: both still, both moved or
  exactly one moved (*fixed moving together*). If ``p2``: ``Δ < −ζ`` *getting close*, ``Δ > ζ`` *moving apart*,
  otherwise *stable*. If the contact changed: no dynamic relation. All dynamic relations are symmetric.

Quirks of the released files and the two modes
----------------------------------------------
``mode="kit"`` reproduces the dataset's ``spatial_relations`` files, quirks included; ``mode="corrected"`` fixes
quirks 1–3:

1. *moving together* and *halting together* are swapped relative to their names: in the files "moving together"
   fires when both objects stayed still and "halting together" when both moved. Corrected: both still → *halting
   together*, both moved → *moving together*.
2. *inside* is never written (the name table that serialised the relations lacks it): in kit mode bit 7 is never
   set. Corrected: *inside* is emitted.
3. The original surround branch is ``o.x0 > s.x0 ∧ s.x1 > o.x1 ∧ o.z0 > s.z0 ∧ s.z1 > o.z1 ∧ o.y0 > s.y1 ∧
   s.y1 ≥ o.y1``; its y-conditions need ``o.y0 > o.y1``, so it never fires on a valid box, and *surround* only
   appears as the converse of an *inside* found with the **lower-index** object as the inner one. A container with
   the lower index than its content yields neither relation. Kit mode implements that branch literally. Corrected:
   surround(s, o) ⇔ inside(o, s) (the inside rule with the roles swapped), so the pair gets inside/surround in both
   index orders.
4. Kept in both modes (it is the definition the dataset uses, not a bug to fix): compared with the original eSEC
   formulation (Ziaeetabar et al. 2018) "stayed still" is a displacement below ζ/2 rather than identical centres,
   *getting close* uses ``Δ < −ζ``, and there are no priority conditions between relations (several static
   relations hold at once).

Missing data: an object whose box has a non-finite coordinate (NaN; ±inf is treated alike) is absent and has no
relation at all; an object with a valid box but a non-finite past box keeps its static relations and *contact* but
has no dynamic relation. No object is related to itself. Boxes are not checked for ``x0 ≤ x1`` etc.: the rules
(else-if chains included) are applied literally to whatever numbers they get.

:func:`compute_relations` returns the bool form for any leading batch dimensions (frames); :func:`compute_relation_bits`
the packed form. Both evaluate all pairs of all frames in one pass of numpy broadcasting. The packed form and the
JSON form (:func:`pack_relations`, :func:`unpack_relations`, :func:`relations_to_json`, :func:`relations_from_json`)
are :mod:`bimanual_bench.relation_bits`'.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from .. import vocab
from ..relation_bits import unpack_relations

NUM_RELATIONS: int = vocab.NUM_RELATIONS
"""15: the relations of the files (the model-side temporal bit is not one of them)."""

ZETA: float = 30.0
"""ζ, the relation threshold in mm: motion is a displacement of at least ζ/2, getting close / apart a change of ζ."""

MODES: tuple[str, ...] = ("kit", "corrected")
"""Modes of :func:`compute_relations`: ``"kit"`` reproduces the released files, ``"corrected"`` fixes quirks 1–3."""

_BIT = np.array(vocab.EDGE_BIT[:NUM_RELATIONS], dtype=np.uint16)  # the bit of each relation (vocab's layout)

# Relation ids, by name, so the rules below read like the table.
_CONTACT = vocab.RELATION_ID["contact"]
_ABOVE = vocab.RELATION_ID["above"]
_BELOW = vocab.RELATION_ID["below"]
_LEFT = vocab.RELATION_ID["left of"]
_RIGHT = vocab.RELATION_ID["right of"]
_BEHIND = vocab.RELATION_ID["behind of"]
_FRONT = vocab.RELATION_ID["in front of"]
_INSIDE = vocab.RELATION_ID["inside"]
_SURROUND = vocab.RELATION_ID["surround"]
_MOVING = vocab.RELATION_ID["moving together"]
_HALTING = vocab.RELATION_ID["halting together"]
_FIXED = vocab.RELATION_ID["fixed moving together"]
_CLOSE = vocab.RELATION_ID["getting close"]
_APART = vocab.RELATION_ID["moving apart"]
_STABLE = vocab.RELATION_ID["stable"]
_FIRST_DYNAMIC = _MOVING

# Box coordinate positions.
_X0, _X1, _Y0, _Y1, _Z0, _Z1 = range(6)

# Bit groups of packed relations.
_ALL_BITS = np.uint16(vocab.RELATION_BITS)
_STATIC_BITS = np.uint16((1 << _FIRST_DYNAMIC) - 1)  # contact and the static relations, 0..8
# Converse pairs are adjacent ids (above/below, left/right of, behind of/in front of, inside/surround), so taking
# the converse of packed relations swaps bit r with r + 1 for the lower id r of each pair.
_ODD_BITS = np.uint16(sum(1 << r for r, c in enumerate(vocab.CONVERSE) if c == r + 1))
_EVEN_BITS = np.uint16(sum(1 << r for r, c in enumerate(vocab.CONVERSE) if c == r - 1))
_SELF_CONVERSE_BITS = np.uint16(sum(1 << r for r, c in enumerate(vocab.CONVERSE) if c == r))
assert _ODD_BITS | _EVEN_BITS | _SELF_CONVERSE_BITS == _ALL_BITS and _ODD_BITS << 1 == _EVEN_BITS


def _as_boxes(boxes: np.ndarray, name: str) -> np.ndarray:
    """``boxes`` as a float array ``[..., N, 6]``; raises ``ValueError`` naming the argument otherwise."""
    try:
        arr = np.asarray(boxes)
        if np.issubdtype(arr.dtype, np.complexfloating):
            raise TypeError(f"complex dtype {arr.dtype}")
        if not np.issubdtype(arr.dtype, np.floating):
            arr = arr.astype(np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name}: expected a float array of boxes [..., N, 6], got {exc}") from None
    if arr.ndim < 2 or arr.shape[-1] != 6:
        raise ValueError(
            f"{name}: expected boxes of shape [..., N, 6] ordered (x0, x1, y0, y1, z0, z1), got shape {arr.shape}"
        )
    return arr


def _object_major(boxes: np.ndarray, frames: int, n: int) -> np.ndarray:
    """Float64 ``[N, 6, F]`` copy of ``[..., N, 6]`` boxes: each coordinate of each object is one contiguous row."""
    out = np.empty((n * 6, frames), dtype=np.float64)
    np.copyto(out, boxes.reshape(frames, n * 6).T)
    return out.reshape(n, 6, frames)


def _collide(s: Sequence[np.ndarray], o: Sequence[np.ndarray]) -> np.ndarray:
    """coll(s, o): the boxes overlap on all three axes, touching faces included."""
    out = s[_X0] <= o[_X1]
    out &= s[_X1] >= o[_X0]
    out &= s[_Y0] <= o[_Y1]
    out &= s[_Y1] >= o[_Y0]
    out &= s[_Z0] <= o[_Z1]
    out &= s[_Z1] >= o[_Z0]
    return out


def _inside(s: Sequence[np.ndarray], o: Sequence[np.ndarray]) -> np.ndarray:
    """inside(s, o): s strictly within o in x and z, s's bottom within o's height (``o.y0 < s.y0 ≤ o.y1``)."""
    out = o[_X0] < s[_X0]
    out &= s[_X1] < o[_X1]
    out &= o[_Z0] < s[_Z0]
    out &= s[_Z1] < o[_Z1]
    out &= o[_Y0] < s[_Y0]
    out &= s[_Y0] <= o[_Y1]
    return out


def _kit_surround(s: Sequence[np.ndarray], o: Sequence[np.ndarray]) -> np.ndarray:
    """The released files' surround condition, literally (its y-conditions cannot hold for a valid box: quirk 3)."""
    out = o[_X0] > s[_X0]
    out &= s[_X1] > o[_X1]
    out &= o[_Z0] > s[_Z0]
    out &= s[_Z1] > o[_Z1]
    out &= o[_Y0] > s[_Y1]
    out &= s[_Y1] >= o[_Y1]
    return out


def _pair_distances(centre: np.ndarray, iu: np.ndarray, ju: np.ndarray) -> np.ndarray:
    """``δ(i, j)`` of the pairs ``(iu[p], ju[p])``, ``[P, F]``, from centres ``[N, 3, F]`` (x², y², z² summed)."""
    d = centre[iu, 0] - centre[ju, 0]
    dist = np.multiply(d, d, out=d)
    for axis in (1, 2):
        d = centre[iu, axis] - centre[ju, axis]
        dist += np.multiply(d, d, out=d)
    return np.sqrt(dist, out=dist)


def _converse_bits(bits: np.ndarray) -> np.ndarray:
    """Packed relations with every relation replaced by its converse (swap bits 1/2, 3/4, 5/6 and 7/8)."""
    return (bits & _SELF_CONVERSE_BITS) | ((bits & _ODD_BITS) << 1) | ((bits & _EVEN_BITS) >> 1)


def compute_relation_bits(
    boxes: np.ndarray, past_boxes: np.ndarray, *, mode: str = "kit", threshold: float = ZETA
) -> np.ndarray:
    """:func:`compute_relations`, packed: uint16 ``[..., N, N]`` whose bit ``r`` is relation ``r``.

    This is the form :class:`bimanual_bench.recording.Recording` stores; :func:`compute_relations` unpacks it.
    """
    if mode not in MODES:
        raise ValueError(f"unknown relation mode {mode!r}; expected one of {list(MODES)}")
    try:
        threshold = float(threshold)
    except (TypeError, ValueError):
        raise ValueError(f"threshold must be a distance in mm, got {threshold!r}") from None
    if not np.isfinite(threshold) or threshold < 0:
        raise ValueError(f"threshold must be a finite, non-negative distance in mm, got {threshold}")
    boxes = _as_boxes(boxes, "boxes")
    past_boxes = _as_boxes(past_boxes, "past_boxes")
    if boxes.shape != past_boxes.shape:
        raise ValueError(
            f"boxes and past_boxes must have the same shape [..., N, 6], got {boxes.shape} and {past_boxes.shape}"
        )
    lead, n = boxes.shape[:-2], boxes.shape[-2]
    frames = int(np.prod(lead, dtype=np.int64))
    if n < 2 or frames == 0:
        return np.zeros((*lead, n, n), dtype=np.uint16)
    with np.errstate(invalid="ignore"):  # inf - inf in the centres of absent objects, masked out below
        bits = _relation_bits(boxes, past_boxes, mode, threshold, frames, n)
    return bits.reshape(*lead, n, n)


def _relation_bits(
    boxes: np.ndarray, past_boxes: np.ndarray, mode: str, threshold: float, frames: int, n: int
) -> np.ndarray:
    """The body of :func:`compute_relation_bits` on validated input: uint16 ``[F, N, N]``."""

    # Layout [N, 6, F]: s[k] is coordinate k of the subject (rows), o[k] of the object (columns); every rule below
    # is one broadcast comparison [N, 1, F] vs [1, N, F] -> [N, N, F] over all ordered pairs of all frames, with
    # the frames as the long contiguous inner axis.
    cur = _object_major(boxes, frames, n)
    past = _object_major(past_boxes, frames, n)
    s = [cur[:, None, k] for k in range(6)]
    o = [cur[None, :, k] for k in range(6)]

    bits = np.zeros((n, n, frames), dtype=np.uint16)

    def put(relation: int, holds: np.ndarray) -> None:
        np.bitwise_or(bits, holds * _BIT[relation], out=bits)

    # Static relations (the else-if chains of the rule table).
    contact = _collide(s, o)
    put(_CONTACT, contact)
    first = s[_X1] < o[_X0]
    put(_LEFT, first)
    put(_RIGHT, ~first & (s[_X0] > o[_X1]))
    first = s[_Y1] < o[_Y0]
    put(_BELOW, first)
    put(_ABOVE, ~first & (s[_Y0] > o[_Y1]))
    first = s[_Z1] < o[_Z0]
    put(_BEHIND, first)
    put(_FRONT, ~first & (s[_Z0] > o[_Z1]))
    first = _inside(s, o)
    put(_INSIDE, first)
    put(_SURROUND, ~first & (_kit_surround(s, o) if mode == "kit" else _inside(o, s)))

    # Dynamic relations: only for pairs whose contact did not change.
    past_contact = _collide([past[:, None, k] for k in range(6)], [past[None, :, k] for k in range(6)])
    p1 = contact & past_contact
    p2 = ~(contact | past_contact)
    centre = (cur[:, 0::2] + cur[:, 1::2]) * 0.5  # [N, 3, F]
    past_centre = (past[:, 0::2] + past[:, 1::2]) * 0.5
    moved = centre - past_centre
    still = np.sqrt(moved[:, 0] * moved[:, 0] + moved[:, 1] * moved[:, 1] + moved[:, 2] * moved[:, 2])
    still = still < threshold / 2  # [N, F]; quirk 4: "still" is a displacement below ζ/2
    si, sj = still[:, None], still[None, :]
    both_still = p1 & si & sj
    both_moved = p1 & ~(si | sj)
    put(_FIXED, p1 & (si ^ sj))
    put(_MOVING, both_still if mode == "kit" else both_moved)  # quirk 1: swapped names in the files
    put(_HALTING, both_moved if mode == "kit" else both_still)
    # Δ only where it is used, on the pairs i < j (δ is symmetric; the lower triangle gets the converse below).
    iu, ju = np.triu_indices(n, 1)
    change = _pair_distances(centre, iu, ju)
    change -= _pair_distances(past_centre, iu, ju)
    p2 = p2[iu, ju]  # [P, F]
    close = p2 & (change < -threshold)
    apart = p2 & (change > threshold)
    stable = p2 & ~(close | apart)
    bits[iu, ju] |= close * _BIT[_CLOSE] | apart * _BIT[_APART] | stable * _BIT[_STABLE]

    # The rule of (s, o) = (i, j), i < j, on the upper triangle; its converse, written on (j, i), below.
    upper = np.triu(np.ones((n, n), dtype=bool), 1)[:, :, None]
    lower = upper.transpose(1, 0, 2)
    bits = np.where(upper, bits, 0) | np.where(lower, _converse_bits(bits).transpose(1, 0, 2), 0)

    # Absent objects (non-finite box) have no relation; a non-finite past box only removes the dynamic ones.
    valid = np.isfinite(cur).all(axis=1)  # [N, F]
    dyn_valid = valid & np.isfinite(past).all(axis=1)
    if not dyn_valid.all():
        keep = np.where(
            dyn_valid[:, None] & dyn_valid[None, :],
            _ALL_BITS,
            np.where(valid[:, None] & valid[None, :], _STATIC_BITS, np.uint16(0)),
        )
        bits &= keep
    if mode == "kit":  # quirk 2: inside is never written
        bits &= ~_BIT[_INSIDE]
    return np.ascontiguousarray(bits.transpose(2, 0, 1))


def compute_relations(
    boxes: np.ndarray, past_boxes: np.ndarray, *, mode: str = "kit", threshold: float = ZETA
) -> np.ndarray:
    """The 15 relations between every ordered pair of objects, for any number of frames at once.

    Parameters
    ----------
    boxes, past_boxes:
        Float arrays ``[..., N, 6]`` of the current and past boxes ``(x0, x1, y0, y1, z0, z1)`` in mm, with any
        leading batch dimensions (e.g. frames); object ``n`` of ``past_boxes`` is the same instance as in ``boxes``.
    mode:
        ``"kit"`` reproduces the released files, quirks included; ``"corrected"`` fixes quirks 1–3 (see the module
        docstring).
    threshold:
        ζ in mm.

    Returns
    -------
    bool ``[..., N, N, 15]``: ``[..., i, j, r]`` is true iff "object i *r* object j".

    All pairs of all frames are evaluated at once with numpy broadcasting (no Python loop over pairs or frames);
    ``ValueError`` on an unknown mode, a bad threshold or boxes not shaped ``[..., N, 6]`` alike.
    """
    return unpack_relations(compute_relation_bits(boxes, past_boxes, mode=mode, threshold=threshold))
