"""Bad input to the fixture pipeline gets a clear VfixError; the fixture file round-trips."""

from __future__ import annotations

import json

import numpy as np
import pytest

from vfix.errors import DegenerateHullError, FixtureFileError, InvalidInputError
from vfix.fixtures import (
    AT_REST,
    Fixture,
    FixtureGroup,
    FixtureSet,
    merge_points,
    save_fixtures,
    split_marks,
)
from vfix.fixtures.marking import simulate_marking
from vfix.geometry import Box

CORNERS = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], dtype=float)
MARKS = np.random.default_rng(0).normal(size=(60, 3)) * 0.02 + [0.1, 0.2, -0.3]


def _box(centre, half: float, name: str) -> Fixture:
    return Fixture.from_points(CORNERS * half + centre, merge_radius=1e-4, name=name)


def _set_with_a_group_between() -> FixtureSet:
    pieces = [CORNERS * 0.01 + [0.3, 0, 0], CORNERS * 0.01 + [0.3, 0.03, 0]]
    fixtures = FixtureSet([_box([0.4, 0, 0.1], 0.02, "A")])
    fixtures.add_group(FixtureGroup.from_pieces(pieces, name="g"))
    fixtures.add(_box([0.5, 0.1, 0.1], 0.02, "B"))
    return fixtures


@pytest.fixture(scope="module")
def organ(robot) -> Box:
    trocar = robot.description.trocar_in_base
    return Box(half_extents=[0.03, 0.02, 0.015], center_in_base=trocar + [0, 0.05, -0.24])


def _mark(robot, organ, **kwargs):
    return simulate_marking(robot, organ, robot.description.trocar_in_base, **kwargs)


# --- the fixture file -----------------------------------------------------------------


def test_save_load_keeps_the_order_of_fixtures_and_groups(tmp_path):
    fixtures = _set_with_a_group_between()
    fixtures.save(tmp_path / "f.json")
    loaded = FixtureSet.load(tmp_path / "f.json")
    assert loaded.names == fixtures.names == ("A", "g/0", "g/1", "B")
    assert loaded.group_names == ("g",) and loaded.version == 0


def test_constructor_refuses_key_points_outside_the_hull():
    hull = _box([0.4, 0, 0.1], 0.02, "A").hull
    with pytest.raises(InvalidInputError, match="key points must lie inside the hull"):
        Fixture("odd", hull, np.array([[1.0, 1.0, 1.0]]))


def test_save_refuses_duplicate_names_and_writes_nothing(tmp_path):
    a = _box([0.4, 0, 0.1], 0.02, "A")
    with pytest.raises(FixtureFileError, match=r"dup\.json.*duplicate fixture names \['A'\]"):
        save_fixtures(tmp_path / "dup.json", [a, a])
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("key, value", [("units", "mm"), ("frame", "camera")])
def test_load_refuses_units_or_frame_other_than_saved(tmp_path, key, value):
    path = tmp_path / "f.json"
    _set_with_a_group_between().save(path)
    doc = json.loads(path.read_text())
    doc[key] = value
    path.write_text(json.dumps(doc))
    with pytest.raises(FixtureFileError, match=rf"f\.json.*{key} is '{value}'"):
        FixtureSet.load(path)


def test_load_of_a_fixture_named_like_a_group_is_a_file_error_naming_the_file(tmp_path):
    path = tmp_path / "clash.json"
    _set_with_a_group_between().save(path)
    doc = json.loads(path.read_text())
    doc["fixtures"][0]["name"] = "g"
    path.write_text(json.dumps(doc))
    with pytest.raises(FixtureFileError, match=r"clash\.json.*group 'g' has the name of a fixture"):
        FixtureSet.load(path)


def test_save_of_a_non_iterable_is_a_file_error(tmp_path):
    with pytest.raises(FixtureFileError, match="must be iterables"):
        save_fixtures(tmp_path / "x.json", 5)


# --- inputs that escaped as TypeError, ValueError, IndexError, AttributeError ----------


@pytest.mark.parametrize("radius", ["0.01", None, True, 0.01 + 0j])
def test_split_marks_refuses_a_max_radius_that_is_no_real_number(radius):
    with pytest.raises(InvalidInputError, match="max_radius_m"):
        split_marks(MARKS, max_radius_m=radius)


@pytest.mark.parametrize(
    "points",
    [[[1, 2, 3], [1, 2]] * 5, [["a", "b", "c"]] * 5, MARKS + 1j],
    ids=["ragged", "str", "complex"],
)
def test_split_marks_refuses_ragged_text_and_complex_points(points):
    with pytest.raises(InvalidInputError, match="points must be an array of real numbers"):
        split_marks(points, max_radius_m=0.01)


@pytest.mark.parametrize("key_positions", [np.empty((0, 3)), [[0, 0, 0], [1, 2]]])
def test_simulate_marking_refuses_empty_or_ragged_key_positions(robot, organ, key_positions):
    with pytest.raises(InvalidInputError, match="key_positions"):
        _mark(robot, organ, n_points=5, key_positions=key_positions)


@pytest.mark.parametrize(
    "obstacles", [lambda organ: [organ], lambda organ: {"x": 3}], ids=["list", "no shape"]
)
def test_simulate_marking_refuses_obstacles_that_are_not_shapes_by_name(robot, organ, obstacles):
    with pytest.raises(InvalidInputError, match="obstacles"):
        _mark(robot, organ, n_points=16, obstacles=obstacles(organ))


def test_simulate_marking_refuses_a_bool_n_points(robot, organ):
    with pytest.raises(InvalidInputError, match="n_points"):
        _mark(robot, organ, n_points=True, key_positions=[[0.45, 0.05, 0.07]])


