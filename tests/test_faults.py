"""Faults in the control loop end in a documented safe state, for every controller.

The states are listed in :mod:`vfix.control.controller` (and the stale-command hold in
:mod:`vfix.control.watchdog`): each test drives a fault into ``Controller.step`` (or the
watchdog) and checks the status, that the command is finite, that a hold is the
controlled stop of the previous command (decelerated within the stop's rate, zero force),
and that nothing raises. Determinism: two runs of one short episode give bit-identical
logs (timing columns excepted).
"""

from __future__ import annotations

import dataclasses
import itertools
import json

import numpy as np
import pytest

from vfix.control import CONTROLLER_NAMES, CommandWatchdog, ControlStatus, make_controller
from vfix.errors import FixtureFileError, InvalidInputError
from vfix.fixtures import Fixture, FixtureMotion, FixtureSet
from vfix.robot import RobotModel
from vfix.scenarios import loads_scenario
from vfix.sim import EpisodeLog, run_episode

DT = 1e-3
DOWN = np.array([0.0, 0.0, -0.05])  # [m/s]
TIMING = ("step_time_us", "step_cpu_us", "cycle_time_us")
HOLDS = (
    ControlStatus.HOLD,
    ControlStatus.INVALID_INPUT,
    ControlStatus.HOLD_INFEASIBLE,
    ControlStatus.HOLD_SOLVER,
)
STOP_STEP = 15.0 * DT  # the default controlled stop's change per cycle [rad/s]


def box(name: str, lo, hi) -> Fixture:
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    corners = [[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])]
    return Fixture.from_points(np.array(corners), merge_radius=1e-4, inflation=1.0, name=name)


def below_tip(gap_m: float = 0.015) -> Fixture:
    """A box whose top face is ``gap_m`` below the home tip (0.45, 0, 0.12)."""
    return box("below", [0.40, -0.05, 0.0], [0.50, 0.05, 0.12 - gap_m])


def controller(name: str, robot: RobotModel, fixtures: FixtureSet, **overrides):
    return make_controller(name, robot, fixtures, robot.description.trocar_in_base, **overrides)


def assert_safe(out, statuses=None, prev=None) -> None:
    """``prev``: the command before this one (None: at rest)."""
    assert np.all(np.isfinite(out.qdot)) and np.all(np.isfinite(out.force))
    if out.status in HOLDS:
        prev = np.zeros_like(out.qdot) if prev is None else prev
        # The controlled stop: the previous command scaled toward zero, one step at a time.
        assert not out.force.any()
        assert np.all(np.abs(out.qdot - prev) <= STOP_STEP + 1e-12)
        assert np.all(out.qdot * prev >= 0) and np.all(np.abs(out.qdot) <= np.abs(prev))
        assert out.diagnostics.message
    if statuses is not None:
        assert out.status in statuses, out.diagnostics.message


# --- operator input stale --------------------------------------------------------------
@pytest.mark.parametrize("name", CONTROLLER_NAMES)
def test_a_stale_command_holds_and_fresh_commands_resume(robot, name) -> None:
    guard = CommandWatchdog(controller(name, robot, FixtureSet([below_tip()])), timeout_s=0.02)
    q = robot.home_q.copy()
    first = guard.step(q, DT, now_s=0.0)
    assert_safe(first, [ControlStatus.HOLD])
    assert "no operator command" in first.diagnostics.message
    statuses, prev = [], first.qdot
    for k in range(80):
        t = k * DT
        if k < 30 or k >= 60:  # the master stops sending between 30 ms and 60 ms
            guard.command(DOWN, t_s=t)
        out = guard.step(q, DT, now_s=t)
        assert_safe(out, prev=prev)
        statuses.append(out.status)
        q, prev = q + out.qdot * DT, out.qdot
    # The last command (t = 29 ms) is used until it is 20 ms old, then the arm holds.
    assert ControlStatus.HOLD not in statuses[:50]
    assert set(statuses[50:60]) == {ControlStatus.HOLD}
    assert ControlStatus.HOLD not in statuses[60:]
    assert guard.stale_cycles == 1 + 10
    for now, text in ((0.05, "future"), (float("nan"), "stale")):
        guard.command(DOWN, t_s=0.06)
        out = guard.step(q, DT, now_s=now)
        assert_safe(out, [ControlStatus.HOLD], prev=prev)
        assert text in out.diagnostics.message
        prev = out.qdot


