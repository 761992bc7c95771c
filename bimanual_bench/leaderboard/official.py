"""Official and practice leaderboards: a dataset that is a subset of another (the mini datasets) is *practice*.

A practice board exists to try the submission path quickly; its numbers come from a handful of recordings and are
never comparable with an official board's. ``submit`` refuses a practice dataset unless asked for one
(``--practice``), and the index lists practice boards in their own table, below the official ones.
"""

from __future__ import annotations

from ..registry import SIM, SPECS, SimParameters

_FULL = SimParameters(seed=0, noise="")


def _full_recordings(sim: SimParameters) -> bool:
    return (sim.subjects, sim.tasks, sim.takes) == (_FULL.subjects, _FULL.tasks, _FULL.takes)


def practice_of(dataset_id: str) -> str | None:
    """The official dataset id a practice dataset is a subset of (``bimacs-sim-mini-v2`` -> ``bimacs-sim-v2``), or
    None when ``dataset_id`` is official itself (every recording of its version) or unknown."""
    spec = SPECS.get(dataset_id)
    if spec is None or spec.kind != SIM or _full_recordings(spec.sim):
        return None
    for other in SPECS.values():
        if (
            other.kind == SIM
            and other.leaderboard
            and _full_recordings(other.sim)
            and (other.sim.seed, other.sim.noise) == (spec.sim.seed, spec.sim.noise)
        ):
            return other.id
    return "a full dataset"


def is_practice(dataset_id: str) -> bool:
    """Whether ``dataset_id``'s board is a practice board (a subset of another dataset)."""
    return practice_of(dataset_id) is not None


def practice_note(dataset_id: str) -> str:
    """One line saying what a practice board is, naming the official board it is not comparable with."""
    return (
        f"{dataset_id} is a practice dataset (a subset of {practice_of(dataset_id)}): its board is listed apart, and "
        f"its numbers are not comparable with {practice_of(dataset_id)}'s"
    )


__all__ = ["is_practice", "practice_note", "practice_of"]
