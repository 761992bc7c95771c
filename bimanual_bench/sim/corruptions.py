"""The robustness track's corrupted datasets: a simulated id's recordings regenerated with one failure raised.

A corruption (:data:`bimanual_bench.registry.CORRUPTIONS`) raises the terms it names of the id's
:class:`~.noise.NoiseParams` by its rule and severity; every other term stays the id's. Only perception is
regenerated differently: the script, scene and motion streams of a recording are the same, so its scripts, true boxes
and labels are the base id's own (:func:`bimanual_bench.sim.generate.simulate` draws them before perception).
Corrupted sets are generated on demand (about 9 s for the 540 recordings of ``bimacs-sim-v2`` on one core) and not
cached on disk: 50 sets of 166 MB would not be worth keeping.
"""

from __future__ import annotations

from dataclasses import replace

from ..registry import CorruptionSpec, check_severity, get_corruption
from .noise import NoiseParams

RATE_CAP = 0.95
"""The most a scaled rate (a fraction of frames, a probability) may reach."""
_RATES = {
    "miss_rate",
    "hand_miss_rate",
    "grasp_miss_rate",
    "confusion_rate",
    "first_confusion_prob",
    "thin_swallow_rate",
    "thin_swallow_held_rate",
}


def _scale(name: str, value, factor: float):
    cap = RATE_CAP if name in _RATES else float("inf")
    if isinstance(value, dict):
        return {k: min(cap, float(v) * factor) for k, v in value.items()}
    if isinstance(value, tuple):
        return tuple(min(cap, float(v) * factor) for v in value)
    return min(cap, float(value) * factor)


def corrupt(params: NoiseParams, corruption: str | CorruptionSpec, severity: int) -> NoiseParams:
    """``params`` with the terms of ``corruption`` raised to ``severity`` (1..5), every other term unchanged."""
    spec = corruption if isinstance(corruption, CorruptionSpec) else get_corruption(corruption)
    level = spec.level(check_severity(severity))
    out = {}
    for term in spec.terms:
        value = getattr(params, term)
        if spec.rule == "scale":
            out[term] = _scale(term, value, level)
        elif spec.rule == "toward_one":
            out[term] = tuple(float(v) + level * (1.0 - float(v)) for v in value)
        else:
            out[term] = type(value)(level)
    return replace(params, **out)


__all__ = ["RATE_CAP", "corrupt"]
