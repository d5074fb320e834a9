"""Property-based: bad input to the fixture layer's public API raises a VfixError.

ARCHITECTURE.md section 3: one error hierarchy, errors carry context. Whatever a caller
passes -- wrong shapes, wrong types, NaN/inf, empty arrays, unknown names, malformed
JSON, absurd values -- the public functions below raise a :class:`vfix.errors.VfixError`
subclass (never a bare numpy/scipy ``ValueError``, ``KeyError`` or ``TypeError``) with a
message, and a :class:`FixtureSet` is left exactly as it was (version, names, fixtures)
after every failed call. ``pytest.raises(VfixError)`` lets any other exception through,
so a bare one fails the test. Examples are derandomised so a run is reproducible.
"""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from vfix.errors import (
    DegenerateHullError,
    DuplicateFixtureError,
    FixtureFileError,
    InvalidInputError,
    UnknownFixtureError,
    VfixError,
)
from vfix.fixtures import Fixture, FixtureSet, coverage, merge_points
from vfix.geometry import Box, Capsule, ConvexHull, ConvexMesh, Ellipsoid, Sphere

SETTINGS = settings(
    max_examples=40,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.too_slow],
)

RNG = np.random.default_rng(0)
# Marks around 5 key positions a few centimetres apart (the paper's Figure 3b).
CENTRES = np.array([[0, 0, 0], [0.1, 0, 0], [0, 0.1, 0], [0.03, 0.03, 0.08], [0.05, 0.05, -0.04]])
MARKS = np.vstack([c + RNG.normal(scale=0.001, size=(8, 3)) for c in CENTRES])
LIVER = Fixture.from_points(MARKS, merge_radius=0.01, name="liver")
STOMACH = Fixture.from_points(MARKS + 0.2, merge_radius=0.01, inflation=1.2, name="stomach")
ORGAN = Box([0.02, 0.02, 0.02], center_in_base=[0.03, 0.03, 0.02])


