"""QP velocity filter: rows vs finite differences, optimality, feasibility, fallbacks, and
its bound kernels (vfix._bound_kernel): they skip numba's type check, so every caller must
hand them the array layout they were compiled for and rebind them when a buffer is
replaced."""

from __future__ import annotations

import numpy as np
import pytest

from vfix._bound_kernel import kernel_array
from vfix.control import ControlStatus, QPFilter, QPFilterParams
from vfix.control.constraints import InsertionLimits
from vfix.control.constraints.fixture_damper import ROWS_PER_PAIR
from vfix.control.qp_filter import BREACH_TOLERANCE_M
from vfix.distance import DistanceEngine
from vfix.errors import InvalidInputError, UnknownBackendError
from vfix.fixtures import Fixture, FixtureSet
from vfix.robot import RobotModel, panda_lap_description

DT = 1e-3


def box_fixture(name: str, lo, hi) -> Fixture:
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    corners = np.array(
        [[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])]
    )
    return Fixture.from_points(corners, merge_radius=1e-4, inflation=1.0, name=name)


@pytest.fixture(scope="module")
def robot() -> RobotModel:
    return RobotModel(panda_lap_description())


@pytest.fixture
def below_tip() -> FixtureSet:
    # The home tip is at (0.45, 0, 0.12): this box's top face is 1.5 cm below it.
    return FixtureSet([box_fixture("below", [0.40, -0.05, 0.0], [0.50, 0.05, 0.105])])


def test_distance_rows_match_finite_differences(robot: RobotModel, below_tip: FixtureSet) -> None:
    qp = QPFilter(robot, below_tip, robot.description.trocar_in_base)
    rng = np.random.default_rng(0)
    engine = DistanceEngine(below_tip, backend="brute")
    shaft = robot.shaft_index
    for _ in range(5):
        q = robot.home_q + rng.normal(scale=0.02, size=robot.nq)
        problem = qp.build(q, np.zeros(3), DT)
        labels = qp.row_labels
        assert labels[:2] == ("insertion", "distance[shaft,below]")
        row = problem.G[1]  # first distance row: n^T J_p, and d' = -n^T J_p qdot
        name = labels[1][len("distance[") : labels[1].index(",")]
        s = robot.capsule_names.index(name)

        def dist(qq, s=s):
            robot.update(qq)
            seg = robot.capsule_segments()[s : s + 1]
            return engine.query(seg, robot.capsule_radii[s : s + 1]).distance[0, 0]

        h = 1e-6
        fd = np.array([(dist(q + h * e) - dist(q - h * e)) / (2 * h) for e in np.eye(robot.nq)])
        np.testing.assert_allclose(-row, fd, atol=1e-7)
        assert s == shaft or name.startswith("link")


def test_without_active_rows_the_filter_returns_its_own_optimum(robot: RobotModel) -> None:
    params = QPFilterParams(max_joint_accel_rad_s2=1e6)
    qp = QPFilter(robot, FixtureSet(), robot.description.trocar_in_base, params=params)
    q, v = robot.home_q, np.array([0.01, -0.02, 0.005])
    problem = qp.build(q, v, DT)
    n = robot.nq
    kkt = np.block([[problem.P, problem.A.T], [problem.A, np.zeros((2, 2))]])
    x_star = np.linalg.solve(kkt, np.concatenate([-problem.q, problem.b]))[:n]
    assert np.all(x_star < problem.ub) and np.all(x_star > problem.lb)
    out = qp.step(q, v, DT)
    assert out.status is ControlStatus.OK
    np.testing.assert_allclose(out.qdot, x_star, atol=1e-7)


@pytest.mark.parametrize("solver", ["proxsuite", "daqp", "quadprog"])
def test_every_command_satisfies_the_constraints(robot, below_tip, solver) -> None:
    qp = QPFilter(robot, below_tip, robot.description.trocar_in_base, solver=solver)
    rng = np.random.default_rng(1)
    q = robot.home_q.copy()
    for _ in range(200):
        v = np.array([0.0, 0.0, -0.1]) + rng.normal(scale=0.05, size=3)
        problem = qp.build(q, v, DT)
        out = qp.step(q, v, DT)
        assert out.status in (ControlStatus.OK, ControlStatus.CONSTRAINED)
        if problem.G is not None:
            assert np.all(problem.G @ out.qdot <= problem.h + 1e-6)
        assert np.all(out.qdot <= problem.ub + 1e-6) and np.all(out.qdot >= problem.lb - 1e-6)
        np.testing.assert_allclose(problem.A @ out.qdot, problem.b, atol=1e-6)
        q = q + out.qdot * DT


