"""The marking phase run in the simulation loop.

The fixtures' marks come from :func:`~vfix.sim.fixture_build.build_fixture`. In the loop
the servos drive the arm through their configurations, one key position after another
with a lift-off toward the trocar in between (a surgeon does not drag the instrument
across the organ), and the fixture joins the live set when its last mark is taken. No
controller runs while marking; the judge's contacts here (the blunt instrument touches
the organ on purpose) are reported apart from the task's.
"""

from __future__ import annotations

import hashlib
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import mujoco
import numpy as np

from vfix._log import logger
from vfix.errors import MarkingError
from vfix.fixtures.arm_contact import TIP_CONTACT_M, arm_contact
from vfix.robot import RobotModel, solve_tip_ik
from vfix.sim.input_cache import InputCache, robot_inputs
from vfix.sim.judge import CapsuleOdometer, PairJudge
from vfix.sim.results import MarkingSummary
from vfix.sim.scene import Scene, SceneState

if TYPE_CHECKING:
    from vfix.scenarios.schema import FixtureDef, Scenario

#: Consecutive marks farther apart than this [m] belong to different key positions.
SAME_KEY_POSITION_M = 0.01
#: Spacing of the IK samples along a straight tip transit [m].
PATH_STEP_M = 0.005


def _tip_line(
    robot: RobotModel, q_from: np.ndarray, p_to: np.ndarray, trocar: np.ndarray
) -> np.ndarray:
    """Configurations (M, nq) [rad] moving the tip along the straight line from its
    position at ``q_from`` to ``p_to`` [m], one IK solution (shaft through the trocar)
    every ``PATH_STEP_M``; joint interpolation between them keeps the RCM error tiny.
    """
    robot.update(q_from)
    p_from = robot.tip_position()
    n = max(1, int(np.ceil(np.linalg.norm(p_to - p_from) / PATH_STEP_M)))
    out, q = [q_from], q_from
    for u in np.arange(1, n + 1) / n:
        q = solve_tip_ik(robot, p_from + u * (p_to - p_from), trocar, q, tolerance_m=1e-8).q
        out.append(q)
    return np.array(out)


def _lift_point(robot: RobotModel, q: np.ndarray, trocar: np.ndarray, lift_m: float):
    """The tip at ``q`` pulled ``lift_m`` [m] back toward the trocar [m] (at most 70 % of
    the way: the tip stays inside the body).
    """
    robot.update(q)
    tip = robot.tip_position()
    return tip + min(lift_m, 0.7 * np.linalg.norm(trocar - tip)) * (trocar - tip) / np.linalg.norm(
        trocar - tip
    )


def _duration(robot: RobotModel, path: np.ndarray, speed_m_s: float) -> float:
    """Time [s] to move the tip along ``path`` at ``speed_m_s`` on average (>= 0.1 s)."""
    robot.update(path[0])
    a = robot.tip_position()
    robot.update(path[-1])
    return max(0.1, float(np.linalg.norm(robot.tip_position() - a)) / speed_m_s)


def marking_waypoints(
    scenario: Scenario,
    robot: RobotModel,
    qs: np.ndarray,
    q_from: np.ndarray,
    marked: tuple[str | None, str | None] = (None, None),
) -> list[tuple[np.ndarray, float]]:
    """Legs (configurations (M, nq) [rad], duration [s]) from ``q_from`` through every row
    of ``qs``: lift-off, straight transit and descent between marks of different key
    positions (lifted as far as it takes to keep the arm off every organ, see
    :func:`_lifted_legs`), a direct joint move between marks of one key position where
    that is clear too.

    Args:
        scenario: The scenario (organs, trocar, ``sim.marking_*`` speed, transit time and
            lift-off).
        robot: Kinematic model for the tip positions and the contact test (its state is
            changed).
        qs: (M, nq) mark configurations to visit, in order [rad].
        q_from: (nq,) configuration the legs start from [rad].
        marked: The organ whose mark ``q_from`` is at, and the organ ``qs`` marks (the
            instrument's tip may touch each on purpose); None: none.

    Raises:
        MarkingError: No lift-off keeps the arm off the organs.
    """
    sim = scenario.sim
    organs = {o.name: o.shape for o in scenario.organs}
    legs: list[tuple[np.ndarray, float]] = []
    q_prev, at = q_from, marked[0]
    for q in qs:
        robot.update(q_prev)
        p_prev = robot.tip_position()
        robot.update(q)
        direct = np.array([q_prev, q])
        near = np.linalg.norm(robot.tip_position() - p_prev) <= SAME_KEY_POSITION_M
        if near and _first_contact(robot, direct, organs, marked[1]) is None:
            legs.append((direct, sim.marking_transit_s))
        else:
            legs += [
                (leg, _duration(robot, leg, sim.marking_speed_m_s))
                for leg in _lifted_legs(scenario, robot, q_prev, q, organs, (at, marked[1]))
            ]
        q_prev, at = q, marked[1]
    return legs


