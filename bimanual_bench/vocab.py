"""The dataset's own vocabulary: actions, object classes, relations, tasks, subjects and hands.

Every table keeps the KIT Bimanual Actions dataset's ids (the position in the tuple *is* the id) and the spellings
written in its files. Map from files **by name** (``OBJECT_ID[class_name]``), never by the file's ``class_index``:
the original loader used the raw index, which makes *saw* and *hard drive* collide with the hands.
"""

from __future__ import annotations

ACTIONS: tuple[str, ...] = (
    "idle",
    "approach",
    "retreat",
    "lift",
    "place",
    "hold",
    "pour",
    "cut",
    "hammer",
    "saw",
    "stir",
    "screw",
    "drink",
    "wipe",
)
"""The 14 action names in ground-truth id order (the paper's listing order is *not* the id order)."""

NUM_ACTIONS: int = len(ACTIONS)
"""14: the width of an agent's scores per hand and of every per-action table."""

OBJECTS: tuple[str, ...] = (
    "bowl",
    "knife",
    "screwdriver",
    "cuttingboard",
    "whisk",
    "hammer",
    "bottle",
    "cup",
    "banana",
    "cereals",
    "sponge",
    "woodenwedge",
    "saw",
    "harddrive",
    "LeftHand",
    "RightHand",
)
"""The 16 ``class_name`` spellings in dataset id order: 14 objects, then the two hands."""

DETECTOR_CLASS_INDEX: tuple[int, ...] = (1, 2, 3, 4, 5, 6, 7, 9, 10, 11, 12, 13, 14, 15, 0, 0)
"""The detector's ``class_index`` as written in the files, per dataset object id (informational; never map by it)."""

LEFT_HAND: int = OBJECTS.index("LeftHand")
RIGHT_HAND: int = OBJECTS.index("RightHand")

RELATIONS: tuple[str, ...] = (
    "contact",
    "above",
    "below",
    "left of",
    "right of",
    "behind of",
    "in front of",
    "inside",
    "surround",
    "moving together",
    "halting together",
    "fixed moving together",
    "getting close",
    "moving apart",
    "stable",
)
"""The 15 ``relation_name`` strings exactly as written in ``spatial_relations`` files, in relation id order."""

NUM_RELATIONS: int = len(RELATIONS)
"""15: the relations of the files (the model-side temporal bit is not one of them)."""

TEMPORAL: int = 15
"""The model-side temporal edge bit (links an instance to itself one frame earlier; never in the files)."""

NUM_EDGE_FEATURES: int = len(RELATIONS) + 1
"""Width of an edge's multi-hot feature: the 15 relations plus the temporal bit."""

# The edge bit layout, the one table of it: an edge's relations are one uint16 mask whose bit ``r`` is relation
# ``r`` (``RELATIONS``) for ``r < 15`` and bit 15 is ``TEMPORAL``; column ``r`` of the dense multi-hot edge feature
# is bit ``r``.
EDGE_BIT: tuple[int, ...] = tuple(1 << b for b in range(NUM_EDGE_FEATURES))
"""``EDGE_BIT[r]``: the mask bit of edge feature ``r`` (relation ``r``, or the temporal bit for ``r = 15``)."""

RELATION_BITS: int = (1 << NUM_RELATIONS) - 1
"""The mask of all 15 relation bits (every bit but the temporal one)."""

TEMPORAL_BIT: int = 1 << TEMPORAL
"""The mask bit of a temporal edge."""

TASKS: tuple[str, ...] = (
    "task_1_k_cooking",
    "task_2_k_cooking_with_bowls",
    "task_3_k_pouring",
    "task_4_k_wiping",
    "task_5_k_cereals",
    "task_6_w_hard_drive",
    "task_7_w_free_hard_drive",
    "task_8_w_hammering",
    "task_9_w_sawing",
)
"""The 9 task folder names; task id ``i`` (1-based, as in the folder name) is ``TASKS[i - 1]``."""

SUBJECTS: tuple[str, ...] = tuple(f"subject_{i}" for i in range(1, 7))
"""The 6 subject folder names; subject id ``i`` (1-based) is ``SUBJECTS[i - 1]``."""

TAKES: tuple[str, ...] = tuple(f"take_{i}" for i in range(10))
"""The 10 take names (0-based, as on disk)."""

HANDS: tuple[str, ...] = ("right_hand", "left_hand")
"""Label keys of the ground-truth files, the subject's own hands; hand index 0 is right, 1 is left."""

ACTION_ID: dict[str, int] = {name: i for i, name in enumerate(ACTIONS)}
OBJECT_ID: dict[str, int] = {name: i for i, name in enumerate(OBJECTS)}
RELATION_ID: dict[str, int] = {name: i for i, name in enumerate(RELATIONS)}
TASK_ID: dict[str, int] = {name: i + 1 for i, name in enumerate(TASKS)}

_CONVERSE_PAIRS: tuple[tuple[str, str], ...] = (
    ("above", "below"),
    ("left of", "right of"),
    ("behind of", "in front of"),
    ("inside", "surround"),
)
"""The relations whose converse is another relation; every other relation is its own converse."""
_SWAP: dict[str, str] = {a: b for pair in _CONVERSE_PAIRS for a, b in (pair, pair[::-1])}

CONVERSE: tuple[int, ...] = tuple(RELATION_ID[_SWAP.get(name, name)] for name in RELATIONS)
"""``CONVERSE[r]`` is the relation that holds from object to subject when ``r`` holds from subject to object."""

# Mirroring (the left hand's view, :func:`bimanual_bench.graphs.mirror_classes` and ``mirror_bits``): the one table
# of what swaps. Everything not listed here is unchanged.
MIRROR_OBJECT: tuple[int, ...] = tuple(
    RIGHT_HAND if c == LEFT_HAND else LEFT_HAND if c == RIGHT_HAND else c for c in range(len(OBJECTS))
)
"""``MIRROR_OBJECT[c]``: the class an instance of class ``c`` has in the mirror image (LeftHand and RightHand swap)."""

MIRROR_EDGE: tuple[int, ...] = tuple(
    RELATION_ID["right of"]
    if r == RELATION_ID["left of"]
    else RELATION_ID["left of"]
    if r == RELATION_ID["right of"]
    else r
    for r in range(NUM_EDGE_FEATURES)
)
"""``MIRROR_EDGE[r]``: the edge feature that feature ``r`` becomes in the mirror image (*left of* and *right of*
swap; the other relations and the temporal bit stay)."""


def action_id(name: str) -> int:
    """Id of an action name; raises ``KeyError`` listing the valid names."""
    try:
        return ACTION_ID[name]
    except KeyError:
        raise KeyError(f"unknown action {name!r}; expected one of {list(ACTIONS)}") from None


def object_id(class_name: str) -> int:
    """Dataset id of a ``class_name``; raises ``KeyError`` listing the valid spellings."""
    try:
        return OBJECT_ID[class_name]
    except KeyError:
        raise KeyError(f"unknown class_name {class_name!r}; expected one of {list(OBJECTS)}") from None


def relation_id(name: str) -> int:
    """Id of a ``relation_name``; raises ``KeyError`` listing the valid names."""
    try:
        return RELATION_ID[name]
    except KeyError:
        raise KeyError(f"unknown relation_name {name!r}; expected one of {list(RELATIONS)}") from None