def _tip_descends_into(robot, fixtures, steps, params=None):
    """Push the tip down at 0.1 m/s for ``steps`` cycles: (final q, worst RCM error [m],
    the smallest capsule-fixture distance of each cycle (steps,) [m])."""
    qp = QPFilter(robot, fixtures, robot.description.trocar_in_base, params=params)
    q = robot.home_q.copy()
    worst_rcm, distances = 0.0, np.empty(steps)
    for k in range(steps):
        out = qp.step(q, np.array([0.0, 0.0, -0.1]), DT)
        q = q + out.qdot * DT
        worst_rcm = max(worst_rcm, out.diagnostics.rcm_error_m)
        distances[k] = out.diagnostics.min_distance_m
    return q, worst_rcm, distances


@pytest.mark.parametrize("speed_mps", [0.03, 0.1])
def test_a_damper_that_starts_to_bind_does_not_kick_the_tip(robot, speed_mps) -> None:
    """The tip descends at constant speed onto a box 55 mm below it (beyond the activation
    distance): with the onset rows its jerk (1 ms differences) stays small where the damper
    starts braking; without them the acceleration steps in one cycle."""
    deep = FixtureSet([box_fixture("deep", [0.40, -0.05, 0.0], [0.50, 0.05, 0.065])])
    peak_jerk = {}
    for onset_s in (QPFilterParams().damper_onset_time_s, 0.0):
        params = QPFilterParams(damper_onset_time_s=onset_s)
        qp = QPFilter(robot, deep, robot.description.trocar_in_base, params=params)
        q, v_tip, d_min = robot.home_q.copy(), [], np.inf
        for _ in range(2500):
            out = qp.step(q, np.array([0.0, 0.0, -speed_mps]), DT)
            assert out.status in (ControlStatus.OK, ControlStatus.CONSTRAINED)
            robot.update(q)
            v_tip.append(robot.tip_linear_jacobian @ out.qdot)
            d_min = min(d_min, out.diagnostics.min_distance_m)
            q = q + out.qdot * DT
        assert d_min >= QPFilterParams().safety_distance_m - 1e-6
        accel = np.diff(v_tip, axis=0) / DT
        jerk = np.linalg.norm(np.diff(accel, axis=0), axis=1) / DT
        peak_jerk[onset_s] = jerk[200:].max()  # after the tip filter's own start-up
    with_onset, without = peak_jerk.values()
    assert with_onset < 10.0  # m/s^3
    assert without > 100.0  # the kick the onset rows remove


def test_pushing_into_a_fixture_stops_at_the_safety_distance(robot, below_tip) -> None:
    _, worst_rcm, d = _tip_descends_into(robot, below_tip, 1500)
    d_s = QPFilterParams().safety_distance_m
    assert d.min() >= d_s - 1e-6  # never closer than d_s = 1 mm
    assert abs(d[-1] - d_s) < 1e-4  # and it stops there, not anywhere short of it
    assert np.ptp(d[-100:]) < 1e-5  # at rest for the last 0.1 s, still pushed
    assert worst_rcm < 1e-3


def test_started_inside_a_fixture_the_command_increases_the_distance(robot) -> None:
    robot.update(robot.home_q)
    tip = robot.tip_position()
    fixtures = FixtureSet(
        [box_fixture("around_tip", tip + [-0.03, -0.03, -0.03], tip + [0.03, 0.03, 0.005])]
    )
    qp = QPFilter(robot, fixtures, robot.description.trocar_in_base)
    q = robot.home_q.copy()
    out = qp.step(q, np.zeros(3), DT)
    d0 = out.diagnostics.min_distance_m
    assert d0 < 0
    for _ in range(20):
        q = q + out.qdot * DT
        out = qp.step(q, np.zeros(3), DT)
    assert out.diagnostics.min_distance_m > d0


