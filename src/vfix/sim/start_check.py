"""The checks that stop an episode before its task when the task could not be valid.

A run from an invalid start (the arm inside an organ or a fixture, a joint past its
limit, the shaft off the trocar) could only report it, cycle after cycle, so
:class:`~vfix.sim.episode.EpisodeRunner` refuses it with a typed error first. The start
is checked in the state the first task cycle measures: the organs where their motion
puts them at t = 0 (not at rest, where marking saw them), and the fixtures present then,
the scheduled ones due at t = 0 included.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import mujoco
import numpy as np

from vfix.control.qp_filter import BREACH_TOLERANCE_M
from vfix.errors import InvalidStartError, ScenarioError
from vfix.sim.episode_scene import fixture_pieces

if TYPE_CHECKING:
    from vfix.fixtures import Fixture
    from vfix.fixtures.fixture_group import FixtureGroup
    from vfix.robot import RobotModel
    from vfix.scenarios.schema import Scenario
    from vfix.sim.episode import EpisodeRunner

#: The task starts only with the shaft this close (laterally) to the trocar [m].
START_RCM_TOLERANCE_M = 1e-3


def refuse_fixtures_around_the_trocar(
    scenario: Scenario, fixtures: dict[str, Fixture | FixtureGroup]
) -> None:
    """A fixture holding the trocar, present from the start or added later, leaves the
    instrument no way out: the run could only report it inside, cycle after cycle.

    Args:
        scenario: The episode's scenario.
        fixtures: Every built fixture of the scene, by name.

    Raises:
        ScenarioError: Naming the fixture.
    """
    trocar = scenario.trocar_in_base[None]
    for name, fixture in fixtures.items():
        if any(piece.contains(trocar)[0] for piece in fixture_pieces(fixture)):
            raise ScenarioError(
                f"scenario {scenario.name!r}: fixture {name!r} contains the trocar "
                f"{scenario.trocar_in_base.tolist()} m: the instrument could never "
                "leave it; move its organ or points away from the trocar, or lower its "
                "inflation or margin"
            )


def check_start(runner: EpisodeRunner) -> None:
    """Raise InvalidStartError unless the task can start from the runner's state: every
    joint within its limits, every arm capsule outside every protected organ and every
    fixture present at the first cycle (MuJoCo's distances), every capsule the
    controller constrains outside its safety distance of those fixtures (for a controller
    that has one), the shaft within :data:`START_RCM_TOLERANCE_M` [m] of the trocar.

    The first cycle moves the organs (and their fixtures) to t = 0 and adds the
    scheduled fixtures due at t_s <= 0 before it measures, so the check does too. Then
    it puts the organs' mocap poses and the fixture judge's watch list back as they
    were: the first cycle redoes both, and the run stays bit for bit what it was without
    the check (the judges' odometers start from the kinematics before it).

    Raises:
        InvalidStartError: Saying what is wrong and what to change.
    """
    s, scene, fixture_judge = runner.scenario, runner.scene, runner.fixture_judge
    # Before any MuJoCo call here: a non-finite or huge qpos makes mj_step1 print a
    # warning (and write MUJOCO_LOG.TXT) and reset the state to zeros, which the joint
    # check then blamed on another joint.
    check_home_q(s, runner.robot)
    due = {f.name for f in s.scheduled_fixtures if f.t_s <= 0.0}
    index = {name: i for i, name in enumerate(fixture_judge.target_names)}
    due_pieces = [index[p.name] for n in due for p in fixture_pieces(runner.fixtures[n])]
    data = scene.data
    rest = data.mocap_pos.copy(), data.mocap_quat.copy()
    try:
        for i in due_pieces:
            fixture_judge.set_active(i)
        if scene.has_moving_organs:
            scene.move_organs(0.0)  # mocap poses only: no tracking noise drawn
        scene.begin_cycle()
        _check_joints(s.name, scene.data.qpos, runner.robot, "at the task's start joint {j} is")
        runner.odometer.reset()
        _check_overlaps(runner, due)
        _check_safety_distance(runner, due)
    finally:
        for i in due_pieces:
            fixture_judge.set_active(i, False)
        data.mocap_pos[:], data.mocap_quat[:] = rest
    rcm = scene.rcm_error()
    if rcm > START_RCM_TOLERANCE_M:
        raise InvalidStartError(
            f"scenario {s.name!r}: at the task's start the shaft is {rcm * 1e3:.1f} mm off "
            f"the trocar (at most {START_RCM_TOLERANCE_M * 1e3:.0f} mm); check home_q and "
            "the trocar position"
        )


def check_home_q(scenario: Scenario, robot: RobotModel) -> None:
    """Refuse a ``home_q`` with a joint outside its limits [rad], or not finite, before
    it reaches MuJoCo.

    Raises:
        InvalidStartError: Naming the first such joint and its given value.
    """
    q = np.asarray(scenario.home_q, dtype=float)
    _check_joints(scenario.name, q, robot, "in home_q joint {j} is", "; put it within its limits")


def _check_joints(name: str, q: np.ndarray, robot: RobotModel, what: str, fix: str = "") -> None:
    """Refuse a joint of ``q`` outside its limits [rad] (NaN included): ``what`` with the
    joint's number for ``{j}``, its value and limits, then ``fix``.
    """
    bad = np.flatnonzero(~((q >= robot.q_lower) & (q <= robot.q_upper)))
    if bad.size:
        j = int(bad[0])
        value = f"{q[j]:.4f}" if abs(q[j]) < 1e6 else f"{q[j]:.6g}"
        raise InvalidStartError(
            f"scenario {name!r}: {what.format(j=j + 1)} at {value} rad, outside "
            f"[{robot.q_lower[j]:.4f}, {robot.q_upper[j]:.4f}] rad{fix}"
        )


def _check_overlaps(runner: EpisodeRunner, due: set[str]) -> None:
    """Refuse an arm capsule touching a watched organ or fixture; ``due``: the scheduled
    fixtures the first cycle adds (their pieces are watched).
    """
    s = runner.scenario
    moving = {o.name for o in s.organs if o.motion is not None}
    owner = {p.name: n for n, f in runner.fixtures.items() for p in fixture_pieces(f)}
    for judge, what in ((runner.organ_judge, "protected organ"), (runner.fixture_judge, "fixture")):
        if not judge.active.any():  # nothing watched (no protected organ, no fixture)
            continue
        judge.reset()
        depth = -judge.measure(0.0)
        report = judge.report()
        judge.reset()
        if not (depth >= 0.0 and report.min_pair is not None):
            continue
        capsule, target = report.min_pair
        name = owner.get(target, target)
        moves = target in moving or name in runner.attached
        where = " where its organ's motion puts it at t = 0" if name in runner.attached else ""
        where = " where its motion puts it at t = 0 (not at rest)" if target in moving else where
        scheduled = " (scheduled at t_s = 0: present from the first cycle)" if name in due else ""
        fixes = "move home_q, the trocar or the organ apart"
        if moves:
            fixes += ", or start the organ's motion clear of the arm (phase_rad, or the "
            fixes += "trajectory's first sample)"
        if name in due:
            fixes += ", or schedule the fixture later"
        raise InvalidStartError(
            f"scenario {s.name!r}: at the task's start {capsule} is {depth * 1e3:.1f} mm "
            f"inside {what} {target!r}{where}{scheduled}; {fixes} (after marking, the arm "
            "returns to home_q)"
        )


def _check_safety_distance(runner: EpisodeRunner, due: set[str]) -> None:
    """Refuse a capsule the runner's controller constrains starting closer to a watched
    fixture than the controller's ``safety_distance_m`` (by more than the
    ``BREACH_TOLERANCE_M`` its first cycle allows): its constraints may then never let
    it move, as between two fixtures each inside that distance, which held the arm still
    for the whole run while its message said it was moving out.
    """
    params = runner.controller.params if runner.controller is not None else None
    d_s = getattr(params, "safety_distance_m", None)  # APF has none
    if d_s is None:
        return
    scene, judge = runner.scene, runner.fixture_judge
    constrained = getattr(params, "capsules", None)  # None: every capsule
    capsules = [
        (name, int(g))
        for name, g in zip(scene.capsule_names, scene.capsule_geom_ids, strict=True)
        if constrained is None or name in constrained
    ]
    below, fromto = d_s - BREACH_TOLERANCE_M, np.zeros(6)
    nearest = (below, "", "")
    for k in np.flatnonzero(judge.active):
        for capsule, g in capsules:
            d = mujoco.mj_geomDistance(scene.model, scene.data, g, judge.target_ids[k], d_s, fromto)
            if d < nearest[0]:
                nearest = (d, capsule, judge.target_names[k])
    distance, capsule, target = nearest
    if not capsule:
        return
    owner = {p.name: n for n, f in runner.fixtures.items() for p in fixture_pieces(f)}
    name = owner.get(target, target)
    piece = f"fixture {name!r}" if name == target else f"piece {target!r} of fixture {name!r}"
    where = " (where its organ's motion puts it at t = 0)" if name in runner.attached else ""
    scheduled = " (scheduled at t_s = 0)" if name in due else ""
    c = runner.controller_name
    raise InvalidStartError(
        f"scenario {runner.scenario.name!r}: at the task's start {capsule} is "
        f"{distance * 1e3:.2f} mm from {piece}{where}{scheduled}, inside the {c!r} "
        f"controller's safety distance of {d_s * 1e3:.2f} mm (safety_distance_m): its "
        "constraints may never let the arm move (between two such fixtures it holds still "
        f"all run); start it at least {d_s * 1e3:.2f} mm clear (move home_q, the trocar or "
        "the organ, or lower the fixture's inflation or margin_m), or lower "
        f"safety_distance_m under [controller.{c}] (after marking, the arm returns to home_q)"
    )