def test_watchdog_rejects_bad_construction(robot) -> None:
    c = controller("qp", robot, FixtureSet())
    for kwargs in ({"timeout_s": 0.0}, {"timeout_s": float("nan")}, {"timeout_s": "1"}):
        with pytest.raises(InvalidInputError, match="timeout_s"):
            CommandWatchdog(c, **kwargs)
    with pytest.raises(InvalidInputError, match="Controller"):
        CommandWatchdog(object())


# --- NaN/inf and mis-shaped input, joints outside their limits ------------------------------
@pytest.mark.parametrize("name", CONTROLLER_NAMES)
def test_nan_inf_and_bad_shapes_in_any_input_hold(robot, name) -> None:
    c = controller(name, robot, FixtureSet([below_tip()]))
    q = robot.home_q
    nan_q = q.copy()
    nan_q[3] = np.nan
    cases = [
        (nan_q, DOWN, DT, 0.0),
        (q + np.inf, DOWN, DT, 0.0),
        (q, [np.nan, 0, 0], DT, 0.0),
        (q, [0, -np.inf, 0], DT, 0.0),
        (q, DOWN, np.nan, 0.0),
        (q, DOWN, np.inf, 0.0),
        (q, DOWN, 0.0, 0.0),
        (q, DOWN, -DT, 0.0),
        (q, DOWN, DT, np.nan),
        (q, DOWN, DT, np.inf),
        (q[:5], DOWN, DT, 0.0),
        (q, DOWN[:2], DT, 0.0),
        (np.array([]), DOWN, DT, 0.0),
        ("q", DOWN, DT, 0.0),
        (q, None, DT, 0.0),
        (q, DOWN, "1e-3", 0.0),
        ([[0.0] * 7], DOWN, DT, 0.0),
    ]
    for args in cases:
        assert_safe(c.step(*args), [ControlStatus.INVALID_INPUT])
    assert_safe(c.step(q, DOWN, DT), [ControlStatus.OK, ControlStatus.CONSTRAINED])


@pytest.mark.parametrize("name", CONTROLLER_NAMES)
def test_joints_outside_their_limits_are_rejected_beyond_the_tolerance(robot, name) -> None:
    c = controller(name, robot, FixtureSet([below_tip()]))
    q = robot.home_q.copy()
    q[3] = robot.q_upper[3] + 0.3  # an implausible measurement
    out = c.step(q, DOWN, DT)
    assert_safe(out, [ControlStatus.INVALID_INPUT])
    assert "joint 4" in out.diagnostics.message and "limits" in out.diagnostics.message
    q[3] = robot.q_upper[3] + 0.5 * c.joint_limit_tolerance_rad  # encoder noise: accepted
    out = c.step(q, DOWN, DT)  # (far from home: the shaft is off the trocar here)
    assert_safe(out)
    assert out.status is not ControlStatus.INVALID_INPUT, out.diagnostics.message
    with pytest.raises(InvalidInputError, match="joint_limit_tolerance_rad"):
        c.set_joint_limit_tolerance(-1.0)


# --- solver failure, internal errors, non-finite results --------------------------------
def pinch(robot: RobotModel) -> FixtureSet:
    """Two slabs 2 cm apart around the home tip: with a 3 cm safety distance both
    demand to move away, so no command is feasible."""
    robot.update(robot.home_q)
    tip = robot.tip_position()
    left = box("left", tip + [-0.06, -0.05, -0.05], tip + [-0.01, 0.05, 0.05])
    right = box("right", tip + [0.01, -0.05, -0.05], tip + [0.06, 0.05, 0.05])
    return FixtureSet([left, right])


SOLVERS = [n for n in CONTROLLER_NAMES if n.startswith(("qp", "placo"))]


@pytest.mark.parametrize("name", SOLVERS)
def test_an_impossible_problem_holds(robot, name) -> None:
    c = controller(name, robot, pinch(robot), safety_distance_m=0.03, activation_distance_m=0.05)
    for _ in range(3):
        out = c.step(robot.home_q, DOWN, DT)
        assert_safe(out, [ControlStatus.HOLD_INFEASIBLE])
        assert "infeasible" in out.diagnostics.message