def test_simulate_marking_takes_a_numpy_int_n_points_as_an_int(robot, organ):
    key = [[0.45, 0.05, 0.07]]
    as_numpy = _mark(robot, organ, n_points=np.int64(2), key_positions=key)
    assert np.array_equal(
        as_numpy.points, _mark(robot, organ, n_points=2, key_positions=key).points
    )


def test_simulate_marking_blames_an_overflowing_noise_not_the_joint_angles(robot, organ):
    with pytest.raises(InvalidInputError, match=r"targets reach .*noise_m=1e\+300"):
        _mark(robot, organ, n_points=16, noise_m=1e300)


def test_set_motion_of_a_list_is_an_unknown_fixture():
    fixtures = FixtureSet([_box([0.4, 0, 0.1], 0.02, "A")])
    with pytest.raises(KeyError, match=r"no fixture named \['A'\]"):
        fixtures.set_motion(["A"], AT_REST)


def test_from_marks_takes_a_generator_of_mark_groups():
    group = FixtureGroup.from_marks((g for g in [MARKS]), name="q", merge_radius=1e-3)
    assert group.piece_names == ("q/0",)


def test_from_pieces_refuses_a_non_iterable():
    with pytest.raises(InvalidInputError, match="pieces must be an iterable"):
        FixtureGroup.from_pieces(5, name="q")


# --- values that were cast silently --------------------------------------------------


@pytest.mark.parametrize("radius", [np.complex128(0.01 + 1j), np.array([0.01])])
def test_merge_points_refuses_a_complex_or_array_radius(radius):
    with pytest.raises(InvalidInputError, match="merge radius must be a real number"):
        merge_points(MARKS, radius)


def test_from_points_refuses_a_complex_merge_radius():
    with pytest.raises(InvalidInputError, match="merge radius"):
        Fixture.from_points(MARKS, merge_radius=0.01 + 0j, name="x")


def test_merge_points_refuses_bool_and_text_items_of_an_object_array():
    rows = np.array([[True, "0.5", 0.0], *MARKS.tolist()], dtype=object)
    with pytest.raises(InvalidInputError, match="True is not a real number"):
        merge_points(rows, 1e-3)


# --- hull errors that blamed the wrong thing -------------------------------------------


@pytest.mark.filterwarnings("ignore::RuntimeWarning")  # numpy's, on the way to the error
def test_an_inflation_that_overflows_the_hull_is_refused_naming_it():
    with pytest.raises(InvalidInputError, match=r"inflation=1e\+308 .*overflows float64"):
        Fixture.from_points(MARKS, merge_radius=1e-3, inflation=1e308, name="x")


def test_a_hull_error_of_far_off_points_names_float64_rounding():
    far = np.random.default_rng(1).normal(size=(40, 3)) * 0.03 + 1e6  # a fine 3-D blob
    with pytest.raises(DegenerateHullError, match=r"1e\+06 m from the base frame origin"):
        Fixture.from_points(far, merge_radius=1e-3, inflation=1.15, margin=0.002, name="far")


def test_a_nan_mark_is_named_by_its_row():
    points = np.random.default_rng(0).normal(size=(8, 3)) * 0.01
    points[5, 1] = np.nan
    with pytest.raises(InvalidInputError, match=r"1 of 8 rows .*row 5"):
        Fixture.from_points(points, merge_radius=1e-3, name="organ")


def test_no_marks_at_all_says_to_mark_points_not_to_lower_the_radius():
    with pytest.raises(DegenerateHullError, match="no marked points") as error:
        Fixture.from_points(np.zeros((0, 3)), merge_radius=1e-3, name="organ")
    assert "merge_radius" not in str(error.value)


# --- numbers and key points: the message names the argument ----------------------------


@pytest.mark.parametrize(
    "kwargs, named",
    [
        ({"inflation": 0.9}, "inflation"),
        ({"inflation": np.inf}, "inflation"),
        ({"margin": -1e-3}, "margin"),
        ({"margin": 20.0}, "margin"),
    ],
)
def test_from_points_names_a_bad_inflation_or_margin(kwargs, named):
    with pytest.raises(InvalidInputError, match=rf"^{named} must") as error:
        Fixture.from_points(MARKS, merge_radius=1e-3, name="organ", **kwargs)
    other = ({"inflation", "margin"} - {named}).pop()
    assert other not in str(error.value)  # only the argument that is wrong


def test_from_points_takes_0d_arrays_and_numpy_scalars_as_the_number():
    want = Fixture.from_points(MARKS, merge_radius=1e-3, inflation=1.1, margin=1e-3, name="o")
    for spell in (np.array, np.float64):
        got = Fixture.from_points(
            MARKS, merge_radius=spell(1e-3), inflation=spell(1.1), margin=spell(1e-3), name="o"
        )
        assert np.array_equal(got.vertices, want.vertices)
        assert (got.inflation, got.margin) == (want.inflation, want.margin)
        assert type(got.inflation) is float and type(got.margin) is float
    for kwargs in ({"inflation": np.array([1.1])}, {"margin": np.array([1e-3])}):  # not one
        with pytest.raises(InvalidInputError, match=rf"^{next(iter(kwargs))} must be a"):
            Fixture.from_points(MARKS, merge_radius=1e-3, name="o", **kwargs)


def test_a_fixture_without_key_points_is_refused():
    fixture = Fixture.from_points(MARKS, merge_radius=1e-3, name="organ")
    with pytest.raises(InvalidInputError, match="'organ' has no key points"):
        Fixture("organ", fixture.hull, np.empty((0, 3)))
