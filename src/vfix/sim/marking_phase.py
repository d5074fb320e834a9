"""Fixtures from their definitions, and the marking phase run in the simulation loop.

A marked fixture comes from :func:`~vfix.fixtures.marking.simulate_marking`: the surgeon
touches points around key positions of the organ and the robot records the forward
kinematics. In the loop the servos then drive the arm through those configurations, one
key position after another with a lift-off toward the trocar in between (a surgeon does
not drag the instrument across the organ), and the fixture joins the live set when its last
mark is taken. No controller runs while marking; the judge's contacts here (the blunt
instrument touches the organ on purpose) are reported apart from the task's.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from vfix._log import logger
from vfix.errors import DegenerateHullError, MarkingError, ScenarioError
from vfix.fixtures import CoverageReport, Fixture, coverage
from vfix.fixtures.fixture_group import FixtureGroup, split_marks
from vfix.fixtures.marking import TIP_CONTACT_M, arm_contact, simulate_marking
from vfix.fixtures.protection import protection_report
from vfix.robot import RobotModel, solve_tip_ik
from vfix.sim.judge import CapsuleOdometer, PairJudge
from vfix.sim.results import MarkingSummary
from vfix.sim.scene import Scene

if TYPE_CHECKING:
    from vfix.scenarios.schema import FixtureDef, Scenario

#: Consecutive marks farther apart than this [m] belong to different key positions.
SAME_KEY_POSITION_M = 0.01
#: Spacing of the IK samples along a straight tip transit [m].
PATH_STEP_M = 0.005


def fixture_seed(seed: int, index: int) -> int:
    """An independent seed for the ``index``-th fixture of an episode seeded ``seed``."""
    return int(np.random.SeedSequence([seed, index]).generate_state(1)[0])


@dataclass(frozen=True)
class BuiltFixture:
    """A fixture of a scenario, built.

    Attributes:
        fixture: The fixture, or the group of convex pieces (source ``"mesh"``, or marks
            split by ``split_radius_m``).
        mark_qs: (N, nq) the mark configurations in visiting order (key position after
            key position) [rad], or None when it was not marked.
        skipped: What marking skipped (:meth:`MarkedPoints.skipped_summary`), or "".
    """

    fixture: Fixture | FixtureGroup
    mark_qs: np.ndarray | None
    skipped: str = ""


def build_fixture(
    scenario: Scenario, robot: RobotModel, fdef: FixtureDef, seed: int
) -> BuiltFixture:
    """The fixture of ``fdef``, with its marks and what marking skipped when marked.

    Raises:
        ScenarioError: The points do not span a hull.
        MarkingError: A marked fixture kept too few marks for a hull, or covers less than
            ``fdef.min_coverage`` of its organ.
    """
    qs, marked = None, None
    if fdef.source == "mesh":
        mesh = scenario.organ(fdef.organ).shape
        cache = () if mesh.source_file is None else (Path(mesh.source_file).parent / "cache",)
        group = FixtureGroup.from_mesh(
            mesh, name=fdef.name, inflation=fdef.inflation, margin=fdef.margin_m,
            max_pieces=fdef.max_pieces, threshold=fdef.threshold,
            seed=fdef.decomposition_seed, cache_dirs=cache,
        )  # fmt: skip
        return BuiltFixture(group, None)
    if fdef.source == "points":
        points = fdef.points_m
    else:
        shape = scenario.organ(fdef.organ).shape
        if fdef.source == "surface":
            points = shape.sample_surface(fdef.n_points, np.random.default_rng(seed))
        else:
            marked = simulate_marking(
                robot,
                shape,
                scenario.trocar_in_base,
                n_points=fdef.n_points,
                key_positions=fdef.key_positions_m,
                n_key_positions=fdef.n_key_positions,
                cluster_radius_m=fdef.cluster_radius_m,
                noise_m=fdef.noise_m,
                q_start=scenario.home_q,
                seed=seed,
                obstacles={o.name: o.shape for o in scenario.organs},
            )
            points = marked.points
            offsets = marked.targets[:, None] - marked.key_positions[None]
            owner = np.argmin(np.linalg.norm(offsets, axis=2), axis=1)
            qs = marked.qs[np.argsort(owner, kind="stable")]
    try:
        if fdef.split_radius_m is not None:
            fixture = FixtureGroup.from_marks(
                split_marks(points, max_radius_m=fdef.split_radius_m),
                name=fdef.name, merge_radius=fdef.merge_radius_m,
                inflation=fdef.inflation, margin=fdef.margin_m,
            )  # fmt: skip
        else:
            fixture = Fixture.from_points(
                points,
                merge_radius=fdef.merge_radius_m,
                inflation=fdef.inflation,
                margin=fdef.margin_m,
                name=fdef.name,
            )
    except DegenerateHullError as e:
        if marked is not None and marked.skipped:
            raise MarkingError(
                f"scenario {scenario.name!r}, organ {fdef.organ!r}: "
                f"{marked.skipped_summary()}; the rest span no hull ({e}). {_MARKING_HINT}"
            ) from e
        raise ScenarioError(f"scenario {scenario.name!r}: {e}") from e
    if marked is not None:
        _check_coverage(scenario, fdef, fixture, marked, seed)
    return BuiltFixture(fixture, qs, "" if marked is None else marked.skipped_summary())


_MARKING_HINT = (
    "Choose key positions the instrument can reach through the trocar (key_positions_m or "
    "n_key_positions), lower merge_radius_m, or use source = 'surface' for a structure "
    "the instrument cannot reach."
)


def _check_coverage(scenario, fdef, fixture, marked, seed: int) -> None:
    """Raise MarkingError when ``fixture`` covers less than ``fdef.min_coverage`` of its
    organ's surface (:func:`vfix.fixtures.coverage`).
    """
    if fdef.min_coverage <= 0.0:
        return
    organ = scenario.organ(fdef.organ).shape
    if isinstance(fixture, FixtureGroup):
        report = protection_report(fixture, organ, n_surface=1000, n_volume=100, seed=seed)
        report = CoverageReport(report.coverage, 1000, report.worst_outside_m)
    else:
        report = coverage(fixture, organ, n_samples=1000, seed=seed)
    if report.fraction_inside < fdef.min_coverage:
        skipped = marked.skipped_summary() or "every target was recorded"
        raise MarkingError(
            f"scenario {scenario.name!r}: fixture {fdef.name!r} covers "
            f"{report.fraction_inside:.1%} of organ {fdef.organ!r} (min_coverage "
            f"{fdef.min_coverage:.0%}; up to {report.worst_outside_m * 1e3:.1f} mm of it "
            f"outside); {skipped}. {_MARKING_HINT}"
        )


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
    capsule touches an organ (:func:`~vfix.fixtures.marking.arm_contact`; the tip may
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
    """The first arm contact (:func:`~vfix.fixtures.marking.arm_contact`) along ``path``
    (M, nq) [rad], or None.
    """
    for q in path:
        robot.update(q)
        contact = arm_contact(robot, organs, marked)
        if contact is not None:
            return contact
    return None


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
    odometer.reset()
    judge.reset()
    dt, cycles, rcm, q_from = s.dt_s, 0, 0.0, s.home_q
    marked = [f for f in s.initial_fixtures if marks.get(f.name) is not None]
    names = [f.name for f in marked]
    shaft, previous, unintended = robot.capsule_names[robot.shaft_index], None, []
    for k, fdef in enumerate(marked):
        name, qs = fdef.name, marks[fdef.name]
        plan = marking_waypoints(s, robot, qs, q_from, (previous, fdef.organ))
        if k == len(names) - 1:  # back home (through a lift-off) for the task
            plan += marking_waypoints(s, robot, s.home_q[None], qs[-1], (fdef.organ, None))
        for path, duration in plan:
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
        q_from, previous = qs[-1], fdef.organ
    scene.begin_cycle()
    if unintended:
        logger.warning("marking phase of %s: %s", s.name, "; ".join(unintended))
    n_marks = sum(len(marks[n]) for n in names)
    return MarkingSummary(cycles * dt, cycles, judge.report(), rcm, n_marks, tuple(unintended))