def _raises_vfix(fn, *args, **kwargs) -> VfixError:
    """Call ``fn``; it must raise a VfixError with a message (anything else propagates)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # overflow on absurd magnitudes
        with pytest.raises(VfixError) as info:
            fn(*args, **kwargs)
    assert str(info.value).strip(), "errors must say what was wrong"
    return info.value


def _state(s: FixtureSet) -> tuple:
    return s.version, s.names, tuple(id(f) for f in s)


# --- strategies -----------------------------------------------------------------------

# Things that are not numbers or arrays of numbers at all.
junk = st.one_of(
    st.none(),
    st.text(max_size=6),
    st.binary(max_size=6),
    st.dictionaries(st.text(max_size=3), st.integers(), max_size=2),
    st.builds(object),
    st.sets(st.integers(), max_size=3),
)
non_finite = st.sampled_from([np.nan, np.inf, -np.inf])
finite = st.floats(allow_nan=False, allow_infinity=False)
small = st.floats(-1.0, 1.0, allow_nan=False)


@st.composite
def points_wrong_shape(draw) -> np.ndarray:
    shape = draw(hnp.array_shapes(min_dims=0, max_dims=3, min_side=0, max_side=5))
    assume(not (len(shape) == 2 and shape[1] == 3))
    return draw(hnp.arrays(np.float64, shape, elements=small))


@st.composite
def points_non_finite(draw) -> np.ndarray:
    n = draw(st.integers(1, 12))
    p = draw(hnp.arrays(np.float64, (n, 3), elements=small))
    i, j = draw(st.integers(0, n - 1)), draw(st.integers(0, 2))
    p[i, j] = draw(non_finite)
    return p


@st.composite
def points_wrong_dtype(draw) -> object:
    n = draw(st.integers(1, 8))
    kind = draw(st.sampled_from(["complex", "bool", "str", "ragged", "objects"]))
    real = draw(hnp.arrays(np.float64, (n, 3), elements=small))
    if kind == "complex":  # would lose its imaginary part silently
        return real + 1j * draw(st.floats(0.001, 1.0))
    if kind == "bool":
        return real > 0
    if kind == "str":
        return real.astype(str)
    if kind == "objects":  # a None among numbers
        rows = real.tolist()
        rows[draw(st.integers(0, n - 1))][0] = None
        return rows
    rows = real.tolist()
    rows[draw(st.integers(0, n - 1))] = draw(
        st.lists(small, max_size=5).filter(lambda r: len(r) != 3)
    )
    return rows


@st.composite
def points_absurd_magnitude(draw) -> np.ndarray:
    n = draw(st.integers(4, 12))
    p = draw(hnp.arrays(np.float64, (n, 3), elements=small))
    p[draw(st.integers(0, n - 1)), draw(st.integers(0, 2))] = draw(
        st.floats(1e151, 1.7e308) | st.floats(-1.7e308, -1e151)
    )
    return p


# Not a finite real (N, 3) array. Finite but absurd magnitudes are separate: only the
# functions that build hulls from them (merge_points, from_points) must reject them.
malformed_points = st.one_of(junk, points_wrong_shape(), points_non_finite(), points_wrong_dtype())
bad_points = malformed_points | points_absurd_magnitude()


def bad_number(low: float, *, strict: bool) -> st.SearchStrategy:
    """Not a finite real number ``> low`` (``strict``) or ``>= low``."""
    below = st.floats(max_value=low, exclude_max=not strict, allow_nan=False)
    return st.one_of(
        junk,
        st.booleans(),
        non_finite,
        below,
        st.complex_numbers(min_magnitude=0.1, max_magnitude=10).filter(lambda z: z.imag != 0),
        st.lists(st.floats(1.0, 2.0), min_size=0, max_size=3)
        .map(np.array)
        .filter(lambda a: a.size != 1),
    )


fixture_names = st.one_of(
    st.just(""), st.text(" \t\n", min_size=1, max_size=3), st.integers(), st.none(), st.binary()
)


# --- merge_points and Fixture.from_points --------------------------------------------


@SETTINGS
@given(points=bad_points)
def test_merge_points_bad_points(points):
    _raises_vfix(merge_points, points, 0.01)


@SETTINGS
@given(radius=bad_number(0.0, strict=True))
def test_merge_points_bad_radius(radius):
    assert isinstance(_raises_vfix(merge_points, MARKS, radius), InvalidInputError)


@SETTINGS
@given(points=hnp.arrays(np.float64, st.tuples(st.integers(0, 30), st.just(3)), elements=finite))
def test_merge_points_any_finite_points_give_finite_keys_or_an_error(points):
    # Any finite floats, subnormal to 1.7e308: finite key points, or the magnitude error.
    if np.abs(points).max(initial=0.0) > 1e150:
        _raises_vfix(merge_points, points, 0.01)
        return
    keys = merge_points(points, 0.01)
    assert keys.shape[1] == 3 and len(keys) <= len(points)
    assert np.all(np.isfinite(keys))


@SETTINGS
@given(points=bad_points)
def test_from_points_bad_points(points):
    _raises_vfix(Fixture.from_points, points, merge_radius=0.01, name="liver")


@pytest.mark.parametrize("points", [np.empty((0, 3)), np.empty((0,)), [], [[]], MARKS[:3]])
def test_from_points_empty_or_too_few(points):
    assert isinstance(
        _raises_vfix(Fixture.from_points, points, merge_radius=0.01, name="liver"),
        InvalidInputError | DegenerateHullError,
    )


@SETTINGS
@given(
    which=st.sampled_from(["merge_radius", "inflation", "margin"]),
    data=st.data(),
)
def test_from_points_bad_numbers(which, data):
    low, strict = {"merge_radius": (0.0, True), "inflation": (1.0, False)}.get(which, (0.0, False))
    value = data.draw(bad_number(low, strict=strict), label=which)
    kwargs = {"merge_radius": 0.01, "name": "liver", which: value}
    _raises_vfix(Fixture.from_points, MARKS, **kwargs)


@SETTINGS
@given(name=fixture_names)
def test_from_points_bad_name(name):
    assert isinstance(
        _raises_vfix(Fixture.from_points, MARKS, merge_radius=0.01, name=name), InvalidInputError
    )


@SETTINGS
@given(
    points=hnp.arrays(np.float64, st.tuples(st.integers(0, 12), st.just(3)), elements=finite),
    inflation=st.floats(1.0, 1e6),
    margin=st.floats(0.0, 1e6),
)
def test_from_points_any_finite_input_gives_a_valid_fixture_or_an_error(points, inflation, margin):
    # Degenerate, huge, tiny: a usable fixture (finite, containing its key points) or a
    # VfixError, never a numpy/scipy exception.
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        try:
            fx = Fixture.from_points(
                points, merge_radius=1e-3, inflation=inflation, margin=margin, name="x"
            )
        except VfixError as e:
            assert str(e)
            return
    assert np.all(np.isfinite(fx.vertices)) and np.all(np.isfinite(fx.hull.normals))
    diag = float(np.linalg.norm(np.ptp(fx.vertices, axis=0)))
    assert np.all(fx.contains(fx.key_points, tol=1e-9 * diag))


@SETTINGS
@given(
    which=st.sampled_from(["name", "hull", "key_points", "inflation", "margin"]),
    data=st.data(),
)
def test_fixture_constructor_bad_fields(which, data):
    bad = {
        "name": fixture_names,
        "hull": st.one_of(junk, st.just(LIVER), st.just(ORGAN)),
        "key_points": malformed_points,
        "inflation": bad_number(1.0, strict=False),
        "margin": bad_number(0.0, strict=False),
    }[which]
    fields = {
        "name": "liver",
        "hull": LIVER.hull,
        "key_points": LIVER.key_points,
        "inflation": 1.15,
        "margin": 0.0,
        which: data.draw(bad, label=which),
    }
    _raises_vfix(Fixture, **fields)


# --- FixtureSet: every failed call leaves it unchanged -------------------------------


def _fresh_set() -> FixtureSet:
    return FixtureSet([LIVER, STOMACH])


not_a_fixture = st.one_of(junk, st.integers(), st.just(LIVER.hull), st.just(ORGAN))
# Names that are not in the set: other strings, non-strings, unhashables.
unknown_names = st.one_of(
    st.text(max_size=8).filter(lambda s: s not in ("liver", "stomach")),
    st.integers(),
    st.none(),
    st.lists(st.text(max_size=3), max_size=2),
    st.dictionaries(st.text(max_size=2), st.integers(), max_size=1),
    st.just(("liver",)),
    st.just(b"liver"),
)


@SETTINGS
@given(item=not_a_fixture)
def test_set_add_and_replace_reject_non_fixtures(item):
    s = _fresh_set()
    before = _state(s)
    for method in (s.add, s.replace):
        assert isinstance(_raises_vfix(method, item), InvalidInputError)
        assert _state(s) == before


@SETTINGS
@given(name=st.sampled_from(["liver", "stomach"]), shift=st.floats(-0.1, 0.1))
def test_set_add_duplicate_name(name, shift):
    s = _fresh_set()
    before = _state(s)
    dup = Fixture.from_points(MARKS + shift, merge_radius=0.01, name=name)
    assert isinstance(_raises_vfix(s.add, dup), DuplicateFixtureError)
    assert _state(s) == before


@SETTINGS
@given(name=unknown_names)
def test_set_remove_get_replace_unknown_names(name):
    s = _fresh_set()
    before = _state(s)
    for method in (s.remove, s.get, s.__getitem__):
        err = _raises_vfix(method, name)
        assert isinstance(err, UnknownFixtureError)
        assert "liver" in str(err) and "stomach" in str(err)  # lists the valid names
        assert _state(s) == before
    if isinstance(name, str) and name.strip():
        other = Fixture.from_points(MARKS, merge_radius=0.01, name=name)
        assert isinstance(_raises_vfix(s.replace, other), UnknownFixtureError)
        assert _state(s) == before
    assert name not in s


@SETTINGS
@given(items=st.one_of(st.none(), st.integers(), st.floats(), st.builds(object)))
def test_set_constructor_rejects_non_iterables(items):
    assert isinstance(_raises_vfix(FixtureSet, items), InvalidInputError)


@pytest.mark.parametrize("groups", [None, 3, 2.5, object()])
def test_set_constructor_rejects_non_iterable_groups(groups):
    assert isinstance(_raises_vfix(FixtureSet, [LIVER], groups=groups), InvalidInputError)


def test_numpy_scalar_options_pass_and_an_absurd_margin_is_refused():
    # np.int64(2) was "no number"; a margin of 1e300 reached qhull (a raw QhullError).
    kept = Fixture.from_points(MARKS, merge_radius=0.01, inflation=np.int64(2), name="liver")
    assert kept.inflation == 2.0 and type(kept.inflation) is float
    for margin in (1e300, 11.0):
        _raises_vfix(Fixture.from_points, MARKS, merge_radius=0.01, margin=margin, name="liver")


@SETTINGS
@given(items=st.lists(st.one_of(st.just(LIVER), not_a_fixture), min_size=1, max_size=4))
def test_set_constructor_rejects_bad_items_and_duplicates(items):
    assume(not all(isinstance(i, Fixture) for i in items) or items.count(LIVER) > 1)
    _raises_vfix(FixtureSet, items)


# --- FixtureSet.load: malformed files ------------------------------------------------


@pytest.fixture(scope="module")
def files(tmp_path_factory) -> tuple[Path, str]:
    """A directory and the text of a valid two-fixture file."""
    folder = tmp_path_factory.mktemp("fixture_files")
    _fresh_set().save(folder / "valid.json")
    return folder, (folder / "valid.json").read_text(encoding="utf-8")


def _load_into(folder: Path, content: str | bytes) -> Path:
    path = folder / "candidate.json"
    if isinstance(content, bytes):
        path.write_bytes(content)
    else:
        path.write_text(content, encoding="utf-8", errors="surrogatepass")
    return path


def _check_load_fails_or_is_valid(path: Path, live: FixtureSet) -> None:
    """A load either fails with FixtureFileError or returns valid fixtures; ``live`` (a set
    in use while the file is read) is never touched."""
    before = _state(live)
    try:
        loaded = FixtureSet.load(path)
    except VfixError as e:
        assert isinstance(e, FixtureFileError) and str(path) in str(e)
    else:
        assert loaded.version == 0
        for f in loaded:
            assert isinstance(f, Fixture) and np.all(np.isfinite(f.vertices))
    assert _state(live) == before


@SETTINGS
@given(data=st.data())
def test_load_truncated_file(files, data):
    folder, text = files
    cut = data.draw(st.integers(0, len(text.rstrip()) - 1), label="cut")
    live = _fresh_set()
    before = _state(live)
    path = _load_into(folder, text[:cut])
    err = _raises_vfix(FixtureSet.load, path)
    assert isinstance(err, FixtureFileError) and str(path) in str(err)
    assert _state(live) == before


@SETTINGS
@given(content=st.one_of(st.text(max_size=60), st.binary(max_size=60)))
def test_load_arbitrary_text_or_bytes(files, content):
    folder, _ = files
    path = _load_into(folder, content)
    assert isinstance(_raises_vfix(FixtureSet.load, path), FixtureFileError)


json_values = st.recursive(
    st.one_of(
        st.none(),
        st.booleans(),
        st.integers(-(2**70), 2**70),
        st.floats(allow_nan=False, allow_infinity=False),
        st.text(max_size=5),
    ),
    lambda inner: (
        st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=4), inner, max_size=3)
    ),
    max_leaves=12,
)
FIELDS = [None, "format", "version", "fixtures"] + [
    (i, k)
    for i in (0, 1)
    for k in ("name", "inflation", "margin", "key_points", "hull_vertices", "hull_triangles")
]


@SETTINGS
@given(field=st.sampled_from(FIELDS), value=json_values, delete=st.booleans())
def test_load_mutated_document(files, field, value, delete):
    # One field of a valid file replaced by any JSON value (or deleted): the load fails
    # with FixtureFileError or, when the value happens to be valid, gives valid fixtures.
    folder, text = files
    doc = json.loads(text)
    if field is None:
        doc = value
    else:
        target, key = (
            (doc, field) if isinstance(field, str) else (doc["fixtures"][field[0]], field[1])
        )
        if delete:
            del target[key]
        else:
            target[key] = value
    _check_load_fails_or_is_valid(_load_into(folder, json.dumps(doc)), _fresh_set())


@SETTINGS
@given(
    field=st.sampled_from([f for f in FIELDS[4:] if f[1] != "name"]),
    token=st.sampled_from(["NaN", "Infinity", "-Infinity", "1e999", "-1e999", "1e400"]),
)
def test_load_non_finite_numbers(files, field, token):
    # JSON has no NaN/inf, but Python's json module reads these tokens; 1e999 reads as inf.
    folder, text = files
    doc = json.loads(text)
    i, key = field
    if key in ("inflation", "margin"):
        doc["fixtures"][i][key] = "@@"
    else:
        doc["fixtures"][i][key][0][1] = "@@"
    path = _load_into(folder, json.dumps(doc).replace('"@@"', token))
    assert isinstance(_raises_vfix(FixtureSet.load, path), FixtureFileError)


@pytest.mark.parametrize(
    "path",
    [None, 5, 1.5, b"/no/such/file.json", "bad\0name.json", "/no/such/dir/f.json", ["f.json"]],
)
def test_load_bad_paths(path):
    assert isinstance(_raises_vfix(FixtureSet.load, path), FixtureFileError)


def test_load_a_directory(files):
    folder, _ = files
    assert isinstance(_raises_vfix(FixtureSet.load, folder), FixtureFileError)


@pytest.mark.parametrize("path", [None, 5, "bad\0name.json", "/no/such/dir/f.json"])
def test_save_bad_paths_leave_the_set_unchanged(path):
    s = _fresh_set()
    before = _state(s)
    assert isinstance(_raises_vfix(s.save, path), FixtureFileError)
    assert _state(s) == before


# --- coverage ------------------------------------------------------------------------


@SETTINGS
@given(thing=st.one_of(junk, st.integers(), st.just(ORGAN), st.just(MARKS)))
def test_coverage_bad_fixture(thing):
    assert isinstance(_raises_vfix(coverage, thing, ORGAN), InvalidInputError)


@SETTINGS
@given(thing=st.one_of(junk, st.integers(), st.just(LIVER), st.just(LIVER.hull)))
def test_coverage_bad_organ(thing):
    assert isinstance(_raises_vfix(coverage, LIVER, thing), InvalidInputError)


@SETTINGS
@given(
    n=st.one_of(
        junk,
        st.booleans(),
        st.integers(max_value=0),
        st.integers(min_value=10_000_001, max_value=2**80),
        st.floats(1.0, 100.0),
        non_finite,
    )
)
def test_coverage_bad_n_samples(n):
    assert isinstance(_raises_vfix(coverage, LIVER, ORGAN, n), InvalidInputError)


@SETTINGS
@given(seed=st.one_of(junk, st.booleans(), st.integers(max_value=-1), st.floats(0.0, 10.0)))
def test_coverage_bad_seed(seed):
    assert isinstance(_raises_vfix(coverage, LIVER, ORGAN, 100, seed), InvalidInputError)


# --- shapes --------------------------------------------------------------------------


@st.composite
def bad_vector(draw, shape: tuple[int, ...], positive: bool) -> object:
    """Not a finite (and, if ``positive``, > 0) float array of ``shape``."""
    kind = draw(st.sampled_from(["junk", "shape", "non_finite", "complex", "sign"]))
    if kind == "junk" or (kind == "sign" and not positive):
        return draw(st.one_of(junk, st.booleans()))
    if kind == "shape":
        other = draw(hnp.array_shapes(min_dims=0, max_dims=3, min_side=0, max_side=4))
        assume(other != shape)
        return draw(hnp.arrays(np.float64, other, elements=st.floats(0.01, 1.0)))
    good = draw(hnp.arrays(np.float64, shape, elements=st.floats(0.01, 1.0)))
    flat = good.reshape(-1)  # a view: writes go to ``good``
    i = draw(st.integers(0, flat.size - 1))
    if kind == "complex":
        return good + 1j * draw(st.floats(0.01, 1.0))
    flat[i] = draw(non_finite) if kind == "non_finite" else draw(st.floats(max_value=0.0))
    return good


def _is_rotation(R: np.ndarray) -> bool:
    return bool(np.abs(R.T @ R - np.eye(3)).max() <= 1e-9 and np.linalg.det(R) > 0)


@SETTINGS
@given(
    which=st.sampled_from(
        ["box", "sphere", "ellipsoid", "capsule_radius", "capsule_half_length", "mesh"]
    ),
    data=st.data(),
)
def test_shape_constructors_bad_sizes(which, data):
    draw = data.draw
    if which == "box":
        _raises_vfix(Box, draw(bad_vector((3,), True)))
    elif which == "sphere":
        _raises_vfix(Sphere, draw(bad_vector((), True)))
    elif which == "ellipsoid":
        _raises_vfix(Ellipsoid, draw(bad_vector((3,), True)))
    elif which == "capsule_radius":
        _raises_vfix(Capsule, draw(bad_vector((), True)), 0.01)
    elif which == "capsule_half_length":
        bad = draw(bad_vector((), False) | st.floats(max_value=0.0, exclude_max=True))
        _raises_vfix(Capsule, 0.01, bad)
    else:
        # Fewer than 4 points, or coplanar points, span no volume: also an error.
        flat = draw(hnp.arrays(np.float64, (6, 3), elements=small))
        flat[:, 2] = 0.0
        _raises_vfix(ConvexMesh, draw(malformed_points | st.just(flat) | st.just(MARKS[:3])))


@SETTINGS
@given(
    center=st.one_of(st.none(), bad_vector((3,), False)),
    R=st.one_of(
        st.none(), bad_vector((3, 3), False), hnp.arrays(np.float64, (3, 3), elements=small)
    ),
)
def test_shape_pose_bad(center, R):
    assume(center is not None or R is not None)
    if center is None and isinstance(R, np.ndarray) and R.dtype == np.float64 and R.shape == (3, 3):
        assume(not (np.all(np.isfinite(R)) and _is_rotation(R)))
    kwargs = {}
    if center is not None:
        kwargs["center_in_base"] = center
    if R is not None:
        kwargs["R_base_shape"] = R
    assert isinstance(_raises_vfix(Box, [0.01, 0.01, 0.01], **kwargs), InvalidInputError)


@pytest.mark.parametrize("R", [-np.eye(3), 1.001 * np.eye(3), np.diag([1.0, 1.0, -1.0])])
def test_shape_rejects_reflections_and_scalings(R):
    assert isinstance(_raises_vfix(Sphere, 0.01, R_base_shape=R), InvalidInputError)


@SETTINGS
@given(points=malformed_points)
def test_shape_and_fixture_queries_bad_points(points):
    # signed_distance / contains take (3,) or (N, 3) points: (3,) is valid, so skip it.
    assume(not (isinstance(points, np.ndarray) and points.shape == (3,)))
    for query in (ORGAN.signed_distance, ORGAN.contains, LIVER.signed_distance, LIVER.contains):
        assert isinstance(_raises_vfix(query, points), InvalidInputError)


@SETTINGS
@given(
    tol=st.one_of(
        junk,
        st.booleans(),
        non_finite,
        st.complex_numbers(min_magnitude=0.1, max_magnitude=10).filter(lambda z: z.imag != 0),
        st.lists(small, max_size=3).map(np.array).filter(lambda a: a.size != 1),
    )
)
def test_contains_bad_tol(tol):
    for query in (ORGAN.contains, LIVER.contains, LIVER.hull.contains):
        assert isinstance(_raises_vfix(query, MARKS, tol), InvalidInputError)


@SETTINGS
@given(points=hnp.arrays(np.float64, st.tuples(st.integers(0, 12), st.just(3)), elements=finite))
def test_hull_from_any_finite_points_is_valid_or_degenerate(points):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        try:
            hull = ConvexHull.from_points(points)
        except DegenerateHullError as e:
            assert str(e)
            return
    assert np.all(np.isfinite(hull.normals)) and np.all(np.isfinite(hull.offsets))
    assert hull.volume > 0.0


def test_hull_from_mesh_ragged_triangles():
    bad = [[0, 1, 2], [1, 2]]
    assert isinstance(_raises_vfix(ConvexHull.from_mesh, LIVER.vertices, bad), DegenerateHullError)