def test_every_stop_inside_a_fixture_names_the_pair_and_depth(robot) -> None:
    """Two slabs closing on the shaft from both sides (30 mm at 3 Hz): the QP, the soft-RCM
    QP and the braking QP all fail, and the blind stop's message named nothing while the
    shaft was up to 14 mm inside a slab."""
    robot.update(robot.home_q)
    tip = robot.tip_position()
    left = box("left", tip + [-0.02, 0.02, 0.01], tip + [0.02, 0.04, 0.05])
    right = box("right", tip + [-0.02, -0.04, 0.01], tip + [0.02, -0.02, 0.05])
    fixtures = FixtureSet([left, right])
    c = controller("qp", robot, fixtures)
    q, stops, d_s = robot.home_q.copy(), 0, c.params.safety_distance_m
    for k in range(450):
        s, v = np.sin(3 * np.pi * k * DT) ** 2, 0.09 * np.pi * np.sin(6 * np.pi * k * DT)
        fixtures.set_motions({
            "left": FixtureMotion(np.eye(3), [0, -0.03 * s, 0], [0, -v, 0]),
            "right": FixtureMotion(np.eye(3), [0, 0.03 * s, 0], [0, v, 0]),
        })  # fmt: skip
        out = c.step(q, np.zeros(3), DT)
        assert_safe(out)
        if out.diagnostics.min_distance_m < d_s - 1e-4:
            assert "mm from fixture" in out.diagnostics.message, (k, out.diagnostics.message)
            stops += out.status in HOLDS
        q = q + out.qdot * DT
    assert stops  # the case: stops inside a fixture


@pytest.mark.parametrize("name", [n for n in SOLVERS if n.startswith("qp")])
@pytest.mark.parametrize("setting", [("max_iter", 1), ("eps_abs", 0.0)])
def test_a_solver_that_stops_early_or_never_converges_falls_back_safely(robot, name, setting):
    c = controller(name, robot, FixtureSet([below_tip(0.005)]), solver="proxsuite")
    make_qp = c.backend._new

    def crippled(n_in: int, n_eq: int):
        qp = make_qp(n_in, n_eq)
        setattr(qp.settings, *setting)  # one iteration, or a tolerance never met
        return qp

    c.backend._new = crippled
    c.backend._qps.clear()  # the solvers built while the filter warmed up
    c.backend.reset()
    q, fallbacks, prev = robot.home_q.copy(), [], np.zeros(robot.nq)
    for _ in range(30):
        out = c.step(q, DOWN, DT)
        assert_safe(out, prev=prev)
        assert np.all(np.abs(out.qdot - prev) <= c.rate_limit_rad_s2 * DT + 1e-9)
        fallbacks.append(out.status)
        q, prev = q + out.qdot * DT, out.qdot
    if setting[0] == "max_iter":  # cold starts fail, warm-started solves then converge
        assert {ControlStatus.RCM_RELAXED, ControlStatus.HOLD_SOLVER} & set(fallbacks)
    else:
        assert set(fallbacks) == {ControlStatus.HOLD_SOLVER}
        assert "not_converged" in out.diagnostics.message


@pytest.mark.parametrize("name", [n for n in SOLVERS if n.startswith("qp")])
def test_a_qpsolvers_backend_without_a_solution_holds_as_not_converged(robot, name) -> None:
    """quadprog on the pinch (an infeasible problem): qpsolvers returns no solution and
    no reason, so the filter stops with ``HOLD_SOLVER``, not ``HOLD_INFEASIBLE``."""
    c = controller(name, robot, pinch(robot), solver="quadprog", safety_distance_m=0.03,
                   activation_distance_m=0.05)  # fmt: skip
    # qpsolvers does not say why a solve failed: reported as "did not converge".
    assert_safe(c.step(robot.home_q, DOWN, DT), [ControlStatus.HOLD_SOLVER])


@pytest.mark.parametrize("name", CONTROLLER_NAMES)
@pytest.mark.parametrize("fault", ["raises", "nan"])
def test_an_internal_failure_stops_and_restarts_from_the_stop(robot, name, fault) -> None:
    c = controller(name, robot, FixtureSet([below_tip()]))
    first = c.step(robot.home_q, DOWN, DT)
    assert_safe(first)
    good_step, resets = c._step, []

    def broken(q, v_des, dt, roll_rate, t0):
        out = good_step(q, v_des, dt, roll_rate, t0)
        if fault == "raises":
            raise RuntimeError("solver crashed")
        return dataclasses.replace(out, qdot=np.full_like(out.qdot, np.nan))

    c._step = broken
    good_reset = c.reset
    c.reset = lambda q, qdot=None: resets.append(qdot) or good_reset(q, qdot)
    out = c.step(robot.home_q, DOWN, DT)
    assert_safe(out, [ControlStatus.HOLD], prev=first.qdot)
    assert ("internal error" if fault == "raises" else "non-finite") in out.diagnostics.message
    assert len(resets) == 1 and np.array_equal(resets[0], out.qdot)
    assert np.array_equal(c.qdot_prev, out.qdot)  # the rate limit goes on from the stop
    c._step = good_step
    assert_safe(c.step(robot.home_q, DOWN, DT), [ControlStatus.OK, ControlStatus.CONSTRAINED])