def test_a_fixture_added_onto_the_shaft_is_left_and_every_cycle_inside_is_reported(robot):
    """As in the paper's workflow, a fixture closed around the instrument's last mark: the
    operator keeps pushing in at 5 cm/s, the filter moves the shaft out to the safety
    distance within the rate limit, and each cycle inside it is ``RECOVERING``."""
    robot.update(robot.home_q)
    tip = robot.tip_position()
    fixtures = FixtureSet()
    qp = QPFilter(robot, fixtures, robot.description.trocar_in_base)
    judge = DistanceEngine(fixtures, backend="coal")
    d_s, limit = qp.params.safety_distance_m, qp.params.max_joint_accel_rad_s2 * DT + 1e-9
    q, prev, inside, reported, out_at = robot.home_q.copy(), np.zeros(robot.nq), 0, 0, None
    for k in range(1500):
        if k == 100:
            fixtures.add(box_fixture("onto", tip + [-0.03, -0.03, -0.03], tip + [0.03, 0.03, 0.0]))
        robot.update(q)
        d = (
            judge.query(robot.capsule_segments(), robot.capsule_radii).distance.min()
            if k > 100
            else 1.0
        )
        out = qp.step(q, np.array([0.0, 0.0, -0.05]), DT)
        assert np.max(np.abs(out.qdot - prev)) <= limit
        if d < d_s - 2e-4:  # clearly inside by the independent distance
            inside += 1
            reported += (
                out.status is ControlStatus.RECOVERING and "'onto'" in out.diagnostics.message
            )
        elif d > d_s - 1e-4 and out_at is None and k > 100:  # out (converges from below)
            out_at = k
        q, prev = q + out.qdot * DT, out.qdot
    assert inside > 100 and reported == inside
    assert out_at is not None and out_at < 1100, out_at  # out within a second
    assert out.status is ControlStatus.CONSTRAINED and not out.diagnostics.message
    assert out.diagnostics.min_distance_m > d_s - 1e-4


def test_a_forced_infeasible_case_stops_and_names_every_row_of_its_problem(robot) -> None:
    robot.update(robot.home_q)
    tip = robot.tip_position()
    # Two slabs 2 cm apart pinch the shaft; with d_s = 3 cm both rows demand to move away.
    left = box_fixture("left", tip + [-0.06, -0.05, -0.05], tip + [-0.01, 0.05, 0.05])
    right = box_fixture("right", tip + [0.01, -0.05, -0.05], tip + [0.06, 0.05, 0.05])
    params = QPFilterParams(safety_distance_m=0.03, activation_distance_m=0.05)
    qp = QPFilter(robot, FixtureSet([left, right]), robot.description.trocar_in_base, params=params)
    out = qp.step(robot.home_q, np.zeros(3), DT)
    assert out.status is ControlStatus.HOLD_INFEASIBLE
    assert np.all(out.qdot == 0.0)
    rows = out.diagnostics.conflicting_rows
    assert rows == qp.row_labels + ("rcm_x", "rcm_y")  # the problem's rows, in row order
    assert {"distance[shaft,left]", "distance[shaft,right]"} <= set(rows)


def test_bad_input_holds_and_bad_construction_raises(robot, below_tip) -> None:
    qp = QPFilter(robot, below_tip, robot.description.trocar_in_base)
    for q, v, dt in [
        (np.full(robot.nq, np.nan), np.zeros(3), DT),
        (robot.home_q, np.array([np.inf, 0, 0]), DT),
        (robot.home_q, np.zeros(3), 0.0),
        (robot.home_q[:3], np.zeros(3), DT),
    ]:
        out = qp.step(q, v, dt)
        assert out.status is ControlStatus.INVALID_INPUT
        assert np.all(np.isfinite(out.qdot)) and np.all(out.qdot == 0)
    for v, dt, roll in [([[1], [2, 3]], DT, 0.0), ("abc", DT, 0.0), (np.zeros(3), "x", 0.0),
                        (np.zeros(3), None, 0.0), (np.zeros(3), DT, "r")]:  # fmt: skip
        with pytest.raises(InvalidInputError, match="v_des must be"):
            qp.build(robot.home_q, v, dt, roll)
    with pytest.raises(UnknownBackendError, match="nope"):
        QPFilter(robot, below_tip, robot.description.trocar_in_base, solver="nope")
    with pytest.raises(InvalidInputError, match="damper_speed_mps"):
        QPFilterParams(damper_speed_mps=-1.0)
    with pytest.raises(InvalidInputError, match="unknown capsules"):
        QPFilter(
            robot,
            below_tip,
            robot.description.trocar_in_base,
            params=QPFilterParams(capsules=("wing",)),
        )


