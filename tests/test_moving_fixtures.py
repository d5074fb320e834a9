"""Fixtures that move with an organ: the set's motion API, and every distance backend on a
moved fixture against the same hull built where it now is."""

from __future__ import annotations

import math
import re
from types import SimpleNamespace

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


_AT_REST = {
    "rotation": np.eye(3),
    "translation_m": np.zeros(3),
    "linear_velocity_mps": np.zeros(3),
    "angular_velocity_rad_s": np.zeros(3),
}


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


def _numpy_rotation(axis, angle):
    """The Rodrigues expression in numpy, as the records were made with."""
    x, y, z = axis
    K = np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
    return np.eye(3) + math.sin(angle) * K + (1.0 - math.cos(angle)) * (K @ K)


def test_an_organ_s_rotation_is_the_numpy_rodrigues_expression_to_the_bit() -> None:
    from vfix.scenarios.organ_motion import OrganMotionDef, axis_angle

    rng = np.random.default_rng(7)
    for _ in range(300):
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        angle = float(rng.uniform(-np.pi, np.pi))
        assert axis_angle(axis, angle).tobytes() == _numpy_rotation(axis, angle).tobytes()
        motion = OrganMotionDef(
            "breathing", axis=axis, angle_rad=float(rng.uniform(-0.7, 0.7)),
            amplitude_m=0.01, pivot_m=rng.normal(size=3),
        )  # fmt: skip
        t = float(rng.uniform(0.0, 4.0))
        s = math.sin(math.pi * motion.frequency_hz * t) ** (2 * motion.profile_power)
        expected = _numpy_rotation(motion.axis, motion.angle_rad * s)
        assert motion.motion_at(t).rotation.tobytes() == expected.tobytes()


def test_a_motion_s_one_call_check_accepts_exactly_what_the_named_checks_accept() -> None:
    rng = np.random.default_rng(8)
    turn = _numpy_rotation(np.array([0.0, 0.6, 0.8]), 0.3)
    rotations = [turn, turn * (1 + 2e-10), turn * (1 + 2e-9), np.diag([1.0, 1.0, -1.0]),
                 np.where(np.eye(3) > 0, np.inf, turn), turn[:2], turn.tolist(), "eye"]  # fmt: skip
    vectors = [rng.normal(size=3), [0.0, 1.0, 2.0], [0.0, np.nan, 0.0], [1.0, 2.0], np.ones((1, 3))]
    outcomes = {"accepted": 0, "refused": 0}
    for rotation in rotations:
        for field in ("translation_m", "linear_velocity_mps", "angular_velocity_rad_s"):
            for vector in vectors:
                given = {"rotation": rotation, field: vector}
                try:
                    expected = FixtureMotion._checked(SimpleNamespace(**{**_AT_REST, **given}))
                except InvalidInputError as e:
                    with pytest.raises(InvalidInputError, match=re.escape(str(e))):
                        FixtureMotion(**given)
                    outcomes["refused"] += 1
                    continue
                outcomes["accepted"] += 1
                motion = FixtureMotion(**given)
                got = (motion.rotation, motion.translation_m, motion.linear_velocity_mps,
                       motion.angular_velocity_rad_s)  # fmt: skip
                for a, b in zip(got, expected, strict=True):
                    assert a.tobytes() == b.tobytes() and not a.flags.writeable
                twist = np.concatenate([*expected[2:], expected[1]])  # (v, w, t)
                assert motion.twist.tobytes() == twist.tobytes()
    assert outcomes["accepted"] >= 12 and outcomes["refused"] >= 12, outcomes


def test_set_motions_moves_all_in_one_version_step_or_none() -> None:
    rng = np.random.default_rng(1)
    fs = FixtureSet([blob(rng, "a", [0, 0, 0]), blob(rng, "b", [0.1, 0, 0])])
    up = FixtureMotion(translation_m=[0.0, 0.0, 0.01])
    side = FixtureMotion(translation_m=[0.01, 0.0, 0.0], linear_velocity_mps=[0.02, 0, 0])
    engine = DistanceEngine(fs)
    segment, radius = np.array([[[0.05, 0.0, 0.2], [0.05, 0.0, 0.1]]]), np.array([0.004])
    fs.set_motions({"a": up, "b": side})
    assert fs.motion("a") is up and fs.motion("b") is side and fs.motion_version == 1
    batch = engine.query(segment, radius).distance.copy()
    one_by_one = FixtureSet([fs["a"], fs["b"]])
    one_by_one.set_motion("a", up)
    one_by_one.set_motion("b", side)
    assert np.array_equal(DistanceEngine(one_by_one).query(segment, radius).distance, batch)
    for bad, error in (
        ({"a": AT_REST, "nope": up}, UnknownFixtureError),
        ({"a": AT_REST, "b": "moved"}, InvalidInputError),
        ([("a", AT_REST)], InvalidInputError),
    ):
        with pytest.raises(error):
            fs.set_motions(bad)
        assert fs.motion("a") is up and fs.motion_version == 1  # nothing half-applied
    fs.set_motions({})
    assert fs.motion_version == 1  # an empty mapping is no motion