# --- fixture files at start-up, fixtures replaced while moving -------------------------
def test_a_missing_or_corrupt_fixture_file_fails_at_start_up_with_nothing_loaded(tmp_path):
    good = tmp_path / "fixtures.json"
    FixtureSet([below_tip(), box("side", [0.5, 0.1, 0.0], [0.6, 0.2, 0.1])]).save(good)
    doc = json.loads(good.read_text())
    doc["fixtures"][1]["hull_vertices"][0][0] = "oops"  # the second fixture is corrupt
    corrupt = tmp_path / "corrupt.json"
    corrupt.write_text(json.dumps(doc))
    truncated = tmp_path / "truncated.json"
    truncated.write_text(good.read_text()[:300])
    live = FixtureSet([below_tip()])
    for path in (tmp_path / "missing.json", corrupt, truncated):
        with pytest.raises(FixtureFileError) as info:
            for f in FixtureSet.load(path):  # a reload: all fixtures or none
                live.replace(f)
        assert str(path) in str(info.value)
        assert live.version == 0 and live.names == ("below",)
    assert FixtureSet.load(good).names == ("below", "side")


@pytest.mark.parametrize("name", CONTROLLER_NAMES)
def test_a_fixture_replaced_mid_motion_is_used_from_the_next_cycle(robot, name) -> None:
    fixtures = FixtureSet([below_tip(0.10)])
    c = controller(name, robot, fixtures)
    q = robot.home_q.copy()
    for k in range(60):
        if k == 30:  # the surgeon re-marks: the fixture now lies 1 cm below the tip
            robot.update(q)
            top = robot.tip_position()[2] - 0.01
            fixtures.replace(box("below", [0.40, -0.05, 0.0], [0.50, 0.05, top]))
        out = c.step(q, DOWN, DT)
        assert_safe(out, [ControlStatus.OK, ControlStatus.CONSTRAINED])
        if k == 29:
            assert out.diagnostics.min_distance_m > 0.05
        if k == 30:  # the new geometry, not the old one (placo: its collision model too)
            assert out.diagnostics.min_distance_m < 0.0101
        q = q + out.qdot * DT


# --- a step over its time budget ---------------------------------------------------------
@pytest.mark.parametrize("name", CONTROLLER_NAMES)
def test_overruns_are_reported_and_persistent_ones_hold(robot, name) -> None:
    c = controller(name, robot, FixtureSet([below_tip()]), budget_s=1e-9)
    outs = [c.step(robot.home_q, DOWN, DT) for _ in range(4)]
    assert all(o.diagnostics.overrun for o in outs) and c.overruns == 4
    for out in outs[:2]:  # late but valid: used
        assert_safe(out, [ControlStatus.OK, ControlStatus.CONSTRAINED])
    for prev, out in itertools.pairwise(outs[1:]):  # three in a row: stop
        assert_safe(out, [ControlStatus.HOLD], prev=prev.qdot)
        assert "budget" in out.diagnostics.message
    c.set_budget(10.0)
    out = c.step(robot.home_q, DOWN, DT)
    assert_safe(out, [ControlStatus.OK, ControlStatus.CONSTRAINED])
    assert not out.diagnostics.overrun
    for bad in (0.0, -1.0, float("inf"), "1ms"):
        with pytest.raises(InvalidInputError, match="budget_s"):
            c.set_budget(bad)


# --- determinism ------------------------------------------------------------------------
SHORT = """
name = "determinism"
seed = 4
duration_s = 0.4
[controller]
threshold_m = 0.02
[[organs]]
name = "box"
shape = "box"
half_extents_m = [0.03, 0.03, 0.02]
center_m = [0.45, 0.0, 0.07]
[[fixtures]]
name = "vf_box"
organ = "box"
n_points = 16
[operator]
max_speed_m_s = 0.2
noise_force_n = 0.3
tremor_amplitude_m = 0.0005
[[operator.goals]]
position_m = [0.46, 0.01, 0.07]
t_s = 0.25
[sim]
marking_phase = false
body_wall = false
"""


