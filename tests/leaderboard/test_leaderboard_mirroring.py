"""The entries' ``mirroring`` field (issue #33): optional, checked, ``lateral-bits`` where absent (v1's entries),
shown under the rendered table."""

from __future__ import annotations

import json
from pathlib import Path
from types import SimpleNamespace

import pytest

from bimanual_bench.leaderboard.meta import MetadataError, meta_problems, mirroring_of, validate_meta
from bimanual_bench.leaderboard.render import mirroring_note

REPO = Path(__file__).resolve().parents[2]
V1 = REPO / "leaderboards" / "bimacs-sim-v1"


def _v1_meta() -> dict:
    return json.loads((V1 / "centroids" / "meta.json").read_text())


RERUN_V1 = {"reference", "no-temporal"}
"""v1 entries re-run with three seeds (#32) after ``mirror-image`` became the default; symbolic models, which the rule
does not change. Every other v1 entry predates the field."""


def test_v1_entries_state_their_rule():
    metas = {p.parent.name: json.loads(p.read_text()) for p in sorted(V1.glob("*/meta.json"))}
    assert "centroids" in metas and len(metas) > 5 and RERUN_V1 <= set(metas)
    for name, meta in metas.items():
        if name in RERUN_V1:
            assert meta["mirroring"] == "mirror-image" == mirroring_of(meta), name
        else:
            assert "mirroring" not in meta and mirroring_of(meta) == "lateral-bits", name


def test_the_field_is_checked():
    meta = _v1_meta()
    assert meta_problems(meta) == []
    for rule in ("mirror-image", "lateral-bits"):
        assert validate_meta({**meta, "mirroring": rule})["mirroring"] == rule
        assert mirroring_of({**meta, "mirroring": rule}) == rule
    with pytest.raises(MetadataError, match=r"field 'mirroring' must be one of \['mirror-image', 'lateral-bits'\]"):
        validate_meta({**meta, "mirroring": "flip"})


def _entry(name: str, top1: float, **meta) -> SimpleNamespace:
    return SimpleNamespace(name=name, meta=meta, scores={"top1_macro_f1": top1, "top3_macro_f1": 0.5})


def test_the_note_lists_each_rule_with_its_entries_best_first():
    entries = [
        _entry("old", 0.4),
        _entry("new-b", 0.5, mirroring="mirror-image"),
        _entry("new-a", 0.6, mirroring="mirror-image"),
    ]
    note = mirroring_note(entries)
    assert note == (
        "Mirroring of the left hand's view (`mirroring` in `meta.json`, `lateral-bits` where absent): "
        "`lateral-bits` (v1's rule: hand one-hots and *left of*/*right of* swapped, boxes unchanged): old; "
        "`mirror-image` (the mirror image: boxes reflected in x too): new-a, new-b."
    )


def test_the_committed_table_states_v1s_rule():
    readme = (V1 / "README.md").read_text()
    line = next(x for x in readme.splitlines() if x.startswith("Mirroring of the left hand's view"))
    lateral, image = line.split("`lateral-bits` (v1's rule: hand one-hots and *left of*/*right of* swapped, boxes")[
        1
    ].split("; `mirror-image` (the mirror image: boxes reflected in x too): ")
    assert "centroids" in lateral.split(": ", 1)[1].rstrip(".").split(", ")
    assert sorted(image.rstrip(".").split(", ")) == sorted(RERUN_V1)
    assert mirroring_note([_entry("a", 0.1, mirroring="mirror-image")]).endswith(
        "every entry used `mirror-image` (the mirror image: boxes reflected in x too)."
    )
