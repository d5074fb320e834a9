"""FixtureSet changes, versioning, and the fixture file (exact round trip, corrupt files)."""

from __future__ import annotations

import json
import os
import re
from pathlib import Path

import numpy as np
import pytest

from vfix.errors import (
    DuplicateFixtureError,
    FixtureFileError,
    InvalidInputError,
    UnknownFixtureError,
)
from vfix.fixtures import Fixture, FixtureSet, load_fixtures

CENTRES = np.array([[0, 0, 0], [0.1, 0, 0], [0, 0.1, 0], [0.03, 0.03, 0.08], [0.05, 0.05, -0.04]])


def _fixture(name: str, shift: float = 0.0, seed: int = 0, **kwargs) -> Fixture:
    rng = np.random.default_rng(seed)
    marks = np.vstack([c + shift + rng.normal(scale=0.001, size=(12, 3)) for c in CENTRES])
    return Fixture.from_points(marks, merge_radius=0.01, name=name, **kwargs)


@pytest.fixture
def fset() -> FixtureSet:
    return FixtureSet([_fixture("liver"), _fixture("stomach", 0.2, 1, inflation=1.1, margin=1e-3)])


def _state(s: FixtureSet) -> tuple:
    return s.version, s.names, tuple(id(f) for f in s)


def test_changes_bump_the_version_and_keep_insertion_order(fset):
    assert fset.version == 0 and len(fset) == 2 and fset.names == ("liver", "stomach")
    spleen = _fixture("spleen", -0.2)
    fset.add(spleen)
    assert fset.version == 1 and fset.names == ("liver", "stomach", "spleen")
    assert fset.get("spleen") is spleen and fset["spleen"] is spleen and "spleen" in fset
    new_liver = _fixture("liver", 0.01)
    assert fset.replace(new_liver) is not new_liver
    assert fset.version == 2 and fset.names == ("liver", "stomach", "spleen")
    assert fset.get("liver") is new_liver
    assert fset.remove("stomach").name == "stomach"
    assert fset.version == 3 and [f.name for f in fset] == ["liver", "spleen"]
    assert "stomach" not in fset and [] not in fset
    assert fset.snapshot() == (3, (new_liver, spleen))


@pytest.mark.parametrize(
    "change, error",
    [
        (lambda s: s.add(_fixture("liver", 0.3)), DuplicateFixtureError),
        (lambda s: s.add("liver"), InvalidInputError),
        (lambda s: s.add(None), InvalidInputError),
        (lambda s: s.remove("kidney"), UnknownFixtureError),
        (lambda s: s.remove(["liver"]), UnknownFixtureError),
        (lambda s: s.replace(_fixture("kidney")), UnknownFixtureError),
        (lambda s: s.replace(object()), InvalidInputError),
        (lambda s: s.get("kidney"), UnknownFixtureError),
        (lambda s: s.get(["unhashable"]), UnknownFixtureError),
    ],
)
def test_every_bad_change_raises_its_error_and_leaves_the_set_unchanged(fset, change, error):
    before = _state(fset)
    with pytest.raises(error):
        change(fset)
    assert _state(fset) == before


def test_unknown_name_lists_the_valid_names_and_is_a_key_error(fset):
    with pytest.raises(KeyError, match=r"no fixture named 'kidney'; valid names: \['liver', "):
        fset.get("kidney")


def test_constructor_rejects_duplicates_and_non_fixtures():
    with pytest.raises(DuplicateFixtureError):
        FixtureSet([_fixture("a"), _fixture("a", 0.2)])
    with pytest.raises(InvalidInputError):
        FixtureSet([_fixture("a"), 3])
    assert len(FixtureSet()) == 0 and FixtureSet().names == ()


def _assert_bit_equal(a: np.ndarray, b: np.ndarray) -> None:
    assert a.dtype == b.dtype and a.shape == b.shape
    assert np.array_equal(a.view(np.uint8), b.view(np.uint8))


def test_save_load_round_trip_is_bit_exact(fset, tmp_path):
    # Awkward floats: no short decimal form, signed zero, subnormal-scale, 17 digits.
    odd = np.array([[0.1 + 0.2, -0.0, 1e-310], [np.pi / 7, 2.0**-40, -1.0000000000000002]])
    marks = np.vstack([_fixture("x").key_points, odd + 0.05])
    fset.add(Fixture.from_points(marks, merge_radius=1e-9, inflation=1.1 + 1e-15, name="odd"))
    path = tmp_path / "fixtures.json"
    fset.save(path)
    loaded = FixtureSet.load(path)
    assert loaded.names == fset.names and loaded.version == 0
    for a, b in zip(fset, loaded, strict=True):
        assert (a.name, a.inflation, a.margin) == (b.name, b.inflation, b.margin)
        _assert_bit_equal(a.key_points, b.key_points)
        for field in a.hull.__dataclass_fields__:
            _assert_bit_equal(getattr(a.hull, field), getattr(b.hull, field))
    doc = json.loads(path.read_text())
    assert (doc["format"], doc["version"]) == ("vfix-fixtures", 1)
    assert len(path.read_text().splitlines()) > sum(len(f.vertices) for f in fset)  # row/line
    assert [p.name for p in tmp_path.iterdir()] == ["fixtures.json"]  # no temp file left


