"""The QP filter against an adversarial operator, judged by an independent distance.

Each seed builds its own odd scene (1-3 randomly rotated boxes under the instrument, a
thin slab, sometimes a block beside the forearm) and an operator that rams the tip into a
fixture at 0.1-0.3 m/s, sweeps sideways, snaps back and reverses, with noise. The joint
velocities are integrated exactly as commanded. Judged after every cycle with coal
(GJK/EPA: not the filter's own tracker): no capsule more than 0.1 mm into any fixture,
lateral RCM error within 1 mm, every command within the rate limit, and every fallback
reported (a status of its own and a message).

A second operator asks for 1-1000 m/s, sliding across the top of a box and back: it
drove joints to their velocity limits, where the RCM equality had no room left.
"""

from __future__ import annotations

import numpy as np
import pytest

from vfix.control import ControlStatus, QPFilter, QPFilterParams
from vfix.distance import DistanceEngine
from vfix.fixtures import Fixture, FixtureSet
from vfix.robot import RobotModel

DT = 1e-3
STEPS = 2500
MAX_PENETRATION_M = 1e-4
MAX_RCM_M = 1e-3
NORMAL = (ControlStatus.OK, ControlStatus.CONSTRAINED)


def _rotation(rng: np.random.Generator, max_angle: float) -> np.ndarray:
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    angle = rng.uniform(-max_angle, max_angle)
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K


def _box(rng, name: str, centre, half) -> Fixture:
    corners = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)]) * half
    points = corners @ _rotation(rng, 0.6).T + centre
    return Fixture.from_points(points, merge_radius=1e-4, inflation=1.0, name=name)


def adversarial_scene(rng: np.random.Generator, robot: RobotModel) -> FixtureSet:
    """1-3 rotated boxes 1-3 cm under the home tip (0.45, 0, 0.12), one of them maybe a
    thin slab, and with probability 1/2 a block beside the forearm."""
    robot.update(robot.home_q)
    tip = robot.tip_position()
    fixtures = []
    for i in range(int(rng.integers(1, 4))):
        half = rng.uniform([0.01, 0.01, 0.004], [0.05, 0.05, 0.03])
        offset = np.array([*rng.uniform(-0.04, 0.04, size=2), 0.0])
        top = tip[2] - rng.uniform(0.012, 0.03)
        centre = tip + offset
        centre[2] = top - 1.8 * half[2]  # rotated: keep the top clear of the tip
        fixtures.append(_box(rng, f"organ{i}", centre, half))
    if rng.uniform() < 0.5:
        elbow = robot.capsule_segments()[robot.capsule_names.index("link4")].mean(axis=0)
        side = np.array([0.0, rng.choice([-1.0, 1.0]) * 0.12, 0.0])
        fixtures.append(_box(rng, "beside_arm", elbow + side, np.array([0.05, 0.03, 0.05])))
    return FixtureSet(fixtures)


def adversary(rng: np.random.Generator, fixtures: FixtureSet, tip0: np.ndarray):
    """The operator's tip velocity [m/s] as a function of the cycle: ram into a fixture,
    sweep sideways across it and back, with reversals and noise."""
    target = fixtures[str(rng.choice([f.name for f in fixtures if f.name != "beside_arm"]))]
    into = target.hull.centroid - tip0
    into /= np.linalg.norm(into)
    speed = rng.uniform(0.1, 0.3)
    side = np.cross(into, rng.normal(size=3))
    side /= np.linalg.norm(side)
    t_ram, t_sweep = rng.uniform(0.3, 0.8), rng.uniform(0.4, 0.8)
    reversals = set(rng.integers(0, STEPS, size=4).tolist())
    sign = 1.0

    def command(k: int) -> np.ndarray:
        nonlocal sign
        if k in reversals:
            sign = -sign
        t = k * DT
        if t < t_ram:
            v = into
        elif t < t_ram + t_sweep:
            v = side + 0.3 * into
        else:
            v = -side + 0.3 * into
        return speed * (sign * v if t >= t_ram else v) + rng.normal(scale=0.02, size=3)

    return command


def fast_slider(speed_mps: float):
    """An operator that asks for ``speed_mps`` across the top of a fixture, 0.3 of it
    into the fixture, reversing every 0.8 s."""

    def make(rng, fixtures, tip0):
        into = fixtures[next(f.name for f in fixtures if f.name != "beside_arm")].hull.centroid
        into = (into - tip0) / np.linalg.norm(into - tip0)
        side = np.cross([0.0, 0.0, 1.0], rng.normal(size=3))
        side /= np.linalg.norm(side)
        return lambda k: speed_mps * (0.3 * into + side * np.sign(np.sin(k * 0.004)))

    return make


