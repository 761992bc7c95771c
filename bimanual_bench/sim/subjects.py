"""The six simulated subjects: how fast, how wide and how noisily each one moves, and where each one rests.

Speed and handedness are fitted to the real labels (:mod:`.calibration`: ``SUBJECT_SPEED``, ``DOMINANT_HAND``;
subject 3 is the left-handed one, so its hands' roles swap and its scene is mirrored). The rest is set by hand to
make the subjects visibly different, within what a person at a table does: motion amplitude (how far stirring
circles and wiping sweeps reach), hand size, where the hands rest, body height and position, and a noise level
that scales the perception noise (clothing, distance to the camera and skin tone change how clean the depth is).
"""

from __future__ import annotations

from dataclasses import dataclass

from .. import vocab
from .calibration import DOMINANT_HAND, SUBJECT_SPEED


@dataclass(frozen=True)
class Subject:
    """One simulated demonstrator (lengths in mm, in the camera frame of :mod:`.world`)."""

    name: str
    speed: float
    """Factor on every duration (>1: slower), fitted."""
    dominant: int
    """Hand index (0 = the subject's right hand, 1 = left) doing the tool actions, fitted."""
    amplitude: float
    """Factor on action motion amplitudes (stir circles, wipe sweeps, lift heights)."""
    hand_size: float
    """Edge of the hand's box in mm (keypoint extent)."""
    rest_spread: float
    """Half the distance between the resting hands (x)."""
    rest_depth: float
    """How far in front of the torso the hands rest (z)."""
    height: float
    """Offset of torso and head from the nominal body (y)."""
    body_x: float
    """Lateral position of the body (x)."""
    noise: float
    """Factor on the perception noise of this subject's recordings."""

    @property
    def support(self) -> int:
        return 1 - self.dominant

    @property
    def left_handed(self) -> bool:
        return self.dominant == 1


_HAND_DESIGN = {
    #            amplitude hand  spread depth height body_x noise
    "subject_1": (1.10, 95.0, 230.0, 150.0, 10.0, -20.0, 1.15),
    "subject_2": (0.85, 85.0, 210.0, 170.0, -40.0, 15.0, 0.90),
    "subject_3": (1.00, 90.0, 250.0, 140.0, 30.0, 0.0, 1.00),
    "subject_4": (1.20, 100.0, 240.0, 160.0, 60.0, 30.0, 1.05),
    "subject_5": (0.90, 85.0, 220.0, 180.0, -60.0, -10.0, 0.85),
    "subject_6": (1.05, 95.0, 260.0, 150.0, 20.0, 10.0, 1.10),
}

SUBJECTS: dict[str, Subject] = {
    name: Subject(
        name=name,
        speed=SUBJECT_SPEED[name],
        dominant=vocab.HANDS.index(DOMINANT_HAND[name]),
        amplitude=a,
        hand_size=h,
        rest_spread=sp,
        rest_depth=d,
        height=ht,
        body_x=bx,
        noise=nz,
    )
    for name, (a, h, sp, d, ht, bx, nz) in _HAND_DESIGN.items()
}
"""The six subjects by folder name (``subject_1`` ... ``subject_6``)."""