@pytest.mark.parametrize(
    ("capsules", "shaft_held"), [(("shaft", "link7"), True), (("link1", "link2"), False)]
)
def test_a_subset_of_capsules_constrains_exactly_those(robot, below_tip, capsules, shaft_held):
    # Out of the robot's order on purpose: each row must belong to the capsule it names.
    params = QPFilterParams(capsules=capsules)
    q, _, _ = _tip_descends_into(robot, below_tip, 900, params=params)
    robot.update(q)
    shaft = robot.capsule_names.index("shaft")
    judge = DistanceEngine(below_tip, backend="brute")
    d = judge.query(robot.capsule_segments()[[shaft]], robot.capsule_radii[[shaft]]).distance
    assert (float(d.min()) > 0.5e-3) is shaft_held


def test_band_mode_keeps_the_rcm_inside_its_band(robot, below_tip) -> None:
    params = QPFilterParams(rcm_mode="band", rcm_band_m=0.5e-3)
    _, worst_rcm, d = _tip_descends_into(robot, below_tip, 800, params=params)
    min_d = d.min()
    assert worst_rcm <= np.sqrt(2) * 0.5e-3 + 1e-6  # the band bounds each lateral axis
    assert min_d > 0.0


def test_a_fixture_added_mid_motion_is_respected_next_cycle(robot) -> None:
    fixtures = FixtureSet()
    qp = QPFilter(robot, fixtures, robot.description.trocar_in_base)
    q = robot.home_q.copy()
    for k in range(1200):
        if k == 100:  # "during the surgery": a fixture appears 1.5 cm below the tip
            fixtures.add(box_fixture("late", [0.40, -0.05, 0.0], [0.50, 0.05, 0.105]))
        out = qp.step(q, np.array([0.0, 0.0, -0.1]), DT)
        q = q + out.qdot * DT
    assert out.diagnostics.active_constraints > 0
    assert out.diagnostics.min_distance_m > 0.0


def test_every_pair_in_reach_keeps_its_safety_row_whatever_the_row_budget(robot) -> None:
    """Tens of small fixtures around the instrument, most added mid-run, and a budget of 2
    distance rows: more pairs need a closest-point row than the budget holds, and each
    gets one (the capacity grows with the pairs), so no capsule comes closer than the
    safety distance (brute-force judged every cycle). When the closest candidates took the
    budget, the shaft went 9 mm into a fixture left without a row.
    """
    rng = np.random.default_rng(4)
    robot.update(robot.home_q)
    tip = robot.tip_position()

    def blob(i: int) -> Fixture:
        while True:
            c = tip + rng.uniform([-0.06, -0.06, -0.08], [0.06, 0.06, 0.02])
            if np.linalg.norm(c[:2] - tip[:2]) > 0.015:  # clear of the shaft at home
                points = c + rng.normal(scale=0.004, size=(12, 3))
                return Fixture.from_points(points, merge_radius=1e-4, inflation=1.1, name=f"f{i}")

    fixtures = FixtureSet([blob(i) for i in range(10)])
    params = QPFilterParams(max_distance_rows=2)
    qp = QPFilter(robot, fixtures, robot.description.trocar_in_base, params=params)
    judge = DistanceEngine(fixtures, backend="brute")
    q, goal, most_rows, closest = robot.home_q.copy(), tip, 0, np.inf
    for k in range(3000):
        if k == 200:  # during the surgery: 50 more
            for i in range(10, 60):
                fixtures.add(blob(i))
        if k % 300 == 0:
            goal = tip + rng.uniform([-0.07, -0.07, -0.09], [0.07, 0.07, 0.03])
        robot.update(q)
        out = qp.step(q, np.clip(8.0 * (goal - robot.tip_position()), -0.3, 0.3), DT)
        assert not out.status.is_fallback, out.diagnostics.message
        most_rows = max(most_rows, qp.damper.safety_rows)
        q = q + out.qdot * DT
        robot.update(q)
        pairs = judge.query(robot.capsule_segments(), robot.capsule_radii)
        closest = min(closest, float(pairs.distance.min()))
    assert most_rows > params.max_distance_rows  # the budget was exceeded
    assert closest >= params.safety_distance_m - BREACH_TOLERANCE_M