def _organ_rises_into_the_parked_tip(robot, fixture_velocity: bool) -> tuple[float, float, bool]:
    """A box 15 mm below the resting tip rises at 20 mm/s for 1.5 s (30 mm: past where
    the tip is); the operator holds still. Returns the smallest capsule-fixture distance
    (independent brute-force engine on the moved box), the largest RCM error [m] and
    whether every command stayed within the rate limit."""
    from vfix.control import QPFilter, QPFilterParams

    lo, hi = np.array([0.40, -0.05, 0.0]), np.array([0.50, 0.05, 0.105])
    corners = [[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])]
    organ = Fixture.from_points(np.array(corners), merge_radius=1e-4, inflation=1.0, name="organ")
    fixtures = FixtureSet([organ])
    params = QPFilterParams(fixture_velocity=fixture_velocity)
    qp = QPFilter(robot, fixtures, robot.description.trocar_in_base, params=params)
    judge = DistanceEngine(fixtures, backend="brute")
    dt, speed = 1e-3, 0.02
    q, qdot_prev = robot.home_q.copy(), np.zeros(robot.nq)
    min_d, max_rcm, in_limit = np.inf, 0.0, True
    for k in range(1500):
        fixtures.set_motion(
            "organ",
            FixtureMotion(translation_m=[0, 0, speed * k * dt], linear_velocity_mps=[0, 0, speed]),
        )
        out = qp.step(q, np.zeros(3), dt)
        in_limit &= bool(
            np.all(np.abs(out.qdot - qdot_prev) <= params.max_joint_accel_rad_s2 * dt + 1e-9)
        )
        q, qdot_prev = q + out.qdot * dt, out.qdot
        robot.update(q)
        min_d = min(
            min_d, float(judge.query(robot.capsule_segments(), robot.capsule_radii).distance.min())
        )
        r = robot.rcm(robot.description.trocar_in_base)[0]
        max_rcm = max(max_rcm, float(np.hypot(r[0], r[1])))
    return min_d, max_rcm, in_limit


def test_an_organ_rising_into_the_parked_instrument_pushes_it_back(robot) -> None:
    """Motion-aware: the instrument retracts along the shaft, the organ never reaches it.
    The static assumption (w = 0) lets the organ run into it."""
    min_d, max_rcm, in_limit = _organ_rises_into_the_parked_tip(robot, fixture_velocity=True)
    assert min_d > 0.95e-3 and in_limit and max_rcm < 1e-3  # held at d_s = 1 mm
    static_min_d, _, _ = _organ_rises_into_the_parked_tip(robot, fixture_velocity=False)
    # The static filter only reacts to the distance it sees shrink, one cycle late each
    # time, and the organ runs into the instrument before its damper catches up.
    assert static_min_d < -1e-3


def _motions():
    from vfix.scenarios.organ_motion import OrganMotionDef

    q = [np.cos(0.1), 0.0, np.sin(0.1), 0.0]  # 0.2 rad about y
    return {
        "breathing": OrganMotionDef(
            "breathing", direction=[0.1, 0.2, 1.0], amplitude_m=0.015, frequency_hz=0.25,
            axis=[1.0, 0.3, 0.0], angle_rad=0.05, pivot_m=[0.4, 0.0, 0.1],
        ),
        "pulse": OrganMotionDef("pulse", direction=[1, 0, 0], amplitude_m=0.002, frequency_hz=1.2),
        "trajectory": OrganMotionDef(
            "trajectory",
            samples=np.array([[0.0, 0, 0, 0, 1, 0, 0, 0], [1.0, 0.01, 0.0, 0.02, *q]]),
        ),
    }  # fmt: skip


@pytest.mark.parametrize("kind", ["breathing", "pulse", "trajectory"])
def test_an_organ_motion_s_twist_is_the_derivative_of_its_pose(kind) -> None:
    motion = _motions()[kind]
    x_rest = np.random.default_rng(2).normal(scale=0.05, size=(6, 3)) + [0.4, 0.0, 0.1]
    for t in (0.3, 0.55, 1.7) if kind != "trajectory" else (0.3, 0.55):
        h = 1e-6
        fd = (motion.motion_at(t + h).place(x_rest) - motion.motion_at(t - h).place(x_rest)) / (
            2 * h
        )
        now = motion.motion_at(t)
        np.testing.assert_allclose(now.point_velocity(now.place(x_rest)), fd, atol=1e-7)


def test_breathing_lingers_at_exhale_and_peaks_at_the_amplitude() -> None:
    from vfix.scenarios.organ_motion import OrganMotionDef

    breath = OrganMotionDef("breathing", direction=[0, 0, 1], amplitude_m=0.02, frequency_hz=0.25)
    ts = np.linspace(0.0, 4.0, 4001)  # one period
    z = np.array([breath.motion_at(t).translation_m[2] for t in ts])
    assert z[0] == 0.0 and z.max() == pytest.approx(0.02, abs=1e-9)
    assert ts[z.argmax()] == pytest.approx(2.0, abs=1e-3)
    assert np.mean(z < 0.01) > 0.6  # asymmetric: more than 60 % of the cycle near exhale


def test_in_the_simulation_the_static_assumption_is_overrun_where_the_motion_aware_is_not():
    """The shipped scene of an organ rising into the parked instrument, judged by MuJoCo
    on the moving geometry: the motion-aware filter keeps out of its fixture, the same
    filter assuming static fixtures penetrates it and runs into the organ."""
    import dataclasses

    from vfix.scenarios import load_scenario
    from vfix.sim import compute_metrics, run_episode

    aware = load_scenario("organ_rises_into_instrument")
    static = dataclasses.replace(aware, controller_overrides={"qp": {"fixture_velocity": False}})
    m_aware = compute_metrics(run_episode(aware, "qp"))
    m_static = compute_metrics(run_episode(static, "qp"))
    assert m_aware.judge_collisions == 0 and m_aware.max_fixture_penetration_m == 0.0
    assert m_aware.max_rcm_error_m < 1e-3 and m_aware.fallback_cycles == 0
    assert m_static.max_fixture_penetration_m > 0.5e-3 and m_static.judge_collisions > 0
