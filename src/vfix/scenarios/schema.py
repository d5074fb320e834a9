"""The scenario: a validated, immutable description of one simulated experiment.

:func:`vfix.scenarios.load_scenario` builds it from a TOML file (documented in
``scenarios/README.md``); the dataclasses can also be built in code. Lengths in metres,
times in seconds, all positions in the robot base frame.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from vfix._numbers import check_numbers
from vfix.errors import ScenarioError
from vfix.geometry.shapes import Box, Shape
from vfix.robot import RobotDescription
from vfix.scenarios.bounds import (
    MAX_ARMATURE_KGM2,
    MAX_CYCLES,
    MAX_DISTANCE_BAND_M,
    MAX_DT_S,
    MAX_GOAL_TOLERANCE_M,
    MAX_MARKING_TRANSIT_S,
    MAX_OFFSET_M,
    MAX_SERVO_KP,
    MAX_SERVO_KV,
    MIN_DT_S,
    MIN_MARKING_SPEED_M_S,
    check_range,
    control_character,
    range_text,
    within,
)
from vfix.scenarios.motion_speed import check_organ_motion
from vfix.scenarios.operator_spec import Goal, OperatorParams, hand_step_margin
from vfix.scenarios.organ_motion import OrganMotionDef

FIXTURE_SOURCES = ("marking", "surface", "points", "mesh")
#: The :class:`FixtureDef` fields each source uses (besides name, source, organ and t_s);
#: the loader refuses another one set to other than its default (it would be ignored),
#: the writer writes these only.
FIXTURE_SOURCE_KEYS: dict[str, tuple[str, ...]] = {
    "marking": ("merge_radius_m", "inflation", "margin_m", "split_radius_m", "n_points",
                "n_key_positions", "key_positions_m", "cluster_radius_m", "noise_m",
                "min_coverage"),
    "surface": ("merge_radius_m", "inflation", "margin_m", "split_radius_m", "n_points"),
    "points": ("merge_radius_m", "inflation", "margin_m", "split_radius_m", "points_m"),
    "mesh": ("inflation", "margin_m", "threshold", "max_pieces", "decomposition_seed"),
}  # fmt: skip
ACTUATIONS = ("servo", "kinematic")


@dataclass(frozen=True)
class OrganDef:
    """An organ: a shape with its rest pose; the judge watches it when ``protected``;
    ``motion`` (:mod:`vfix.scenarios.organ_motion`) moves it during the task.
    """

    name: str
    shape: Shape
    protected: bool = True
    rgba: tuple[float, float, float, float] | None = None
    motion: OrganMotionDef | None = None
    #: A mesh organ (:class:`~vfix.geometry.TriangleMesh`) is given to MuJoCo as the union
    #: of a fine convex decomposition of its own (CoACD at this threshold, at most this
    #: many pieces; :mod:`vfix.sim.scene_spec` says why); other shapes ignore them.
    judge_threshold: float = 0.02
    judge_max_pieces: int = 64


@dataclass(frozen=True)
class FixtureDef:
    """How a fixture's points are obtained, and the hull parameters.

    Attributes:
        name: Fixture name.
        source: ``"marking"`` (simulated marking of ``organ`` with the instrument),
            ``"surface"`` (``n_points`` points sampled on ``organ``'s surface, for regions the
            instrument cannot reach, e.g. near the arm's links) or ``"points"`` (``points_m``).
        organ: Organ name (marking and surface sources; optional for points: the organ
            the fixture moves with and whose coverage is reported).
        merge_radius_m: Marked points closer than this become one key point [m].
        inflation: Hull scale factor (paper: 1.1-1.2); ``margin_m`` clearance outside it [m].
        n_points: Number of marks (marking) or samples (surface).
        n_key_positions: Key positions the marks cluster around (marking).
        key_positions_m: (K,3) explicit key positions [m] or None (marking).
        cluster_radius_m: Scatter of the marks about a key position [m] (marking).
        noise_m: Standard deviation of the marking error [m] (marking).
        min_coverage: Least fraction of the organ's surface a marked fixture must cover
            (:func:`vfix.fixtures.coverage`), else the scenario stops before the task.
        points_m: (N,3) explicit points [m] (points source).
        t_s: Task time at which it is added [s]; None: before the task starts.
        threshold, max_pieces, decomposition_seed: CoACD's concavity threshold, most
            pieces and seed (``"mesh"``: the convex decomposition of ``organ``'s mesh, a
            :class:`~vfix.fixtures.FixtureGroup`).
        split_radius_m: Marking and surface sources: split the points into groups no
            wider than this [m] (:func:`vfix.fixtures.split_marks`), one convex piece
            each (a group); None: one hull.
    """

    name: str
    source: str
    organ: str | None = None
    merge_radius_m: float = 0.008
    inflation: float = 1.15
    margin_m: float = 0.0
    n_points: int = 60
    n_key_positions: int = 8
    key_positions_m: np.ndarray | None = None
    cluster_radius_m: float = 0.002
    noise_m: float = 0.0005
    min_coverage: float = 0.9
    points_m: np.ndarray | None = None
    t_s: float | None = None
    threshold: float = 0.05
    max_pieces: int = 32
    decomposition_seed: int = 0
    split_radius_m: float | None = None

    def __post_init__(self) -> None:
        if self.source not in FIXTURE_SOURCES:
            raise ScenarioError(
                f"fixture {self.name!r}: source must be one of {FIXTURE_SOURCES}, "
                f"got {self.source!r}"
            )
        if self.source == "points" and self.points_m is None:
            raise ScenarioError(f"fixture {self.name!r}: source 'points' needs points_m")
        if self.source != "points" and not self.organ:
            raise ScenarioError(f"fixture {self.name!r}: source {self.source!r} needs an organ")


@dataclass(frozen=True)
class OperatorDef:
    """The simulated surgeon: hand parameters, goals and the goal tolerance [m]."""

    params: OperatorParams
    goals: tuple[Goal, ...]
    goal_tolerance_m: float = 0.005

    def __post_init__(self) -> None:
        times = [g.t_s for g in self.goals]
        if not self.goals or any(b < a for a, b in itertools.pairwise(times)):
            raise ScenarioError(f"operator goals must be >= 1 with non-decreasing t_s, got {times}")
        check_range(self.goal_tolerance_m, "operator.goal_tolerance_m", 0.0,
                    MAX_GOAL_TOLERANCE_M, lo_open=True, unit="m")  # fmt: skip


@dataclass(frozen=True)
class SimDef:
    """Simulation settings.

    Attributes:
        actuation: ``"servo"`` or ``"kinematic"`` (see :mod:`vfix.sim.scene`).
        kp_nm_per_rad, kv_nms_per_rad, armature_kgm2: Servo gains [N m/rad, N m s/rad]
            and rotor inertia [kg m^2], at most 1e6, 1e5 and 100 (``bounds``).
        body_wall: Draw the abdominal wall.
        marking_phase: Drive the arm through the marked configurations in the loop before
            the task (otherwise marked fixtures exist from the start).
        marking_transit_s: Time between two marks of one key position [s], in (0, 60];
            ``marking_speed_m_s`` mean tip speed between key positions (lift-off, transit,
            descent) [m/s], >= 0.001 (the marking phase's length grows with both).
        marking_lift_m: Retraction toward the trocar between key positions [m], <= 1.
        judge_band_m: Distance below which the judge measures a pair every cycle [m],
            in (0, 1].
        judge_full_every: The judge measures every pair at least this often [cycles].
    """

    actuation: str = "servo"
    kp_nm_per_rad: float = 10000.0
    kv_nms_per_rad: float = 300.0
    armature_kgm2: float = 0.1
    body_wall: bool = True
    marking_phase: bool = True
    marking_transit_s: float = 0.1
    marking_speed_m_s: float = 0.1
    marking_lift_m: float = 0.02
    judge_band_m: float = 0.02
    judge_full_every: int = 50

    def __post_init__(self) -> None:
        check_numbers(
            self,
            "sim",
            positive=("kp_nm_per_rad", "marking_transit_s", "marking_speed_m_s", "judge_band_m"),
            non_negative=("kv_nms_per_rad", "armature_kgm2", "marking_lift_m"),
            error=ScenarioError,
        )
        # The marking phase's length grows with these without bound (1e300: a hang).
        check_range(self.marking_transit_s, "sim.marking_transit_s", 0.0,
                    MAX_MARKING_TRANSIT_S, lo_open=True, unit="s")  # fmt: skip
        check_range(self.marking_speed_m_s, "sim.marking_speed_m_s", MIN_MARKING_SPEED_M_S,
                    math.inf, unit="m/s")  # fmt: skip
        for key, hi, unit in (("kp_nm_per_rad", MAX_SERVO_KP, "N m/rad"),
                              ("kv_nms_per_rad", MAX_SERVO_KV, "N m s/rad"),
                              ("armature_kgm2", MAX_ARMATURE_KGM2, "kg m^2"),
                              ("marking_lift_m", MAX_OFFSET_M, "m"),
                              ("judge_band_m", MAX_DISTANCE_BAND_M, "m")):  # fmt: skip
            positive = key in ("kp_nm_per_rad", "judge_band_m")
            check_range(getattr(self, key), f"sim.{key}", 0.0, hi, lo_open=positive, unit=unit)
        every = self.judge_full_every
        if isinstance(every, bool) or not isinstance(every, int) or every < 1:
            raise ScenarioError(f"sim.judge_full_every must be an int >= 1, got {every!r}")


@dataclass(frozen=True)
class Scenario:
    r"""One experiment.

    Attributes:
        name: Scenario name; ``description`` free text.
        seed: Seed of every random choice (marking, operator noise).
        duration_s: Task duration after marking [s]; ``dt_s`` the control period [s].
        robot: The arm; ``home_q`` its start [rad] with the shaft through ``trocar_in_base``.
        organs: The organs; ``fixtures`` fixture definitions (``t_s`` None: before the task,
            else added at that task time).
        operator: The simulated surgeon.
        threshold_m: The scene's :math:`d_{th}` [m] (paper: 0.10 box scene, 0.01 stomach).
        controller_overrides: Controller name -> keyword overrides for ``make_controller``.
        sim: Simulation settings.
        oscillation_hysteresis_m: Distance reversal counted as an oscillation [m].
        source_path: The file it was loaded from, or None.

    Raises:
        ScenarioError: Names or organ references that do not match, a name holding a
            control character, ``dt_s`` outside [1e-5, 0.01] s, ``duration_s`` outside
            [``dt_s``, 1e7 ``dt_s``] (no task cycle, or more than
            :data:`~vfix.scenarios.bounds.MAX_CYCLES`), ``threshold_m`` outside (0, 1] m,
            an organ moving faster than
            :func:`~vfix.scenarios.motion_speed.check_organ_motion` allows, a marked
            fixture with fewer marks than key positions, or a hand its integrator cannot
            step stably at ``dt_s``: :math:`k\,dt^2 + 2b\,dt \ge 4m`
            (:func:`~vfix.scenarios.operator_spec.hand_step_margin`).
    """

    name: str
    seed: int
    duration_s: float
    robot: RobotDescription
    home_q: np.ndarray
    trocar_in_base: np.ndarray
    organs: tuple[OrganDef, ...]
    fixtures: tuple[FixtureDef, ...]
    operator: OperatorDef
    threshold_m: float
    controller_overrides: dict[str, dict[str, Any]] = field(default_factory=dict)
    sim: SimDef = field(default_factory=SimDef)
    description: str = ""
    dt_s: float = 1e-3
    oscillation_hysteresis_m: float = 0.001
    source_path: Path | None = None

    def __post_init__(self) -> None:
        self._check_names()
        organ_names = [o.name for o in self.organs]
        names = organ_names + [f.name for f in self.fixtures]
        duplicates = sorted({n for n in names if names.count(n) > 1})
        if duplicates:
            raise ScenarioError(f"{self._where}: organ/fixture names must be unique: {duplicates}")
        for f in self.fixtures:
            if f.organ is not None and f.organ not in organ_names:
                raise ScenarioError(
                    f"{self._where}: fixture {f.name!r} refers to organ {f.organ!r}; "
                    f"organs are {organ_names}"
                )
            if f.source == "mesh" and type(self.organ(f.organ).shape).__name__ != "TriangleMesh":
                raise ScenarioError(
                    f"{self._where}: fixture {f.name!r} has source 'mesh' but organ "
                    f'{f.organ!r} is not a mesh organ (shape = "mesh", mesh_file = ...)'
                )
            if f.t_s is not None and not 0.0 <= f.t_s < self.duration_s:
                raise ScenarioError(
                    f"{self._where}: fixture {f.name!r} t_s = {f.t_s} must be within "
                    f"[0, duration_s = {self.duration_s}) [s]"
                )
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ScenarioError(f"{self._where}: seed must be an int >= 0, got {self.seed!r}")
        self._check_timing()
        if not within(self.threshold_m, 0.0, MAX_DISTANCE_BAND_M, lo_open=True):
            expected = range_text(0.0, MAX_DISTANCE_BAND_M, lo_open=True, unit="m")
            raise ScenarioError(
                f"{self._where}: threshold_m must be {expected}, got {self.threshold_m!r}"
            )
        for o in self.organs:
            if o.motion is not None:
                check_organ_motion(o.name, o.motion, o.shape, self.dt_s, self._where)
        margin = hand_step_margin(self.operator.params, self.dt_s)
        if not margin > 0:
            p = self.operator.params
            raise ScenarioError(
                f"{self._where}: operator: the hand's semi-implicit Euler step is unstable at "
                f"dt_s = {self.dt_s}: need operator.stiffness_n_per_m * dt_s^2 + 2 * "
                f"operator.damping_ns_per_m * dt_s < 4 * operator.mass_kg, got "
                f"{p.stiffness_n_per_m} * {self.dt_s}^2 + 2 * {p.damping_ns_per_m} * "
                f"{self.dt_s} = {4 * p.mass_kg - margin:g} >= 4 * {p.mass_kg} (stiffer, lighter "
                "or more damped hands need a smaller dt_s)"
            )
        self._check_marks()
        if self.sim.actuation not in ACTUATIONS:
            raise ScenarioError(f"{self._where}: sim.actuation must be one of {ACTUATIONS}")

    def _check_names(self) -> None:
        """Names are non-empty strings without control characters (:func:`control_character`)."""
        named = [("name", self.name)] + [(f"organ name {o.name!r}", o.name) for o in self.organs]
        for f in self.fixtures:
            named += [(f"fixture name {f.name!r}", f.name), (f"fixture {f.name!r} organ", f.organ)]
        for what, value in named:
            if value is None and what.endswith(" organ"):
                continue
            bad = control_character(value) if isinstance(value, str) else ""
            if bad is not None or not value.strip():  # "": outputs in the folder above
                raise ScenarioError(
                    f"{self._where}: {what} must be a non-empty string without control "
                    f"characters (U+0000-U+001F, U+007F), got {value!r}"
                )

    def _check_timing(self) -> None:
        """``dt_s`` in [MIN_DT_S, MAX_DT_S], at least one task cycle and at most
        :data:`~vfix.scenarios.bounds.MAX_CYCLES` (the log is allocated up front).
        """
        d, dt = self.duration_s, self.dt_s
        if not within(dt, MIN_DT_S, MAX_DT_S):
            expected = range_text(MIN_DT_S, MAX_DT_S, unit="s")
            raise ScenarioError(f"{self._where}: dt_s must be {expected}, got {dt!r}")
        if not within(d, dt, MAX_CYCLES * dt):
            raise ScenarioError(
                f"{self._where}: duration_s must be in [dt_s, {MAX_CYCLES:.0e} * dt_s] = "
                f"[{dt:g}, {MAX_CYCLES * dt:g}] [s] (at least one and at most {MAX_CYCLES:.0e} "
                f"task cycles of dt_s = {dt:g} s), got {d!r}"
            )

    def _check_marks(self) -> None:
        """A marked fixture needs a mark per key position (``simulate_marking`` refuses
        fewer): its ``key_positions_m``, a box's 8 corners, or ``n_key_positions``.
        """
        for f in self.fixtures:
            if f.source != "marking":
                continue
            if f.key_positions_m is not None:
                keys, what = len(f.key_positions_m), "key_positions_m"
            elif isinstance(self.organ(f.organ).shape, Box):
                keys, what = 8, "the box's corners"
            else:
                keys, what = f.n_key_positions, "n_key_positions"
            if not (isinstance(f.n_points, int) and f.n_points >= keys):
                raise ScenarioError(
                    f"{self._where}: fixture {f.name!r}: n_points = {f.n_points!r} must be >= "
                    f"its {keys} key positions ({what}): one mark at least on each"
                )

    @property
    def _where(self) -> str:
        return str(self.source_path or f"scenario {self.name!r}")

    @property
    def initial_fixtures(self) -> tuple[FixtureDef, ...]:
        """Fixtures present before the task starts."""
        return tuple(f for f in self.fixtures if f.t_s is None)

    @property
    def scheduled_fixtures(self) -> tuple[FixtureDef, ...]:
        """Fixtures added during the task, by time."""
        return tuple(sorted((f for f in self.fixtures if f.t_s is not None), key=lambda f: f.t_s))

    def organ(self, name: str) -> OrganDef:
        """The organ called ``name``."""
        for o in self.organs:
            if o.name == name:
                return o
        raise ScenarioError(f"{self._where}: no organ {name!r}")

    def overrides_for(self, controller_name: str) -> dict[str, Any]:
        """Keyword overrides for ``make_controller(controller_name, ...)`` (a copy)."""
        return dict(self.controller_overrides.get(controller_name, {}))
