"""The simulated datasets, by versioned id, and the recordings each one holds.

The ids and their parameters (seed, noise preset, recording subset, hence their keys: ``SimParameters.keys``) are the
``kind="sim"`` specs of :mod:`bimanual_bench.registry` (:func:`~bimanual_bench.registry.get_sim_spec`), the one table
of them; this module adds the real dataset's keys, the recordings' frame rates and the check of a key.

A dataset id names one frozen generator output: the same id and seed give bit-identical recordings on any machine
with the same numpy. **Changing what the generator produces for an id (the calibration table, the world, the noise
parameters, the way random numbers are drawn) requires a new id version** (``bimacs-sim-v2``, ...); old ids must
keep producing what they always did, or be retired.

A recording's content depends only on the dataset family's generator, the seed and the recording key: the mini
dataset's recordings are bit-identical to the same keys of the full dataset.
"""

from __future__ import annotations

from ..errors import BimanualBenchError
from ..recording import parse_key
from ..registry import DEFAULT_SEED, MINI_TAKES, MINI_TASKS, get_sim_spec, recording_key
from .calibration import SUBJECT_1_30_FPS


class UnknownRecordingError(BimanualBenchError, KeyError):
    """A recording key that is not in the simulated dataset asked for."""

    def __str__(self) -> str:
        return str(self.args[0])


def all_keys() -> tuple[str, ...]:
    """The 540 keys of the real dataset, in the KIT tools' recording-number order."""
    return tuple(recording_key(s, t, k) for s in range(1, 7) for t in range(1, 10) for k in range(10))


_THIRTY = frozenset(SUBJECT_1_30_FPS)


def recording_fps(key: str) -> int:
    """Frame rate of a recording: 15 for 83 of subject 1's 90 recordings (the real dataset's), else 30."""
    subject, task, take = parse_key(key)
    if subject == 1 and (task, take) not in _THIRTY:
        return 15
    return 30


def check_keys(dataset_id: str, keys) -> None:
    """Raise :class:`UnknownRecordingError` for the first key that is not a recording of the dataset."""
    all_of = get_sim_spec(dataset_id).sim.keys
    known = set(all_of)
    for key in keys:
        if key not in known:
            raise UnknownRecordingError(
                f"{key!r} is not a recording of {dataset_id} ({len(all_of)} recordings, keys like {all_of[0]!r})"
            )


__all__ = [
    "DEFAULT_SEED",
    "MINI_TAKES",
    "MINI_TASKS",
    "UnknownRecordingError",
    "all_keys",
    "check_keys",
    "recording_fps",
    "recording_key",
]