def test_fixtures_added_while_a_step_runs_stop_that_step_and_the_next_one_grows(robot):
    """Fixtures added between the filter's size check and the damper's query (another
    thread): that cycle holds, reported, instead of writing rows past the buffer; the next
    cycle sizes the problem for every pair and runs.
    """
    fixtures = FixtureSet([box_fixture("below", [0.40, -0.05, 0.0], [0.50, 0.05, 0.105])])
    qp = QPFilter(robot, fixtures, robot.description.trocar_in_base)
    q, v = robot.home_q.copy(), np.array([0.0, 0.0, -0.05])
    assert qp.step(q, v, DT).status is ControlStatus.CONSTRAINED
    engine, query = qp.damper.engine, qp.damper.engine.query

    def racing_query(*args):  # the other thread adds its fixtures just before this query
        engine.query = query
        for i in range(12):  # 8 capsules x 13 fixtures: more rows than the 7 x 24 reserved
            x = 0.3 + 0.02 * i
            fixtures.add(box_fixture(f"b{i}", [x, 0.1, 0.0], [x + 0.01, 0.11, 0.01]))
        return query(*args)

    engine.query = racing_query
    out = qp.step(q, v, DT)
    assert out.status is ControlStatus.HOLD and "were added after" in out.diagnostics.message
    out = qp.step(q, v, DT)
    assert out.status is ControlStatus.CONSTRAINED and qp.damper.capacity == ROWS_PER_PAIR * 8 * 13


def test_build_is_pure_and_step_is_build_then_solve(robot, below_tip) -> None:
    trocar = robot.description.trocar_in_base
    a, b = QPFilter(robot, below_tip, trocar), QPFilter(robot, below_tip, trocar)
    q, v = robot.home_q.copy(), np.array([0.0, 0.02, -0.1])
    for k in range(400):  # into the fixture and along it: rows enter, planes are kept
        first, again = a.build(q, v, DT), a.build(q, v, DT)
        for name in ("P", "q", "G", "h", "A", "b", "lb", "ub"):
            x, y = getattr(first, name), getattr(again, name)
            assert (x is None and y is None) or np.array_equal(x, y), (k, name)
        out_a, out_b = a.step(q, v, DT), b.step(q, v, DT)  # b never built
        assert np.array_equal(out_a.qdot, out_b.qdot), k
        q = q + out_a.qdot * DT
    assert out_a.status is ControlStatus.CONSTRAINED


@pytest.mark.parametrize("decel", [0.5, 1.5, 20.0])
def test_the_viability_bound_stops_in_time_and_is_tight(decel) -> None:
    from vfix.control.constraints import braking_speed

    rng = np.random.default_rng(4)
    for gap in rng.uniform(1e-5, 0.05, size=200):
        v = braking_speed(gap, decel, DT)

        def travel(v0: float) -> float:  # one cycle at v0, then brake at decel per cycle
            total, speed = v0 * DT, v0
            while speed > 0:
                speed = max(0.0, speed - decel * DT)
                total += speed * DT
            return total

        assert travel(v) <= gap + 1e-12
        assert travel(v * 1.05 + 2 * decel * DT) > gap  # a faster approach does not stop
    assert braking_speed(0.0, decel, DT) == 0.0 and braking_speed(-1.0, decel, DT) == 0.0


def test_the_joint_box_is_never_empty_and_never_leaves_the_rate_limit(robot) -> None:
    from vfix.control.constraints import JointBox

    box = JointBox(robot.q_lower, robot.q_upper, robot.v_max, margin_rad=0.05,
                   gain_per_s=10.0, max_accel_rad_s2=15.0)  # fmt: skip
    rng = np.random.default_rng(5)
    lb, ub = np.zeros(robot.nq), np.zeros(robot.nq)
    step = 15.0 * DT
    for _ in range(2000):
        q = rng.uniform(robot.q_lower - 0.01, robot.q_upper + 0.01)
        prev = rng.uniform(-robot.v_max, robot.v_max)
        box.write(q, prev, DT, lb, ub)
        assert np.all(lb <= ub)
        assert np.all(lb >= prev - step - 1e-15) and np.all(ub <= prev + step + 1e-15)
        # Where the joint may keep its speed, it may: the box is not tighter than needed.
        gap_hi = robot.q_upper - 0.05 - q
        free = (gap_hi > 0.5) & (q - robot.q_lower - 0.05 > 0.5)
        assert np.all((lb <= prev) & (prev <= ub) | ~free)