def test_empty_set_round_trips(tmp_path):
    FixtureSet().save(tmp_path / "empty.json")
    assert len(FixtureSet.load(tmp_path / "empty.json")) == 0


def _corrupt(doc: dict, path: list, value) -> dict:
    target = doc
    for key in path[:-1]:
        target = target[key]
    if value is KeyError:
        del target[path[-1]]
    else:
        target[path[-1]] = value
    return doc


BAD_EDITS = {
    "wrong version": (["version"], 2),
    "version as str": (["version"], "1"),
    "wrong format": (["format"], "other"),
    "no fixtures": (["fixtures"], KeyError),
    "fixtures not list": (["fixtures"], {"a": 1}),
    "fixture not object": (["fixtures", 0], [1, 2]),
    "missing name": (["fixtures", 0, "name"], KeyError),
    "name not str": (["fixtures", 0, "name"], 5),
    "empty name": (["fixtures", 0, "name"], ""),
    "inflation str": (["fixtures", 0, "inflation"], "1.15"),
    "inflation bool": (["fixtures", 0, "inflation"], True),
    "inflation < 1": (["fixtures", 0, "inflation"], 0.5),
    "margin < 0": (["fixtures", 0, "margin"], -1.0),
    "missing key points": (["fixtures", 0, "key_points"], KeyError),
    "point as str": (["fixtures", 0, "key_points", 0, 1], "0.1"),
    "point short": (["fixtures", 0, "key_points", 0], [0.0, 0.1]),
    "huge float": (["fixtures", 0, "hull_vertices", 0, 0], 10**400),
    "vertices not list": (["fixtures", 0, "hull_vertices"], "[]"),
    "float index": (["fixtures", 0, "hull_triangles", 0, 0], 0.0),
    "bool index": (["fixtures", 0, "hull_triangles", 0, 0], True),
    "index out of range": (["fixtures", 0, "hull_triangles", 0, 0], 10**6),
    "negative index": (["fixtures", 0, "hull_triangles", 0, 0], -1),
    "dropped triangle": (["fixtures", 0, "hull_triangles", 0], None),
    "duplicate name": (["fixtures", 1, "name"], "liver"),
    "key point outside": (["fixtures", 0, "key_points", 0], [5.0, 5.0, 5.0]),
    "moved vertex": (["fixtures", 0, "hull_vertices", 0], [0.0, 0.0, 0.0]),
}


@pytest.mark.parametrize("edit", list(BAD_EDITS), ids=list(BAD_EDITS))
def test_bad_files_raise_file_error_naming_path(fset, tmp_path, edit):
    path = tmp_path / "f.json"
    fset.save(path)
    doc = json.loads(path.read_text())
    where, value = BAD_EDITS[edit]
    if edit == "dropped triangle":
        doc["fixtures"][0]["hull_triangles"].pop(0)
    elif edit == "moved vertex":  # inside the hull now: the mesh is no longer convex
        doc["fixtures"][0]["hull_vertices"][0] = np.mean(fset.get("liver").vertices, 0).tolist()
    else:
        _corrupt(doc, where, value)
    path.write_text(json.dumps(doc))
    with pytest.raises(FixtureFileError, match=re.escape(str(path))):
        FixtureSet.load(path)


@pytest.mark.parametrize(
    "text",
    [
        "",
        "{",
        "[]",
        "null",
        '{"format": "vfix-fixtures", "version": 1, "fixtures": [{"name": "a", "inflation": NaN}]}',
        '{"format": "vfix-fixtures", "version": 1, "fixtures": [], "x": Infinity}',
        "\ufeff{}",
    ],
)
def test_garbage_text_raises_file_error(tmp_path, text):
    path = tmp_path / "g.json"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(FixtureFileError, match=r"g\.json"):
        load_fixtures(path)


def test_truncated_missing_and_binary_files(fset, tmp_path):
    path = tmp_path / "f.json"
    fset.save(path)
    data = path.read_bytes()
    for cut in np.linspace(1, len(data) - 3, 25).astype(int):
        (tmp_path / "t.json").write_bytes(data[:cut])
        with pytest.raises(FixtureFileError, match=r"t\.json"):
            FixtureSet.load(tmp_path / "t.json")
    with pytest.raises(FixtureFileError, match=r"missing\.json"):
        FixtureSet.load(tmp_path / "missing.json")
    with pytest.raises(FixtureFileError):
        FixtureSet.load(tmp_path)  # a directory
    (tmp_path / "b.json").write_bytes(b"\xff\xfe\x00garbage")
    with pytest.raises(FixtureFileError, match=r"b\.json"):
        FixtureSet.load(tmp_path / "b.json")


def test_failed_save_keeps_the_old_file_and_leaves_no_temp(fset, tmp_path, monkeypatch):
    path = tmp_path / "f.json"
    FixtureSet([_fixture("old")]).save(path)
    before = path.read_bytes()

    def broken_replace(src, dst):
        raise OSError("disk full")

    monkeypatch.setattr(os, "replace", broken_replace)
    with pytest.raises(FixtureFileError, match="disk full"):
        fset.save(path)
    assert path.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["f.json"]
    with pytest.raises(FixtureFileError, match="cannot write"):
        fset.save(Path(tmp_path) / "no_such_dir" / "f.json")
