"""FixtureSet and DistanceEngine survive pickle (multiprocessing) and copy.

A copy of a set holds the same fixtures, groups, motions and counters but changes on its
own; a copy of an engine is built again from its construction arguments, so it answers as a
freshly built engine does, and neither shares buffers nor tracking state with the original.
"""

from __future__ import annotations

import copy
import pickle

import numpy as np
import pytest

from vfix.distance import DistanceEngine
from vfix.fixtures import Fixture, FixtureGroup, FixtureMotion, FixtureSet

CORNERS = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], dtype=float)
RNG = np.random.default_rng(7)
RADII = np.array([0.004, 0.0])


def _blob(centre, name: str) -> Fixture:
    points = np.vstack([CORNERS * 0.02, RNG.uniform(-0.02, 0.02, (30, 3))]) + centre
    return Fixture.from_points(points, merge_radius=1e-3, inflation=1.1, margin=1e-3, name=name)


def _set() -> FixtureSet:
    fixtures = FixtureSet([_blob([0.45, 0.0, 0.1], "liver"), _blob([0.5, 0.1, 0.05], "colon")])
    pieces = [CORNERS * 0.01 + [0.4, -0.1, 0.1], CORNERS * 0.01 + [0.4, -0.07, 0.1]]
    fixtures.add_group(FixtureGroup.from_pieces(pieces, name="kidney"))
    motion = FixtureMotion(translation_m=[0.0, 0.0, 0.002])
    fixtures.set_motion("kidney", motion)
    fixtures.set_motion("liver", FixtureMotion(translation_m=[0.001, 0.0, 0.0]))
    return fixtures


def _trajectory(n: int = 30) -> list[np.ndarray]:
    """Two capsules sweeping over the fixtures: close passes, so features change."""
    out = []
    for t in np.linspace(0.0, 1.0, n):
        tip = np.array([0.38 + 0.15 * t, -0.1 + 0.2 * t, 0.16 - 0.05 * t])
        out.append(np.array([[tip + [0.0, 0.0, 0.2], tip], [tip, tip + [0.03, 0.0, -0.02]]]))
    return out


def _same_fixtures(a: FixtureSet, b: FixtureSet) -> None:
    assert a.names == b.names and a.group_names == b.group_names
    assert (a.version, a.motion_version) == (b.version, b.motion_version)
    for fa, fb in zip(a, b, strict=True):
        assert np.array_equal(fa.vertices, fb.vertices)
        assert np.array_equal(fa.triangles, fb.triangles)
        assert np.array_equal(fa.key_points, fb.key_points)
        assert (fa.inflation, fa.margin) == (fb.inflation, fb.margin)
        ma, mb = a.motion(fa.name), b.motion(fb.name)
        assert np.array_equal(ma.rotation, mb.rotation)
        assert np.array_equal(ma.translation_m, mb.translation_m)
    for name in a.group_names:
        assert a.group(name).piece_names == b.group(name).piece_names


COPIES = {
    "pickle": lambda x: pickle.loads(pickle.dumps(x)),
    "deepcopy": copy.deepcopy,
    "copy": copy.copy,
}


@pytest.mark.parametrize("how", COPIES)
def test_a_fixture_set_copy_equals_the_original_and_changes_on_its_own(how):
    original = _set()
    clone = COPIES[how](original)
    _same_fixtures(clone, original)
    assert clone._lock is not original._lock  # its writers do not wait for the original's
    before = (original.names, original.version, original.motion_version)
    clone.add(_blob([0.6, 0.0, 0.1], "spleen"))
    clone.remove("colon")
    clone.remove_group("kidney")
    clone.set_motion("liver", FixtureMotion(translation_m=[0.0, 0.05, 0.0]))
    assert (original.names, original.version, original.motion_version) == before
    assert np.array_equal(original.motion("liver").translation_m, [0.001, 0.0, 0.0])
    assert original.group("kidney").piece_names == _set().group("kidney").piece_names
    assert "spleen" in clone and "spleen" not in original


ENGINES = {
    "brute": ("brute", {}),
    "tracker": ("tracker", {}),
    "tracker-culled": ("tracker", {"cull_distance_m": 0.03, "n_segments": 2}),
    "coal": ("coal", {"n_segments": 2}),
}


FIELDS = "distance point_on_segment point_on_fixture normal feature_type feature_index"


def _answers(result):
    return tuple(np.array(getattr(result, f)) for f in FIELDS.split())


def _assert_bit_equal(a, b) -> None:
    for x, y in zip(a, b, strict=True):
        assert np.array_equal(x, y, equal_nan=True)


@pytest.mark.parametrize("how", COPIES)
@pytest.mark.parametrize("config", ENGINES)
def test_an_engine_copy_answers_as_a_fresh_engine_and_leaves_the_original_alone(config, how):
    backend, kwargs = ENGINES[config]
    fixtures = _set()
    path = _trajectory()
    original = DistanceEngine(fixtures, backend, **kwargs)
    twin = DistanceEngine(fixtures, backend, **kwargs)  # the original's history, untouched
    for seg in path[:15]:
        kept = original.query(seg, RADII)
        twin.query(seg, RADII)
    held = _answers(kept)

    clone = COPIES[how](original)
    fresh = DistanceEngine(fixtures, backend, **kwargs)
    for seg in path[15:][::-1]:  # another path than the original's next one
        got = clone.query(seg, RADII)
        assert not np.shares_memory(got.distance, kept.distance)
        _assert_bit_equal(_answers(got), _answers(fresh.query(seg, RADII)))
        assert clone.last_fallback_count == fresh.last_fallback_count
    assert clone.fixture_names == original.fixture_names
    assert clone.fallback_count == fresh.fallback_count  # it started without the history

    _assert_bit_equal(_answers(kept), held)  # the original's last result is not overwritten
    for seg in path[15:]:
        _assert_bit_equal(_answers(original.query(seg, RADII)), _answers(twin.query(seg, RADII)))
        assert original.last_fallback_count == twin.last_fallback_count
    assert original.fallback_count == twin.fallback_count


@pytest.mark.parametrize("how", ["pickle", "deepcopy"])
def test_a_deep_engine_copy_watches_its_own_set_a_shallow_one_the_same(how):
    fixtures = _set()
    original = DistanceEngine(fixtures, "tracker")
    deep, shallow = COPIES[how](original), copy.copy(original)
    fixtures.add(_blob([0.6, 0.0, 0.1], "spleen"))
    seg = _trajectory()[0]
    assert "spleen" in original.query(seg, RADII).fixture_names
    assert "spleen" in shallow.query(seg, RADII).fixture_names
    assert "spleen" not in deep.query(seg, RADII).fixture_names