def test_a_controlled_stop_decelerates_within_the_rate_limit_to_rest() -> None:
    from vfix.control.constraints import stop_command

    qdot, step = np.array([0.4, -1.2, 0.0, 0.05, 2.0, -0.3, 0.7]), 15.0 * DT
    cycles = 0
    while qdot.any() and cycles < 1000:
        nxt = stop_command(qdot, step, np.empty(7))
        assert np.all(np.abs(nxt - qdot) <= step + 1e-15)
        assert np.all(nxt * qdot >= 0) and np.all(np.abs(nxt) <= np.abs(qdot))
        qdot, cycles = nxt, cycles + 1
    assert cycles == int(np.ceil(2.0 / step))  # the fastest joint at full deceleration


def test_the_reach_is_achievable_inside_the_rcm_null_space() -> None:
    from vfix.control.constraints.reach import null_space_reach, rcm_corrected, rcm_null_projector

    rng = np.random.default_rng(6)
    beta_a = 7.5
    for _ in range(200):
        J = rng.normal(size=(2, 7)) * 0.3
        r = rng.normal(size=7) * 0.2
        N = rcm_null_projector(J, np.zeros((7, 7)))
        reach = null_space_reach(r, N, beta_a)
        # The change the reach promises: within beta a dt per joint, RCM rows untouched.
        v = r @ N
        step = -beta_a * DT * v / np.abs(v).max()
        assert np.abs(step).max() <= beta_a * DT + 1e-15
        np.testing.assert_allclose(J @ step, 0.0, atol=1e-12)
        np.testing.assert_allclose(r @ step, -reach * DT, rtol=1e-12)
        # The RCM-corrected command meets the RCM rows with the least change.
        prev, b = rng.normal(size=7), rng.normal(size=2) * 0.01
        base = rcm_corrected(J, b, prev, np.zeros(7))
        np.testing.assert_allclose(J @ base, b, atol=1e-12)
        np.testing.assert_allclose(N @ (base - prev), 0.0, atol=1e-12)


@pytest.mark.parametrize("cutoff_hz", [0.0, 6.0, 20.0])
def test_the_tip_filter_is_the_first_order_low_pass_it_claims(
    robot: RobotModel, cutoff_hz: float
) -> None:
    """No fixture, far from every limit: after a step of the operator's velocity, each
    cycle's tip velocity is (dt v* + tau v_prev) / (dt + tau), tau = 1 / (2 pi f_c)."""
    params = QPFilterParams(tip_filter_hz=cutoff_hz)
    qp = QPFilter(robot, FixtureSet(), robot.description.trocar_in_base, params=params)
    tau = params.tip_filter_time_s
    v_star = np.array([0.001, -0.0005, 0.00075])  # small: the rate limit never binds
    q, v_tip = robot.home_q.copy(), np.zeros(3)
    for _ in range(60):
        out = qp.step(q, v_star, DT)
        assert out.status is ControlStatus.OK
        robot.update(q)
        v_new = robot.tip_linear_jacobian @ out.qdot
        expected = (DT * v_star + tau * v_tip) / (DT + tau)
        # the posture pull and the damping move the tip a little too (weights 1e-4, 1e-5)
        assert np.linalg.norm(v_new - expected) < 0.01 * np.linalg.norm(v_star)
        q, v_tip = q + out.qdot * DT, v_new
    assert np.linalg.norm(v_tip - v_star) < (0.02 if tau < 0.02 else 0.2) * np.linalg.norm(v_star)