#: Lift-offs tried between key positions, in multiples of ``sim.marking_lift_m``.
_LIFT_FACTORS = (1.0, 2.0, 3.0, 5.0, 8.0)


def _lifted_legs(scenario, robot, q_from, q_to, organs, marked) -> list[np.ndarray]:
    """Lift-off from ``q_from`` toward the trocar, straight tip transit, descent to
    ``q_to``: with the smallest lift-off of :data:`_LIFT_FACTORS` for which no arm
    capsule touches an organ (:func:`~vfix.fixtures.arm_contact.arm_contact`; the tip may
    touch ``marked[0]`` while lifting and ``marked[1]`` while descending).
    """
    trocar, contact, lift = scenario.trocar_in_base, None, 0.0
    for factor in _LIFT_FACTORS:
        lift = scenario.sim.marking_lift_m * factor
        up = _tip_line(robot, q_from, _lift_point(robot, q_from, trocar, lift), trocar)
        # The descent is planned upward from the mark so that it ends exactly at q_to.
        down = _tip_line(robot, q_to, _lift_point(robot, q_to, trocar, lift), trocar)[::-1]
        robot.update(down[0])
        over = _tip_line(robot, up[-1], robot.tip_position(), trocar)
        over[-1] = down[0]  # same tip position: at most a small null-space step
        for leg, exempt in ((up, marked[0]), (over, None), (down, marked[1])):
            contact = _first_contact(robot, leg, organs, exempt)
            if contact is not None:
                break
        else:
            return [up, over, down]
    raise MarkingError(
        f"scenario {scenario.name!r}: no collision-free path between two marks: {contact} "
        f"even with a {lift * 1e3:.0f} mm lift-off; move the key positions or the organs"
    )


def _first_contact(robot, path, organs, marked) -> str | None:
    """The first arm contact (:func:`~vfix.fixtures.arm_contact.arm_contact`) along ``path``
    (M, nq) [rad], or None.
    """
    for q in path:
        robot.update(q)
        contact = arm_contact(robot, organs, marked)
        if contact is not None:
            return contact
    return None


#: The marking plans :func:`marking_plan` keeps per process.
MARKING_PLANS = InputCache(keep=64)


def marking_plan(
    scenario: Scenario, robot: RobotModel, marks: dict[str, np.ndarray]
) -> tuple[tuple[FixtureDef, tuple[tuple[np.ndarray, float], ...]], ...]:
    """Every marked initial fixture with its legs (:func:`marking_waypoints`), in
    visiting order: from home through its marks, after the last fixture back home.

    Kept per process by its inputs (:mod:`vfix.sim.input_cache`): the legs depend on the
    marks, the organs, the trocar, the home pose, ``scenario.sim`` and the robot only.

    Raises:
        MarkingError: No lift-off keeps the arm off the organs.
    """
    marked = tuple(f for f in scenario.initial_fixtures if marks.get(f.name) is not None)
    inputs = (tuple((f, marks[f.name]) for f in marked),
              tuple((o.name, o.shape) for o in scenario.organs), scenario.trocar_in_base,
              scenario.home_q, scenario.sim, robot_inputs(robot))  # fmt: skip
    plan, _ = MARKING_PLANS.get_or_build(inputs, lambda: _plan(scenario, robot, marked, marks))
    return plan


def _plan(scenario, robot, marked, marks):
    plan, q_from, previous = [], scenario.home_q, None
    for k, fdef in enumerate(marked):
        qs = marks[fdef.name]
        legs = marking_waypoints(scenario, robot, qs, q_from, (previous, fdef.organ))
        if k == len(marked) - 1:  # back home (through a lift-off) for the task
            home = scenario.home_q[None]
            legs += marking_waypoints(scenario, robot, home, qs[-1], (fdef.organ, None))
        for path, _ in legs:
            path.setflags(write=False)  # shared by every later hit
        plan.append((fdef, tuple(legs)))
        q_from, previous = qs[-1], fdef.organ
    return tuple(plan)


#: The marking phases :func:`run_marking_phase` keeps per process.
MARKING_OUTCOMES = InputCache(keep=8)


