"""simulate_marking: FK-recorded marks with the shaft through the trocar, then the fixture.

The paper's marking step (Tang, Cao, Pan 2013, Figure 3a-b): the surgeon touches points
near the organ and "the spatial positions of the marked points [are] obtained ... by
solving the forward kinematics". These tests check that claim against an independent
Pinocchio model, that the remote centre of motion holds at every mark, and that the
marks of a box make a fixture that covers it.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from vfix.cli import main as cli_main
from vfix.errors import InvalidInputError
from vfix.fixtures import Fixture, coverage, merge_points
from vfix.fixtures.marking import (
    MAX_STANDOFF_M,
    MarkedPoints,
    simulate_marking,
    spread_key_positions,
)
from vfix.fixtures.picture import plot_fixture_generation
from vfix.geometry import Box, Ellipsoid, Sphere
from vfix.robot import RobotModel

with warnings.catch_warnings():
    warnings.simplefilter("ignore", DeprecationWarning)  # pinocchio's hppfcl notice
    import pinocchio as pin

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def trocar(robot: RobotModel) -> np.ndarray:
    return np.asarray(robot.description.trocar_in_base, dtype=float)


def _organs(trocar: np.ndarray) -> dict[str, Box | Sphere | Ellipsoid]:
    """Organs 2-4 cm in size, 0.20-0.25 m below the trocar (the tip is 0.18 m at home)."""
    return {
        "box": Box([0.02, 0.015, 0.01], center_in_base=trocar + [0.02, 0.04, -0.24]),
        "sphere": Sphere(0.015, center_in_base=trocar + [-0.03, 0.0, -0.22]),
        "ellipsoid": Ellipsoid([0.02, 0.012, 0.01], center_in_base=trocar + [0.0, -0.03, -0.2]),
    }


@pytest.fixture(scope="module")
def marks(robot: RobotModel, trocar: np.ndarray) -> dict[str, MarkedPoints]:
    return {
        name: simulate_marking(robot, organ, trocar, n_points=40, n_key_positions=10, seed=3)
        for name, organ in _organs(trocar).items()
    }


@pytest.mark.parametrize("organ", ["box", "sphere", "ellipsoid"])
def test_recorded_points_are_pinocchio_fk_of_the_recorded_configurations(robot, marks, organ):
    # An independent model from the same URDF: recorded point = FK(recorded q), exactly.
    model = pin.buildModelFromUrdf(str(robot.description.urdf_path))
    data = model.createData()
    tip = model.getFrameId(robot.description.tip_frame)
    m = marks[organ]
    assert m.points.shape == (40, 3) and m.qs.shape == (40, model.nq)
    for p, q in zip(m.points, m.qs, strict=True):
        pin.forwardKinematics(model, data, q)
        pin.updateFramePlacements(model, data)
        np.testing.assert_allclose(p, data.oMf[tip].translation, rtol=0, atol=1e-12)
    assert np.all(m.qs >= robot.q_lower) and np.all(m.qs <= robot.q_upper)


@pytest.mark.parametrize("organ", ["box", "sphere", "ellipsoid"])
def test_targets_below_the_trocar_are_reached(marks, organ):
    m = marks[organ]
    errors = np.linalg.norm(m.points - m.targets, axis=1)
    assert errors.max() < 1e-6
    assert m.max_ik_error_m == pytest.approx(errors.max(), abs=0.0)


@pytest.mark.parametrize("organ", ["box", "sphere", "ellipsoid"])
def test_rcm_holds_at_every_marked_configuration(robot, trocar, marks, organ):
    for q in marks[organ].qs:
        robot.update(q)
        r, _ = robot.rcm(trocar)
        _, p = robot.shaft_pose()
        shaft_length = float(np.linalg.norm(robot.tip_position() - p))
        assert np.linalg.norm(r[:2]) < 1e-6  # lateral: the shaft passes through the trocar
        assert 0.0 < r[2] < shaft_length  # the trocar lies between shaft base and tip


def test_targets_cluster_around_the_key_positions(marks, trocar):
    # Default cluster radius 2 mm plus 0.5 mm Gaussian noise: every target within ~2 mm
    # + 6 sigma of its key position, and every key position gets 40 / 10 = 4 marks.
    m = marks["sphere"]
    d = np.linalg.norm(m.targets[:, None] - m.key_positions[None], axis=2)
    assert d.min(axis=1).max() < 0.002 + 6 * 0.0005
    assert np.array_equal(np.bincount(d.argmin(axis=1), minlength=10), np.full(10, 4))
    # On the surface, or moved off it (at most MAX_STANDOFF_M) where the shaft would pass
    # closer to the organ than its radius, the marks' scatter and 1 mm to touch it; the
    # top one stays where it is.
    organ = _organs(trocar)["sphere"]
    gap = organ.signed_distance(m.key_positions)
    assert np.all(gap >= -1e-12) and np.all(gap <= MAX_STANDOFF_M + 1e-9)
    assert np.any(np.abs(gap) < 1e-12)


def test_same_seed_same_marks_other_seed_other_marks(robot, trocar):
    organ = _organs(trocar)["ellipsoid"]
    a, b, c = (
        simulate_marking(robot, organ, trocar, n_points=12, n_key_positions=4, seed=s)
        for s in (7, 7, 8)
    )
    for field in ("points", "qs", "targets", "key_positions"):
        assert np.array_equal(getattr(a, field), getattr(b, field)), field
    assert a.max_ik_error_m == b.max_ik_error_m
    assert not np.array_equal(a.targets, c.targets)


@pytest.mark.parametrize("organ, n_key", [("sphere", 6), ("ellipsoid", 9), ("box", 8)])
def test_exact_marks_merge_into_exactly_the_key_positions(robot, trocar, organ, n_key):
    shape = _organs(trocar)[organ]
    m = simulate_marking(
        robot,
        shape,
        trocar,
        n_points=3 * n_key,
        n_key_positions=n_key,
        cluster_radius_m=0.0,
        noise_m=0.0,
        seed=1,
    )
    # Repeated marks of one spot differ only by the IK tolerance (1e-7 m); key positions
    # are centimetres apart, so any radius in between gives one key point per position.
    keys = merge_points(m.points, 1e-4)
    assert len(m.key_positions) == n_key
    assert len(keys) == n_key
    # Match by nearest neighbour (a lexicographic order can flip on ties like a box's x).
    d = np.linalg.norm(keys[:, None] - m.key_positions[None], axis=2)
    assert sorted(d.argmin(axis=1)) == list(range(n_key))  # a bijection
    assert d.min(axis=1).max() < 1e-6


def test_box_key_positions_are_its_corners(trocar):
    box = _organs(trocar)["box"]
    corners = spread_key_positions(box, 4, np.random.default_rng(0))
    assert corners.shape == (8, 3)
    np.testing.assert_allclose(
        np.abs(box.to_shape(corners)), np.tile(box.half_extents, (8, 1)), atol=1e-15
    )


@pytest.mark.parametrize(
    "kwargs",
    [
        {"n_points": 3},  # fewer marks than the 8 box corners
        {"n_points": 20.0},
        {"n_points": "20"},
        {"n_key_positions": 3},
        {"n_key_positions": 6.0},
        {"key_positions": np.zeros((4, 2))},
        {"key_positions": np.full((4, 3), np.nan)},
        {"key_positions": np.zeros(3)},
        {"cluster_radius_m": -0.001},
        {"cluster_radius_m": np.nan},
        {"cluster_radius_m": "2 mm"},
        {"noise_m": -1e-4},
        {"noise_m": np.inf},
        {"noise_m": None},
        {"q_start": np.zeros(3)},
        {"q_start": np.full(7, np.nan)},
        {"seed": -1},
        {"seed": 1.5},
        {"seed": True},
    ],
)
def test_bad_arguments_raise_invalid_input(robot, trocar, kwargs):
    organ = _organs(trocar)["box"]
    with pytest.raises(InvalidInputError):
        simulate_marking(robot, organ, trocar, **{"n_points": 16, **kwargs})


@pytest.mark.parametrize(
    "trocar_in_base", [np.zeros(2), np.array([0.45, 0.0, np.nan]), "trocar", None]
)
def test_bad_trocar_raises_invalid_input(robot, trocar, trocar_in_base):
    with pytest.raises(InvalidInputError, match="trocar"):
        simulate_marking(robot, _organs(trocar)["box"], trocar_in_base, n_points=16)


@pytest.mark.parametrize("shape", [None, "box", np.zeros(3)])
def test_not_a_shape_raises_invalid_input(robot, trocar, shape):
    with pytest.raises(InvalidInputError, match="sample_surface"):
        simulate_marking(robot, shape, trocar, n_points=16)


def test_not_a_robot_raises_invalid_input(trocar):
    with pytest.raises(InvalidInputError, match="RobotModel"):
        simulate_marking(None, _organs(trocar)["box"], trocar, n_points=16)


def test_fixture_from_box_marks_covers_the_box_at_inflation_1_15(robot, trocar):
    box = _organs(trocar)["box"]
    m = simulate_marking(robot, box, trocar, n_points=48, noise_m=0.0005, seed=0)
    fx = Fixture.from_points(m.points, merge_radius=0.008, inflation=1.15, name="box")
    assert len(fx.key_points) == 8  # one per corner
    report = coverage(fx, box, n_samples=5000, seed=2)
    assert report.fraction_inside == 1.0 and report.complete
    assert report.worst_outside_m == 0.0


def test_plot_fixture_generation_writes_a_png(robot, trocar, tmp_path):
    organ = _organs(trocar)["sphere"]
    m = simulate_marking(robot, organ, trocar, n_points=24, n_key_positions=8, seed=0)
    fx = Fixture.from_points(m.points, merge_radius=0.004, inflation=1.15, name="sphere")
    out = plot_fixture_generation(
        tmp_path / "sub" / "fixture.png",
        m,
        fx,
        organ.sample_surface(300, np.random.default_rng(0)),
        title="test",
    )
    assert out == tmp_path / "sub" / "fixture.png"
    data = out.read_bytes()
    assert data[:8] == PNG_SIGNATURE and len(data) > 10_000


def test_cli_mark_writes_its_picture(tmp_path, capsys):
    out = tmp_path / "mark.png"
    assert cli_main(["mark", "--out", str(out), "--points", "24", "--seed", "1"]) == 0
    assert out.read_bytes()[:8] == PNG_SIGNATURE
    printed = capsys.readouterr().out
    assert "24 marked points -> 8 key points" in printed and str(out) in printed