@pytest.mark.parametrize("rcm_mode", ["equality", "band"])
def test_the_one_call_fixed_part_writes_what_each_family_writes(robot, below_tip, rcm_mode):
    # qp_cycle.fixed_part runs kinematics, RCM, cost, RCM rows and box in one compiled
    # call; the families' own writes, one by one, are the reference, to the bit.
    from vfix.control.constraints import Cycle
    from vfix.control.qp_kernels import COST_WEIGHTS, assemble_cost

    trocar = robot.description.trocar_in_base
    qp = QPFilter(robot, below_tip, trocar, params=QPFilterParams(rcm_mode=rcm_mode))
    rng = np.random.default_rng(7)
    for _ in range(5):
        q = robot.home_q + rng.uniform(-0.05, 0.05, robot.nq)
        qp.qdot_prev[:] = rng.uniform(-0.01, 0.01, robot.nq)
        v, roll, dt = rng.normal(size=3) * 0.02, float(rng.normal()) * 0.1, 1e-3
        qp.build(q, v, dt, roll)
        built = qp._qp
        robot.update(q)
        r, J_r = robot.rcm(trocar)
        n, p = robot.nq, qp.params
        H, g = np.empty((n, n)), np.empty(n)
        weights = np.array([getattr(p, name) for name in COST_WEIGHTS])
        assemble_cost(
            (robot.tip_linear_jacobian, robot.tip_roll_row, J_r[:2]),
            (v, roll, r[:2], q, robot.home_q, qp.qdot_prev, dt), weights, H, g,
        )  # fmt: skip
        cycle = Cycle(robot, q, qp.qdot_prev.copy(), dt, trocar, r[:2], J_r[:2], np.empty(n))
        rows, lower, upper = np.empty((2, n)), np.empty(2), np.empty(2)
        assert qp.rcm.write(cycle, rows, lower, upper) == 2
        lb, ub = np.empty(n), np.empty(n)
        qp.box.write(q, qp.qdot_prev, dt, lb, ub)
        assert np.array_equal(built.H, H) and np.array_equal(built.g, g)
        assert np.array_equal(built.M[:2], rows)
        assert np.array_equal(built.lo[n : n + 2], lower)
        assert np.array_equal(built.hi[n : n + 2], upper)
        assert np.array_equal(built.lo[:n], lb) and np.array_equal(built.hi[:n], ub)


def _layouts(x: np.ndarray) -> dict[str, object]:
    """``x`` as the layouts a caller may pass: each reads as the same numbers."""
    strided = np.zeros(2 * x.size)[::2]
    strided[:] = x
    read_only = x.copy()
    read_only.flags.writeable = False
    unaligned = np.frombuffer(b"\0" + x.tobytes(), dtype=np.float64, offset=1)
    return {"list": x.tolist(), "strided": strided, "read-only": read_only, "unaligned": unaligned}


def test_kernel_array_passes_a_kernel_layout_through_and_copies_any_other() -> None:
    x = np.arange(7.0)
    assert kernel_array(x) is x
    for name, other in _layouts(x).items():
        out = kernel_array(other)
        assert out.flags.carray and out.dtype == np.float64, name
        assert np.array_equal(out, x), name
    assert kernel_array(np.arange(3)).dtype == np.float64


def test_every_input_layout_gives_the_same_command_to_the_bit(robot: RobotModel) -> None:
    trocar = robot.description.trocar_in_base
    fixtures = FixtureSet([box_fixture("below", [0.40, -0.05, 0.0], [0.50, 0.05, 0.105])])
    rng = np.random.default_rng(3)
    q = robot.home_q + rng.uniform(-0.02, 0.02, robot.nq)
    v = np.array([0.0, 0.01, -0.05])
    reference = QPFilter(robot, fixtures, trocar).step(q, v, 1e-3)
    for name, q_as in _layouts(q).items():
        for v_name, v_as in (("v as array", v), ("v " + name, _layouts(v)[name])):
            out = QPFilter(robot, fixtures, trocar).step(q_as, v_as, 1e-3)
            assert out.status is reference.status, (name, v_name)
            assert np.array_equal(out.qdot, reference.qdot), (name, v_name)
    robot.update(_layouts(q)["strided"])
    strided_tip = robot.tip_position()
    robot.update(q)
    assert np.array_equal(strided_tip, robot.tip_position())


