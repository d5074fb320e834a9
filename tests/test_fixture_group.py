"""FixtureGroup: groups in FixtureSet (atomic), motion, files, the engine; coverage and
over-protection of the shipped concave organs against the single hull."""

import numpy as np
import pytest

from vfix.distance import DistanceEngine
from vfix.errors import DuplicateFixtureError, FixtureFileError, InvalidInputError
from vfix.fixtures import Fixture, FixtureMotion, FixtureSet
from vfix.fixtures.fixture_group import FixtureGroup, split_marks
from vfix.fixtures.protection import protection_report
from vfix.geometry import TriangleMesh
from vfix.geometry.shapes import rotation_from_quaternion

ORGANS = ("duodenum", "kidney", "stomach_tube")
CACHE = ["scenarios/meshes/cache"]


def _organ(name):
    return TriangleMesh.from_file(f"scenarios/meshes/{name}.obj", center_in_base=[0.47, 0, 0.03])


def _group(name, **kw):
    return FixtureGroup.from_mesh(_organ(name), name=name, margin=0.002, cache_dirs=CACHE, **kw)


@pytest.fixture(scope="module")
def groups():
    return {n: _group(n) for n in ORGANS}


@pytest.mark.parametrize("name", ORGANS)
def test_decomposition_covers_and_protects_far_less_than_the_hull(groups, name):
    organ, group = _organ(name), groups[name]
    report = protection_report(group, organ, seed=1)
    hull = Fixture.from_points(organ.to_base(organ.vertices), merge_radius=1e-6,
                               inflation=1.0, margin=0.002, name="hull")  # fmt: skip
    single = protection_report(hull, organ, seed=1)
    assert report.coverage >= 0.995
    assert report.n_pieces == len(group) >= 3
    # Far below: the hull forbids its whole concavity.
    assert report.over_protection < 0.5 * single.over_protection
    target = np.array([[0.47, 0.0, 0.03]])  # the concavity's centre
    assert group.signed_distance(target)[0] > 0.008
    assert hull.signed_distance(target)[0] < 0.0


def test_over_protection_estimate_matches_an_exact_box():
    from vfix.geometry import Box

    organ = Box(half_extents=[0.02, 0.02, 0.02])
    corners = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)])
    bigger = Fixture.from_points(corners * 0.025, merge_radius=1e-6, inflation=1.0, name="b")
    report = protection_report(bigger, organ, n_volume=40000, seed=2)
    exact = (0.05**3 - 0.04**3) / 0.04**3
    assert abs(report.over_protection - exact) < 4 * report.over_protection_stderr + 0.02
    assert report.coverage == 1.0


def test_groups_change_atomically(groups):
    fs = FixtureSet()
    g = groups["kidney"]
    fs.add_group(g)
    assert fs.version == 1 and fs.group_names == ("kidney",)
    assert fs.names == g.piece_names
    clash = FixtureGroup(
        "other", (Fixture(g.pieces[0].name, g.pieces[0].hull, g.pieces[0].key_points),)
    )
    with pytest.raises(DuplicateFixtureError):
        fs.add_group(clash)
    with pytest.raises(InvalidInputError, match="piece of group"):
        fs.remove(g.pieces[0].name)
    with pytest.raises(InvalidInputError, match="piece of group"):
        fs.replace(g.pieces[1])
    assert fs.version == 1 and fs.names == g.piece_names  # nothing half-changed
    d = groups["duodenum"]
    fs.replace_group(
        FixtureGroup(
            "kidney",
            d.pieces[:0]
            or tuple(Fixture(f"kidney/{k}", p.hull, p.key_points) for k, p in enumerate(d.pieces)),
        )
    )
    assert fs.version == 2 and len(fs) == len(d)
    fs.remove_group("kidney")
    assert fs.version == 3 and len(fs) == 0 and fs.group_names == ()


def test_group_motion_moves_every_piece_and_the_engine_measures_it(groups):
    g = groups["stomach_tube"]
    R = rotation_from_quaternion([0.98, 0.1, -0.05, 0.1])
    t = np.array([0.01, -0.02, 0.015])
    moving = FixtureSet(groups=[g])
    moving.set_motion("stomach_tube", FixtureMotion(R, t))
    assert all(moving.motion(p).translation_m.tolist() == t.tolist() for p in g.piece_names)
    moved = [p.key_points @ R.T + t for p in g.pieces]
    placed = FixtureSet(groups=[FixtureGroup.from_pieces(moved, name="stomach_tube", margin=0.002)])
    segments = np.array(
        [[[0.47, 0.0, 0.2], [0.47, 0.0, 0.05]], [[0.52, 0.05, 0.2], [0.5, 0.02, 0.06]]]
    )
    radii = np.array([0.004, 0.004])
    a = DistanceEngine(moving).query(segments, radii).distance.copy()
    b = DistanceEngine(placed).query(segments, radii).distance.copy()
    np.testing.assert_allclose(a, b, atol=1e-9)


def test_groups_survive_the_fixture_file(groups, tmp_path):
    fs = FixtureSet([Fixture.from_points(np.random.default_rng(0).normal(size=(20, 3)) * 0.01,
                                         merge_radius=1e-4, name="single")],
                    groups=[groups["duodenum"]])  # fmt: skip
    fs.save(tmp_path / "f.json")
    back = FixtureSet.load(tmp_path / "f.json")
    assert back.group_names == ("duodenum",)
    assert back.group("duodenum").piece_names == groups["duodenum"].piece_names
    for p, q in zip(back.group("duodenum").pieces, groups["duodenum"].pieces, strict=True):
        assert np.array_equal(p.hull.vertices, q.hull.vertices)
    text = (tmp_path / "f.json").read_text().replace('"duodenum/0"', '"nope"', 1)
    (tmp_path / "g.json").write_text(text.replace('"name": "duodenum/0"', '"name": "x"'))
    with pytest.raises(FixtureFileError):
        FixtureSet.load(tmp_path / "g.json")


def test_split_marks_follows_the_curve():
    organ = _organ("duodenum")
    marks = organ.sample_surface(400, np.random.default_rng(3))
    parts = split_marks(marks, max_radius_m=0.025)
    assert sum(len(p) for p in parts) == 400 and len(parts) >= 3
    group = FixtureGroup.from_marks(parts, name="marked", merge_radius=0.002, inflation=1.0,
                                    margin=0.002)  # fmt: skip
    # The one-hull fixture of the same marks fills the C; the split one leaves it open.
    single = Fixture.from_points(marks, merge_radius=0.002, inflation=1.0, margin=0.002, name="s")
    target = np.array([[0.47, 0.0, 0.03]])
    assert single.signed_distance(target)[0] < 0.0 < group.signed_distance(target)[0]
    with pytest.raises(InvalidInputError):
        split_marks(marks, max_radius_m=-1.0)