@pytest.mark.parametrize("name", CONTROLLER_NAMES)
def test_same_scenario_and_seed_give_bit_identical_logs(name) -> None:
    scenario = loads_scenario(SHORT)
    a, b = (run_episode(scenario, name, seed=7) for _ in range(2))
    for f in dataclasses.fields(EpisodeLog):
        if f.name not in TIMING:
            assert np.array_equal(getattr(a.log, f.name), getattr(b.log, f.name)), f.name
    assert a.messages == b.messages


def _log_digest(name: str) -> str:
    """SHA-256 of an episode's log (timing columns excepted)."""
    import hashlib

    log = run_episode(loads_scenario(SHORT), name, seed=7).log
    h = hashlib.sha256()
    for f in dataclasses.fields(EpisodeLog):
        if f.name not in TIMING:
            h.update(np.ascontiguousarray(getattr(log, f.name)).tobytes())
    return h.hexdigest()


@pytest.mark.parametrize("name", ["qp", "qp-haptic"])
def test_a_qp_episode_is_bit_identical_across_processes(name) -> None:
    import multiprocessing

    with multiprocessing.get_context("spawn").Pool(1) as pool:
        other = pool.apply(_log_digest, (name,))
    assert other == _log_digest(name)


@pytest.mark.parametrize("name", CONTROLLER_NAMES)
def test_a_fixture_around_the_trocar_is_refused_and_reported_when_added_live(robot, name):
    trocar = robot.description.trocar_in_base
    wall = box("wall", trocar - 0.02, trocar + 0.02)
    with pytest.raises(InvalidInputError, match="'wall' contains the trocar"):
        make_controller(name, robot, FixtureSet([wall]), trocar)
    if name != "qp":
        return
    fixtures = FixtureSet()
    qp = make_controller(name, robot, fixtures, trocar)
    fixtures.add(wall)  # live: the loop may not raise, so it reports
    out = qp.step(robot.home_q, np.zeros(3), 1e-3)
    assert out.status is ControlStatus.RECOVERING
    assert "'wall'" in out.diagnostics.message and "contains the trocar" in out.diagnostics.message


def test_another_user_of_the_robot_model_changes_no_command(robot) -> None:
    """The speed governor read the robot's tip Jacobian itself, so a ``robot.update``
    between two cycles (a display, a second controller on the same model) changed the
    next command: with this operator (3 m/s back and forth, where the governor acts),
    in 492 of 600 cycles from cycle 108 on, by up to 0.36 rad/s.
    """
    side = np.array([0.3, 1.0, 0.0])

    def commands(between: bool) -> np.ndarray:
        c = controller("qp", robot, FixtureSet([below_tip()]))
        q, out = robot.home_q.copy(), []
        for k in range(600):
            out.append(c.step(q, 3.0 * side * np.sign(np.sin(k * 0.01)) + DOWN, DT).qdot)
            q = q + out[-1] * DT
            if between:
                robot.update(robot.home_q)
        return np.array(out)

    assert np.array_equal(commands(False), commands(True))


def test_a_stop_releases_the_master_spring(robot) -> None:
    """The proxy spring kept its offset through a stop (force 0 meanwhile) and pushed
    2.25 N again on the first cycle after it, however long the stop."""
    c = controller("qp-haptic", robot, FixtureSet([below_tip(0.003)]))
    q = robot.home_q.copy()
    for _ in range(400):  # press down into the box: the master feels it
        out = c.step(q, 3 * DOWN, DT)
        q = q + out.qdot * DT
    assert np.linalg.norm(out.force) > 0.2
    for _ in range(30):  # a stop (bad input), then the hand at rest
        stop = c.step(q, np.full(3, np.nan), DT)
        assert stop.status is ControlStatus.INVALID_INPUT and not stop.force.any()
        q = q + stop.qdot * DT
    after = c.step(q, np.zeros(3), DT)
    assert np.linalg.norm(after.force) < 0.01  # one cycle of spring from zero


def test_build_refuses_what_step_refuses(robot) -> None:
    c = controller("qp", robot, FixtureSet([]))
    for dt, roll in [(np.inf, 0.0), (DT, np.nan), (DT, np.inf)]:
        with pytest.raises(InvalidInputError, match="finite"):
            c.build(robot.home_q, np.zeros(3), dt, roll)
        assert c.step(robot.home_q, np.zeros(3), dt, roll).status is ControlStatus.INVALID_INPUT
