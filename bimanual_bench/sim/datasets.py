"""The simulated datasets, by versioned id, and the recordings each one holds.

The ids and their parameters (seed, noise preset, recording subset) are the ``kind="sim"`` specs of
:mod:`bimanual_bench.registry`; this module spells out their recording keys and frame rates.

A dataset id names one frozen generator output: the same id and seed give bit-identical recordings on any machine
with the same numpy. **Changing what the generator produces for an id (the calibration table, the world, the noise
parameters, the way random numbers are drawn) requires a new id version** (``bimacs-sim-v2``, ...); old ids must
keep producing what they always did, or be retired.

A recording's content depends only on the dataset family's generator, the seed and the recording key: the mini
dataset's recordings are bit-identical to the same keys of the full dataset.
"""

from __future__ import annotations

from dataclasses import dataclass

from .. import vocab
from ..errors import BimanualBenchError
from ..recording import parse_key
from ..registry import DEFAULT_SEED, MINI_TAKES, MINI_TASKS, SIM, SPECS
from .calibration import SUBJECT_1_30_FPS


class UnknownDatasetError(BimanualBenchError, KeyError):
    """A simulated dataset id that does not exist; the message lists the known ids."""

    def __str__(self) -> str:  # KeyError would quote the message
        return str(self.args[0])


class UnknownRecordingError(BimanualBenchError, KeyError):
    """A recording key that is not in the simulated dataset asked for."""

    def __str__(self) -> str:
        return str(self.args[0])


@dataclass(frozen=True)
class SimDataset:
    """One versioned simulated dataset: its recordings, default seed and noise preset."""

    id: str
    keys: tuple[str, ...]
    seed: int
    noise: str
    description: str

    def __len__(self) -> int:
        return len(self.keys)


def recording_key(subject: int, task: int, take: int) -> str:
    """``subject_<s>/<task folder>/take_<k>`` from 1-based subject and task ids and a 0-based take."""
    return f"{vocab.SUBJECTS[subject - 1]}/{vocab.TASKS[task - 1]}/{vocab.TAKES[take]}"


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


SIM_DATASETS: dict[str, SimDataset] = {
    spec.id: SimDataset(
        id=spec.id,
        keys=tuple(recording_key(s, t, k) for s in spec.sim.subjects for t in spec.sim.tasks for k in spec.sim.takes),
        seed=spec.sim.seed,
        noise=spec.sim.noise,
        description=spec.description,
    )
    for spec in SPECS.values()
    if spec.kind == SIM
}
"""The simulated datasets by id (from the registry's specs)."""


def get_dataset(dataset_id: str) -> SimDataset:
    """The dataset of an id; raises :class:`UnknownDatasetError` listing the known ids."""
    try:
        return SIM_DATASETS[dataset_id]
    except (KeyError, TypeError):
        raise UnknownDatasetError(
            f"unknown simulated dataset {dataset_id!r}; known ids: {', '.join(SIM_DATASETS)}"
        ) from None


def check_keys(dataset_id: str, keys) -> None:
    """Raise :class:`UnknownRecordingError` for the first key that is not a recording of the dataset."""
    ds = get_dataset(dataset_id)
    known = set(ds.keys)
    for key in keys:
        if key not in known:
            raise UnknownRecordingError(
                f"{key!r} is not a recording of {dataset_id} ({len(ds)} recordings, keys like {ds.keys[0]!r})"
            )


__all__ = [
    "DEFAULT_SEED",
    "MINI_TAKES",
    "MINI_TASKS",
    "SIM_DATASETS",
    "SimDataset",
    "UnknownDatasetError",
    "UnknownRecordingError",
    "all_keys",
    "check_keys",
    "get_dataset",
    "recording_fps",
    "recording_key",
]