@pytest.mark.parametrize("change", ["add", "replace"])
def test_a_changed_fixture_set_rebinds_the_dampers_to_its_buffers(robot, change) -> None:
    # After the change the engine holds new result buffers; a damper still bound to the old
    # ones would read the old fixtures' last distances. A filter built on the new set is
    # the reference for the closest-point rows (the comfort rows and the bounds also read
    # the pair memory, which a replaced fixture keeps). Not to the bit: the fresh filter's
    # tracker warmed up at home, and a tracked pair's witness points differ from a full
    # search's in the last bits.
    trocar = robot.description.trocar_in_base
    fixtures = FixtureSet([box_fixture("below", [0.40, -0.05, 0.0], [0.50, 0.05, 0.105])])
    qp = QPFilter(robot, fixtures, trocar)
    q, v = robot.home_q.copy(), np.array([0.0, 0.0, -0.05])
    for _ in range(20):
        q = q + qp.step(q, v, 1e-3).qdot * 1e-3
    side = box_fixture("side", [0.40, 0.03, 0.0], [0.50, 0.13, 0.2])
    if change == "add":
        fixtures.add(side)
    else:
        fixtures.replace(box_fixture("below", [0.40, -0.05, 0.0], [0.50, 0.05, 0.112]))
    fresh = QPFilter(robot, fixtures, trocar)
    fresh.qdot_prev[:] = qp.qdot_prev
    built, reference = qp.build(q, v, 1e-3), fresh.build(q, v, 1e-3)
    assert reference.G is not None and len(reference.h) > 0
    k = fresh.damper.safety_rows
    assert k > 0 and qp.damper.safety_rows == k
    rows = slice(1, 1 + k)  # the damper's, after the insertion row
    assert qp.row_labels[rows] == fresh.row_labels[rows]
    assert any("side" in label for label in qp.row_labels[rows]) == (change == "add")
    assert np.allclose(built.G[rows], reference.G[rows], rtol=0, atol=1e-12)
    assert qp.damper.min_distance_m == pytest.approx(fresh.damper.min_distance_m, abs=1e-12)


def test_the_insertion_row_matches_finite_differences(robot: RobotModel) -> None:
    """The insertion row is the rate of the trocar's coordinate along the shaft."""
    trocar = robot.description.trocar_in_base
    qp = QPFilter(robot, FixtureSet([]), trocar)

    def along(q: np.ndarray) -> float:
        robot.update(q)
        return float(robot.rcm(trocar)[0][2])

    rng, h = np.random.default_rng(1), 1e-6
    for _ in range(3):
        q = robot.home_q + rng.normal(scale=0.02, size=robot.nq)
        row = qp.build(q, np.zeros(3), DT).G[qp.row_labels.index("insertion")]
        steps = np.eye(robot.nq) * h
        fd = [(along(q + e) - along(q - e)) / (2 * h) for e in steps]
        np.testing.assert_allclose(row, fd, rtol=0, atol=1e-7)


@pytest.mark.parametrize(("tip_s_m", "refused"), [(0.03, True), (-0.03, True), (0.0301, False)])
def test_a_shaft_too_short_for_its_insertion_margins_is_refused(tip_s_m, refused) -> None:
    """Shorter than three margins, the trocar would have under a margin to move along the
    shaft (at twice the margin, an interval 1.4e-17 m wide was accepted)."""
    rcm = np.zeros(3), np.zeros((3, 7))
    if refused:
        with pytest.raises(InvalidInputError, match="insertion_margin_m"):
            InsertionLimits(rcm, tip_s_m, 0.01, 10.0, 7.5)
    else:
        assert np.ptp(InsertionLimits(rcm, tip_s_m, 0.01, 10.0, 7.5).limits_m) > 0.01


def test_a_fixture_added_just_ahead_of_a_fast_tip_is_met_braking_at_the_rate_limit(robot):
    # From 0.3 m/s with 10 mm to go, braking at the comfort 1.5 m/s^2 needs 30 mm: the
    # breach is certain, so the filter brakes as hard as the rate limit allows (the RCM
    # kept) and stops at d_s; it entered the fixture by 17 mm when it braked at alpha.
    fixtures = FixtureSet()
    qp = QPFilter(robot, fixtures, robot.description.trocar_in_base)
    q, v = robot.home_q.copy(), np.array([0.0, 0.0, -0.3])
    qp.reset(q)
    for _ in range(300):
        out = qp.step(q, v, DT)
        q = q + out.qdot * DT
    robot.update(q)
    tip, radius = robot.tip_position().copy(), 0.004
    top = tip[2] - radius - 0.010
    fixtures.add(box_fixture("ahead", tip - [0.03, 0.03, 0.05], [*(tip[:2] + 0.03), top]))
    d_s, prev, worst = qp.params.safety_distance_m, out.qdot.copy(), np.inf
    for _ in range(600):
        out = qp.step(q, v, DT)
        assert out.status is ControlStatus.CONSTRAINED
        assert np.abs(out.qdot - prev).max() <= qp.rate_limit_rad_s2 * DT * (1 + 1e-6)
        assert out.diagnostics.rcm_error_m < 1e-5
        worst = min(worst, out.diagnostics.min_distance_m)
        prev, q = out.qdot.copy(), q + out.qdot * DT
    assert worst > d_s - BREACH_TOLERANCE_M