def run_adversary(
    robot: RobotModel, seed: int, operator=adversary, final_rcm: bool = False, **params
) -> dict:
    rng = np.random.default_rng(seed)
    fixtures = adversarial_scene(rng, robot)
    qp = QPFilter(
        robot, fixtures, robot.description.trocar_in_base, params=QPFilterParams(**params)
    )
    judge = DistanceEngine(fixtures, backend="coal")
    robot.update(robot.home_q)
    command = operator(rng, fixtures, robot.tip_position())
    q, prev = robot.home_q.copy(), np.zeros(robot.nq)
    limit = qp.params.max_joint_accel_rad_s2 * DT + 1e-9
    worst = {"penetration": -np.inf, "rcm": 0.0, "rate": 0.0, "unreported": 0, "fallbacks": 0}
    worst["stops"] = worst["stopped_at_end"] = 0
    for k in range(STEPS):
        out = qp.step(q, command(k), DT)
        if out.status in NORMAL:
            worst["unreported"] += bool(out.diagnostics.message)
        else:
            worst["fallbacks"] += 1
            worst["unreported"] += not out.diagnostics.message
            worst["stops"] += out.status.is_safe_fallback
        worst["rate"] = max(worst["rate"], float(np.max(np.abs(out.qdot - prev))) - limit)
        q, prev = q + out.qdot * DT, out.qdot
        robot.update(q)
        d = judge.query(robot.capsule_segments(), robot.capsule_radii).distance.min()
        worst["penetration"] = max(worst["penetration"], -float(d))
        r, _ = robot.rcm(robot.description.trocar_in_base)
        worst["rcm"] = max(worst["rcm"], float(np.hypot(r[0], r[1])))
    worst["stopped_at_end"] = out.status.is_safe_fallback
    if final_rcm:
        worst["final_rcm"] = float(np.hypot(r[0], r[1]))
    return worst


@pytest.mark.parametrize("seed", range(6))
def test_the_adversary_cannot_break_the_filter(robot, seed) -> None:
    worst = run_adversary(robot, seed)
    assert worst["penetration"] <= MAX_PENETRATION_M, worst
    assert worst["rcm"] <= MAX_RCM_M, worst
    assert worst["rate"] <= 0.0, worst  # |qdot_k - qdot_k-1| <= a dt + 1e-9, every cycle
    assert worst["unreported"] == 0, worst


@pytest.mark.parametrize(
    ("speed_mps", "seed", "capsules"),
    [(1.0, 2, None), (3.0, 0, None), (3.0, 3, None), (1e3, 1, None), (1e3, 0, ("shaft",))],
)
def test_an_operator_asking_for_any_speed_keeps_the_shaft_in_the_trocar(
    robot, speed_mps, seed, capsules
) -> None:
    """Before the speed governor the RCM equality became infeasible with joints at their
    velocity limits, and the stop levered the shaft 13-43 mm off the trocar."""
    worst = run_adversary(robot, seed, fast_slider(speed_mps), capsules=capsules)
    assert worst["rcm"] <= 0.2e-3, worst
    assert worst["stops"] == 0, worst
    assert worst["rate"] <= 0.0, worst
    if capsules is None:  # qp-tip's arm is free to touch
        assert worst["penetration"] <= MAX_PENETRATION_M, worst


def test_a_stop_that_lost_the_trocar_comes_back_to_it(robot) -> None:
    """Without the governor (``speed_headroom=1``) the same operator still makes the RCM
    infeasible, then lets go at 2.35 s. The stop was the blind one (seed 1: 18 mm off
    the trocar), and every cycle a stop to the end of the run (the RCM equality out of
    reach); now the shaft is back in the trocar and the filter answers normally. Seed 5:
    seed 1 no longer stops since the instrument cannot be pushed in past its base."""

    def then_let_go(rng, fixtures, tip0):
        push = fast_slider(1e3)(rng, fixtures, tip0)
        return lambda k: push(k) if k < 2350 else np.zeros(3)

    worst = run_adversary(robot, 5, then_let_go, speed_headroom=1.0, final_rcm=True)
    assert worst["stops"] > 0, worst  # the case still needs its stop
    assert not worst["stopped_at_end"] and worst["final_rcm"] < 1e-4, worst
    assert worst["unreported"] == 0 and worst["rate"] <= 0.0, worst
