"""The simulated world, in the dataset's camera frame: table, body, objects and where each task lays them out.

Axes and units are the real 3D data's (kit-format.md): millimetres, +x image-right, +y up, +z toward the camera,
after the camera-tilt correction. The camera stands about 1.3 m in front of the table's centre; the table top is
near y = -800 with its centre at z = -1300 (the cam-norm example's offsets); objects sit at z of about -1000 to
-1450; the subject stands behind the table (z below -1680) facing the camera, so the subject's **right** hand is
image-left (smaller x). A left-handed subject's scene is mirrored about the body so the dominant hand still finds
its tools on its own side.

Object sizes are full box extents ``(x, y, z)`` in their resting pose; tools lie flat, containers stand.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import vocab
from .subjects import Subject

TABLE_CENTRE_Z = -1300.0
TABLE_HALF_X = 480.0
TABLE_HALF_Z = 320.0
TABLE_TOP_Y = -800.0
TORSO_FRONT_Z = -1690.0
TORSO_DEPTH = 190.0
TORSO_HALF_WIDTH = 175.0
SHOULDER_Y = -380.0
MOUTH_Y = -230.0
CAMERA_TILT_DEG = 19.0

OBJECT_SIZE: dict[str, tuple[float, float, float]] = {
    "bowl": (165.0, 75.0, 165.0),
    "knife": (220.0, 22.0, 32.0),
    "screwdriver": (180.0, 30.0, 30.0),
    "cuttingboard": (320.0, 22.0, 220.0),
    "whisk": (270.0, 62.0, 62.0),
    "hammer": (300.0, 36.0, 110.0),
    "bottle": (76.0, 260.0, 76.0),
    "cup": (86.0, 100.0, 86.0),
    "banana": (190.0, 40.0, 70.0),
    "cereals": (200.0, 290.0, 70.0),
    "sponge": (110.0, 45.0, 75.0),
    "woodenwedge": (180.0, 70.0, 100.0),
    "saw": (440.0, 26.0, 120.0),
    "harddrive": (102.0, 26.0, 147.0),
}
"""Full box extents of each object class at rest, mm."""

UPRIGHT_TOOLS = frozenset({"whisk", "screwdriver"})
"""Tools that are held upright while used (stir, screw): their long x extent turns into height."""

THIN_OBJECTS = frozenset({"hammer", "saw"})
"""Objects whose box the pipeline sometimes replaces by the subject's abdomen (the bigger depth cluster)."""

KITCHEN_TASKS = frozenset(vocab.TASKS[:5])
KITCHEN_OBJECTS = ("bowl", "cup", "bottle", "sponge", "cereals", "banana", "knife", "whisk", "cuttingboard")
WORKSHOP_OBJECTS = ("hammer", "saw", "screwdriver", "woodenwedge", "harddrive")