@dataclass(frozen=True)
class _Outcome:
    """A marking phase's effect: the scene after it, the fixtures it added (in order) and
    its summary.
    """

    scene: SceneState
    added: tuple[str, ...]
    summary: MarkingSummary


def run_marking_phase(
    scenario: Scenario,
    robot: RobotModel,
    scene: Scene,
    odometer: CapsuleOdometer,
    judge: PairJudge,
    marks: dict[str, np.ndarray],
    add_fixture: Callable[[str], None],
) -> MarkingSummary:
    """Visit the marks of every marked initial fixture, then return home.

    No controller runs while marking, so every episode of a scene and seed marks alike.
    The phase's outcome is kept per process (:mod:`vfix.sim.input_cache`) by everything
    it reads: the scenario, the scene's model (MuJoCo's bytes of it, as it is now) and
    state at the start, the marks, the judge's schedule and the robot. A later phase with
    the same inputs restores the scene's state after it
    (:meth:`~vfix.sim.scene.Scene.restore`, MuJoCo's data to the bit), adds the same
    fixtures in the same order and returns the same summary; its odometer and judge are
    reset, as the phase's start would, and its report is the summary's.

    Args:
        scenario: The scenario (``sim.marking_*`` timing, ``home_q``).
        robot: Kinematic model (for the lift-off IK; its state is changed).
        scene: The scene, at rest at ``home_q``.
        odometer: The scene's capsule odometer (reset here, updated every cycle).
        judge: The judge for protected organs (reset here, measured every cycle); its
            report and the unintended contacts go into the summary.
        marks: Fixture name -> mark configurations in visiting order.
        add_fixture: Called with a fixture's name when its last mark is taken.
    """
    s = scenario
    if not s.sim.marking_phase:
        return MarkingSummary(0.0, 0, None, 0.0, 0)
    m, d = scene.model, scene.data
    model = np.empty(mujoco.mj_sizeModel(m), dtype=np.uint8)  # as changed since compiled
    mujoco.mj_saveModel(m, None, model)
    start = np.empty(mujoco.mj_stateSize(m, mujoco.mjtState.mjSTATE_INTEGRATION))
    mujoco.mj_getState(m, d, start, mujoco.mjtState.mjSTATE_INTEGRATION)
    inputs = (s, scene.description, scene.config, hashlib.sha256(model).digest(), start,
              scene.servo_memory, tuple(marks.items()), judge.target_ids, judge.active,
              judge.band_m, judge.full_every, robot_inputs(robot))  # fmt: skip
    outcome, kept = MARKING_OUTCOMES.get_or_build(
        inputs, lambda: _marked(s, robot, scene, odometer, judge, marks, add_fixture)
    )
    if kept:
        for name in outcome.added:
            add_fixture(name)
        scene.restore(outcome.scene)
        odometer.reset()
        judge.reset()
    unintended = outcome.summary.unintended_contacts
    if unintended:
        logger.warning("marking phase of %s: %s", s.name, "; ".join(unintended))
    return outcome.summary


def _marked(s, robot, scene, odometer, judge, marks, add_fixture) -> _Outcome:
    """Run the marking phase (:func:`run_marking_phase`) in the loop; its outcome."""
    odometer.reset()
    judge.reset()
    dt, cycles, rcm = s.dt_s, 0, 0.0
    shaft, previous, unintended = robot.capsule_names[robot.shaft_index], None, []
    plan = marking_plan(s, robot, marks)
    for fdef, legs in plan:
        name = fdef.name
        for path, duration in legs:
            n, last = max(1, round(duration / dt)), len(path) - 1
            for i in range(1, n + 1):
                tau = i / n
                u = last * tau**3 * (10 - 15 * tau + 6 * tau * tau)  # minimum jerk on the path
                j = min(int(u), last - 1)
                scene.begin_cycle()
                odometer.update()
                judge.measure(cycles * dt)
                rcm = max(rcm, scene.rcm_error())
                scene.servo_to(path[j] + (u - j) * (path[j + 1] - path[j]))
                cycles += 1
        add_fixture(name)
        # The tip touches the organs it marks, no deeper than the instrument's end.
        touched = judge.contacts_since({(shaft, o): TIP_CONTACT_M for o in (fdef.organ, previous)})
        unintended += [f"{c} while marking {name}" for c in touched]
        previous = fdef.organ
    scene.begin_cycle()
    n_marks = sum(len(marks[fdef.name]) for fdef, _ in plan)
    summary = MarkingSummary(cycles * dt, cycles, judge.report(), rcm, n_marks, tuple(unintended))
    return _Outcome(scene.state(), tuple(fdef.name for fdef, _ in plan), summary)
