"""The per-frame JSON writer's templates are byte-identical to ``json.dumps(indent=4, sort_keys=True)``."""

from __future__ import annotations

import json

from hypothesis import given
from hypothesis import strategies as st

from bimanual_bench.kit.jsonfiles import dump_frame_json

number = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.integers(-(10**20), 10**20))
name = st.text(max_size=12)
box = st.fixed_dictionaries({k: number for k in ("x0", "x1", "y0", "y1", "z0", "z1")})
obj = st.fixed_dictionaries(
    {
        "bounding_box": box,
        "certainty": number,
        "class_index": st.integers(-5, 20),
        "class_name": name,
        "colour": st.lists(st.integers(0, 255), min_size=3, max_size=3),
        "instance_name": name,
        "past_bounding_box": box,
    }
)
relation = st.fixed_dictionaries(
    {"object_index": st.integers(0, 50), "relation_name": name, "subject_index": st.integers(0, 50)}
)
# Near misses must fall back to json: a bool index, a float class index, a missing key, a 2-colour list.
near_miss = st.one_of(
    relation.map(lambda r: {**r, "object_index": True}),
    obj.map(lambda o: {**o, "class_index": 1.0}),
    obj.map(lambda o: {k: v for k, v in o.items() if k != "certainty"}),
    obj.map(lambda o: {**o, "colour": o["colour"][:2]}),
    obj.map(lambda o: {**o, "extra": 1}),
)


def _expected(value):
    return json.dumps(value, indent=4, sort_keys=True)


@given(st.lists(obj, max_size=4))
def test_objects_lists(entries):
    assert dump_frame_json(entries) == _expected(entries)


@given(st.lists(relation, max_size=6))
def test_relation_lists(entries):
    assert dump_frame_json(entries) == _expected(entries)


@given(st.lists(st.one_of(obj, relation, near_miss), min_size=1, max_size=4))
def test_mixed_and_near_miss_lists_fall_back(entries):
    assert dump_frame_json(entries) == _expected(entries)


def test_other_documents():
    for value in ([], {}, {"b": [1, 2.5, None], "a": "x"}, [[1], {"z": True}]):
        assert dump_frame_json(value) == _expected(value)