def _palette(class_index: int) -> tuple[int, int, int]:
    """The detector's drawing colour of a class index: fully saturated hues stepped around the colour wheel."""
    hue = (class_index * 83) % 360
    c = 255.0
    x = c * (1 - abs((hue / 60.0) % 2 - 1))
    r, g, b = [(c, x, 0), (x, c, 0), (0, c, x), (0, x, c), (x, 0, c), (c, 0, x)][int(hue // 60) % 6]
    return int(round(r)), int(round(g)), int(round(b))


CLASS_COLOUR: np.ndarray = np.array(
    [_palette(ci) for ci in vocab.DETECTOR_CLASS_INDEX[:14]] + [[255, 0, 255], [255, 255, 0]], dtype=np.uint8
)
"""``colour`` written for each dataset class id (hands: magenta left, yellow right)."""

DETECTOR_CLASS: np.ndarray = np.array(vocab.DETECTOR_CLASS_INDEX, dtype=np.int16)
"""``class_index`` written for each dataset class id (hands 0)."""

# Task layouts: (label, class, d, z) with d the lateral offset from the body toward the *dominant* hand's side.
# Labels are unique within a scene ("bowl_b" is task 2's second bowl); "optional" objects appear only when the
# recording's scripts use them.
TASK_LAYOUT: dict[str, tuple[tuple[str, str, float, float], ...]] = {
    "task_1_k_cooking": (("bowl", "bowl", 0.0, -1300.0), ("whisk", "whisk", 230.0, -1230.0),
                         ("bottle", "bottle", -250.0, -1250.0)),
    "task_2_k_cooking_with_bowls": (("bowl", "bowl", 20.0, -1300.0), ("bowl_b", "bowl", -320.0, -1230.0),
                                    ("whisk", "whisk", 230.0, -1230.0)),
    "task_3_k_pouring": (("bottle", "bottle", 200.0, -1260.0), ("cup", "cup", -60.0, -1250.0)),
    "task_4_k_wiping": (("sponge", "sponge", 270.0, -1190.0), ("bowl", "bowl", -60.0, -1310.0),
                        ("cup", "cup", -210.0, -1180.0)),
    "task_5_k_cereals": (("bowl", "bowl", -130.0, -1330.0), ("cuttingboard", "cuttingboard", 90.0, -1220.0),
                         ("banana", "banana", 90.0, -1220.0), ("knife", "knife", 320.0, -1170.0),
                         ("cereals", "cereals", -340.0, -1300.0), ("bottle", "bottle", -300.0, -1120.0)),
    "task_6_w_hard_drive": (("harddrive", "harddrive", 0.0, -1280.0), ("screwdriver", "screwdriver", 230.0, -1200.0)),
    "task_7_w_free_hard_drive": (("harddrive", "harddrive", -200.0, -1250.0),
                                 ("screwdriver", "screwdriver", 230.0, -1200.0)),
    "task_8_w_hammering": (("woodenwedge", "woodenwedge", -40.0, -1250.0), ("hammer", "hammer", 240.0, -1180.0)),
    "task_9_w_sawing": (("woodenwedge", "woodenwedge", 0.0, -1250.0), ("saw", "saw", 250.0, -1180.0)),
}  # fmt: skip

OPTIONAL_SPOTS: tuple[tuple[float, float], ...] = (
    (-330.0, -1130.0), (60.0, -1140.0), (-120.0, -1120.0), (330.0, -1380.0), (-360.0, -1400.0), (150.0, -1400.0),
)  # fmt: skip
"""Free table spots (d, z) for objects a recording's scripts use beyond its task's layout."""

DISTRACTOR_SPOTS: tuple[tuple[float, float], ...] = (
    (-390.0, -1040.0), (-200.0, -1010.0), (180.0, -1020.0), (390.0, -1050.0), (400.0, -1450.0), (-400.0, -1480.0),
)  # fmt: skip
"""Table spots (d, z) for distractors: along the camera-side edge and at the far ends, out of the task's way."""

MAIN_CONTAINER: dict[str, str] = {
    "task_1_k_cooking": "bowl",
    "task_2_k_cooking_with_bowls": "bowl",
    "task_3_k_pouring": "cup",
    "task_4_k_wiping": "bowl",
    "task_5_k_cereals": "bowl",
}
"""What is stirred in and poured into, per kitchen task."""

WORK_PIECE: dict[str, str] = {
    "task_5_k_cereals": "cuttingboard",
    "task_6_w_hard_drive": "harddrive",
    "task_7_w_free_hard_drive": "harddrive",
    "task_8_w_hammering": "woodenwedge",
    "task_9_w_sawing": "woodenwedge",
}
"""What cutting, screwing, hammering and sawing act on, per task."""


@dataclass(frozen=True)
class SceneObject:
    """One physical object of a recording's scene."""

    label: str
    class_name: str
    size: np.ndarray
    home: np.ndarray
    """Centre at rest, mm."""
    distractor: bool = False

    @property
    def class_id(self) -> int:
        return vocab.OBJECT_ID[self.class_name]


@dataclass(frozen=True)
class Body:
    """The subject's body in a recording: the boxes the pipeline can mistake for objects, and rest poses."""

    torso: np.ndarray
    """Abdomen box (x0, x1, y0, y1, z0, z1) above the table: the cluster that swallows thin objects."""
    mouth: np.ndarray
    rest: np.ndarray
    """[2, 3] resting hand centres (right, left)."""
    hand_size: float
    table_y: float
    table_x: float
    dom_sign: float
    """+1 if the dominant hand's side is +x (left-handed subject), else -1."""


def make_body(subject: Subject, table_y: float, rng: np.random.Generator) -> Body:
    bx = subject.body_x + rng.normal(0.0, 15.0)
    front = TORSO_FRONT_Z + rng.normal(0.0, 15.0)
    torso = np.array(
        [
            bx - TORSO_HALF_WIDTH,
            bx + TORSO_HALF_WIDTH,
            table_y + 20.0,
            SHOULDER_Y + subject.height,
            front - TORSO_DEPTH,
            front,
        ]
    )
    mouth = np.array([bx, MOUTH_Y + subject.height, front + 30.0])
    y = table_y + subject.hand_size / 2 + 5.0
    z = front + subject.rest_depth
    rest = np.array([[bx - subject.rest_spread, y, z], [bx + subject.rest_spread, y, z]])
    rest += rng.normal(0.0, 10.0, size=rest.shape) * np.array([1.0, 0.2, 1.0])
    return Body(
        torso=torso,
        mouth=mouth,
        rest=rest,
        hand_size=subject.hand_size,
        table_y=table_y,
        table_x=bx,
        dom_sign=1.0 if subject.left_handed else -1.0,
    )


def _placed(label: str, cls: str, d: float, z: float, body: Body, jitter: np.ndarray, **kw) -> SceneObject:
    size = np.array(OBJECT_SIZE[cls])
    x = body.table_x + body.dom_sign * d + jitter[0]
    home = np.array([x, body.table_y + size[1] / 2, z + jitter[1]])
    return SceneObject(label=label, class_name=cls, size=size, home=home, **kw)


def build_scene(
    task: str, used_classes: set[str], body: Body, rng: np.random.Generator, *, max_distractors: int = 3
) -> list[SceneObject]:
    """The objects of one recording: the task's layout, what the scripts use beyond it, and 0..3 distractors."""
    objects: list[SceneObject] = []
    present: set[str] = set()
    board = None
    for label, cls, d, z in TASK_LAYOUT[task]:
        if cls == "banana" and board is not None:  # the banana lies on the cutting board
            size = np.array(OBJECT_SIZE[cls])
            home = board.home + np.array([rng.normal(0, 20), (board.size[1] + size[1]) / 2, rng.normal(0, 15)])
            obj = SceneObject(label=label, class_name=cls, size=size, home=home)
        else:
            obj = _placed(label, cls, d, z, body, rng.normal(0.0, 25.0, size=2))
        if cls == "cuttingboard":
            board = obj
        objects.append(obj)
        present.add(cls)
    spots = list(OPTIONAL_SPOTS)
    for cls in sorted(used_classes - present):
        d, z = spots.pop(int(rng.integers(len(spots))))
        objects.append(_placed(cls, cls, d, z, body, rng.normal(0.0, 20.0, size=2)))
        present.add(cls)
    pool = [c for c in (KITCHEN_OBJECTS if task in KITCHEN_TASKS else WORKSHOP_OBJECTS) if c not in present]
    n = int(rng.integers(0, max_distractors + 1)) if pool else 0
    chosen = rng.choice(len(pool), size=min(n, len(pool)), replace=False) if n else []
    dspots = rng.choice(len(DISTRACTOR_SPOTS), size=len(chosen), replace=False) if len(chosen) else []
    for c, s in zip(chosen, dspots):
        cls = pool[int(c)]
        d, z = DISTRACTOR_SPOTS[int(s)]
        objects.append(_placed(f"{cls}_distractor", cls, d, z, body, rng.normal(0.0, 20.0, size=2), distractor=True))
    return objects
