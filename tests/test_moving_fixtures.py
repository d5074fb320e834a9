"""Fixtures that move with an organ: the set's motion API, and every distance backend on a
moved fixture against the same hull built where it now is."""

from __future__ import annotations

import numpy as np
import pytest

from vfix.distance import DistanceEngine
from vfix.errors import InvalidInputError, UnknownFixtureError
from vfix.fixtures import AT_REST, Fixture, FixtureMotion, FixtureSet


def rotation(axis, angle: float) -> np.ndarray:
    k = np.asarray(axis, float) / np.linalg.norm(axis)
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K


def blob(rng, name: str, centre, n: int = 40) -> Fixture:
    pts = rng.normal(size=(n, 3)) * np.array([0.03, 0.02, 0.025]) + centre
    return Fixture.from_points(pts, merge_radius=1e-4, inflation=1.0, name=name)


def segments(rng, n: int) -> tuple[np.ndarray, np.ndarray]:
    a = rng.uniform(-0.12, 0.12, size=(n, 3))
    b = a + rng.normal(scale=0.05, size=(n, 3))
    return np.stack([a, b], axis=1), rng.uniform(0.0, 0.01, size=n)


@pytest.mark.parametrize("backend", ["brute", "tracker", "coal"])
def test_a_moved_fixture_measures_like_the_same_hull_built_where_it_is(backend) -> None:
    rng = np.random.default_rng(7)
    rest = [blob(rng, "a", [0.0, 0.0, 0.0]), blob(rng, "b", [0.05, 0.03, -0.02])]
    moving = FixtureSet(rest)
    engine = DistanceEngine(moving, backend=backend)
    tol = 1e-6 if backend == "coal" else 1e-10
    for trial in range(6):
        motions = {
            f.name: FixtureMotion(
                rotation(rng.normal(size=3), rng.uniform(-1.5, 1.5)),
                rng.uniform(-0.04, 0.04, size=3),
            )
            for f in rest
        }
        for name, motion in motions.items():
            moving.set_motion(name, motion)
        placed = FixtureSet(
            Fixture.from_points(
                motions[f.name].place(f.vertices), merge_radius=1e-9, inflation=1.0, name=f.name
            )
            for f in rest
        )
        reference = DistanceEngine(placed, backend="brute")
        seg, r = segments(rng, 30)
        got, want = engine.query(seg, r), reference.query(seg, r)
        np.testing.assert_allclose(got.distance, want.distance, atol=tol, err_msg=f"trial {trial}")
        separated = want.distance > 1e-6
        np.testing.assert_allclose(
            got.point_on_fixture[separated], want.point_on_fixture[separated], atol=1e-5
        )
    assert moving.version == 0  # moving rebuilt nothing


def test_the_tracker_follows_a_fixture_moving_every_cycle_exactly() -> None:
    rng = np.random.default_rng(3)
    fixtures = FixtureSet([blob(rng, "organ", [0.0, 0.0, 0.0], n=80)])
    tracker = DistanceEngine(fixtures, backend="tracker")
    brute = DistanceEngine(fixtures, backend="brute")
    seg, r = segments(rng, 40)
    keep = brute.query(seg, r).distance[:, 0] > 0.02  # clear of the organ all along
    seg, r = seg[keep][:8].copy(), r[keep][:8].copy()
    assert len(r) == 8
    worst = 0.0
    for k in range(400):  # breathing-like: 15 mm along z and a small rocking, 1 kHz
        t = k * 1e-3
        fixtures.set_motion(
            "organ",
            FixtureMotion(
                rotation([1.0, 0.2, 0.0], 0.1 * np.sin(2 * np.pi * 0.3 * t)),
                [0.0, 0.0, 0.015 * np.sin(2 * np.pi * 0.3 * t)],
            ),
        )
        d_t, d_b = tracker.query(seg, r).distance.copy(), brute.query(seg, r).distance
        worst = max(worst, float(np.abs(d_t - d_b).max()))
    assert worst < 1e-12
    assert tracker.fallback_count < 0.05 * 400 * 8  # it tracks, it does not search anew


def test_point_velocity_is_the_derivative_of_the_placement() -> None:
    rng = np.random.default_rng(1)
    R0, t0 = rotation([0.3, -1.0, 0.5], 0.7), np.array([0.01, -0.02, 0.03])
    v, w = np.array([0.02, 0.0, -0.01]), np.array([0.0, 0.4, 0.2])
    motion = FixtureMotion(R0, t0, v, w)
    x_rest = rng.normal(scale=0.05, size=(5, 3))
    h = 1e-6
    later = FixtureMotion(rotation(w, np.linalg.norm(w) * h) @ R0, t0 + v * h)
    fd = (later.place(x_rest) - motion.place(x_rest)) / h
    np.testing.assert_allclose(motion.point_velocity(motion.place(x_rest)), fd, atol=1e-7)


def test_the_set_keeps_motions_by_name_and_rejects_bad_ones() -> None:
    rng = np.random.default_rng(0)
    fs = FixtureSet([blob(rng, "a", [0, 0, 0]), blob(rng, "b", [0.1, 0, 0])])
    assert fs.motion("a") is AT_REST and fs.motion_version == 0
    moved = FixtureMotion(translation_m=[0.0, 0.0, 0.01], linear_velocity_mps=[0, 0, 0.02])
    fs.set_motion("a", moved)
    assert fs.motion("a") is moved and fs.motion("b") is AT_REST
    assert fs.motion_version == 1 and fs.version == 0
    fs.replace(blob(rng, "a", [0, 0, 0]))  # re-marked: still attached to its organ
    assert fs.motion("a") is moved
    fs.remove("a")
    assert fs.motion_version == 2
    with pytest.raises(UnknownFixtureError):
        fs.set_motion("a", moved)
    with pytest.raises(UnknownFixtureError):
        fs.motion("nope")
    with pytest.raises(InvalidInputError, match="FixtureMotion"):
        fs.set_motion("b", (np.eye(3), np.zeros(3)))
    for bad in (np.diag([1.0, 1.0, -1.0]), np.eye(3) * 1.01, np.full((3, 3), np.nan)):
        with pytest.raises(InvalidInputError, match="rotation"):
            FixtureMotion(rotation=bad)
    with pytest.raises(InvalidInputError, match="translation_m"):
        FixtureMotion(translation_m=[0.0, np.inf, 0.0])
    assert fs.motion_version == 2  # nothing half-applied
