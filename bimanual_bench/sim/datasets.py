"""The simulated datasets, by versioned id, and the recordings each one holds.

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


MINI_TASKS: tuple[int, ...] = (1, 3, 6, 9)
"""Tasks of the mini dataset: stirring and pouring, drinking, screwing, sawing (a thin object)."""
MINI_TAKES: tuple[int, ...] = (0, 1, 7)
"""Takes of the mini dataset: two for training and take 7, the paper's validation take."""

DEFAULT_SEED = 20200
"""Seed of every v1 dataset unless one is given."""

SIM_DATASETS: dict[str, SimDataset] = {
    d.id: d
    for d in (
        SimDataset(
            id="bimacs-sim-v1",
            keys=all_keys(),
            seed=DEFAULT_SEED,
            noise="default",
            description="The simulated KIT Bimanual Actions dataset: 6 subjects x 9 tasks x 10 takes (540 recordings).",
        ),
        SimDataset(
            id="bimacs-sim-mini-v1",
            keys=tuple(recording_key(s, t, k) for s in range(1, 7) for t in MINI_TASKS for k in MINI_TAKES),
            seed=DEFAULT_SEED,
            noise="default",
            description=(
                "A 72-recording subset of bimacs-sim-v1 (all 6 subjects, tasks 1, 3, 6, 9, takes 0, 1, 7; "
                "bit-identical to the same keys there) for tests and quick looks."
            ),
        ),
        SimDataset(
            id="bimacs-sim-clean-v1",
            keys=all_keys(),
            seed=DEFAULT_SEED,
            noise="noise_free",
            description="bimacs-sim-v1 without perception or annotation noise (the same scripts): for debugging.",
        ),
    )
}
"""The simulated datasets by id."""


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
