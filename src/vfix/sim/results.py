"""The frozen results of an episode: time series, marking summary, everything together."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from vfix.control.controller import ControlStatus
from vfix.fixtures import Fixture
from vfix.sim.judge import JudgeReport
from vfix.sim.scene import Scene

if TYPE_CHECKING:
    from vfix.scenarios.schema import Scenario

#: Names of the codes in :attr:`EpisodeLog.status`.
STATUS_NAMES: tuple[str, ...] = tuple(s.value for s in ControlStatus)


@dataclass(frozen=True)
class EpisodeLog:
    """Per-cycle time series of the task phase (N cycles); frames: base, units SI.

    Attributes:
        t: (N,) task time [s]. q: (N, nq) measured joints [rad]. tip: (N,3) tip [m].
        tip_reference: (N,3) where the hand asks the tip to be [m].
        v_des: (N,3) commanded tip velocity [m/s]. force: (N,3) master force [N].
        qdot: (N, nq) the controller's joint-velocity command [rad/s].
        fixture_distance: (N,) judge's arm-to-active-fixture distance [m] (inf: none).
        controller_distance: (N,) the controller's own minimum distance [m].
        clearance: (N,) judge's arm-to-protected-organ distance [m].
        rcm_error: (N,) MuJoCo's lateral shaft-trocar distance [m].
        status: (N,) index into :data:`STATUS_NAMES`.
        step_time_us: (N,) wall time of ``Controller.step`` [µs]; ``step_cpu_us`` the CPU
            time of this thread in it [µs] (the wall time less any preemption by the OS);
            ``cycle_time_us`` the wall time of the whole cycle (MuJoCo, judge, hand, log).
    """

    t: np.ndarray
    q: np.ndarray
    tip: np.ndarray
    tip_reference: np.ndarray
    v_des: np.ndarray
    force: np.ndarray
    qdot: np.ndarray
    fixture_distance: np.ndarray
    controller_distance: np.ndarray
    clearance: np.ndarray
    rcm_error: np.ndarray
    status: np.ndarray
    step_time_us: np.ndarray
    step_cpu_us: np.ndarray
    cycle_time_us: np.ndarray


@dataclass(frozen=True)
class MarkingSummary:
    """The marking phase.

    Attributes:
        duration_s: Simulated duration [s]; ``cycles`` its control cycles.
        judge: Judge report of the phase (protected organs), or None when skipped.
        max_rcm_error_m: Worst lateral shaft-trocar distance seen by MuJoCo [m].
        marked_points: Number of marks visited.
        unintended_contacts: What touched an organ other than the instrument on the organ
            it marked (MuJoCo's distances), e.g. ``"link7 touched liver (2.1 mm deep)"``.
        skipped_marks: Fixture name -> what marking skipped
            (:meth:`~vfix.fixtures.marking.MarkedPoints.skipped_summary`), for the
            fixtures with skipped targets.
    """

    duration_s: float
    cycles: int
    judge: JudgeReport | None
    max_rcm_error_m: float
    marked_points: int
    unintended_contacts: tuple[str, ...] = ()
    skipped_marks: dict[str, str] = field(default_factory=dict)


@dataclass(frozen=True)
class EpisodeResult:
    """Everything an episode produced (see :mod:`vfix.sim.metrics` for the summary).

    Attributes:
        scenario: The scenario run; ``controller_name`` and ``seed`` as run.
        log: Task-phase time series.
        judge: Task-phase judge report for the protected organs; ``fixture_judge`` for
            the fixtures (whole arm).
        marking: Marking-phase summary.
        fixtures: Every fixture of the episode, in the order they were added.
        fixture_events: (task time [s], name) of fixtures added during the task.
        wall_time_s: Wall time of the task loop [s]; ``marking_wall_time_s`` of marking
            (a few ms where the phase was restored: another episode of the same scenario
            and seed in this process had marked, :func:`~vfix.sim.run_marking_phase`).
        scene: The scene in its final state (for rendering).
        messages: The controller's ``diagnostics.message`` texts -> number of task cycles
            that carried each (what its fallbacks did).
        rate_limit_rad_s2: The controller's own joint-acceleration limit [rad/s^2], or
            None if it has none.
    """

    scenario: Scenario
    controller_name: str
    seed: int
    log: EpisodeLog
    judge: JudgeReport
    fixture_judge: JudgeReport
    marking: MarkingSummary
    fixtures: tuple[Fixture, ...]
    fixture_events: tuple[tuple[float, str], ...]
    wall_time_s: float
    marking_wall_time_s: float
    scene: Scene
    messages: dict[str, int] = field(default_factory=dict)
    rate_limit_rad_s2: float | None = None

    @property
    def realtime_factor(self) -> float:
        """Simulated task time per wall-clock second of the task loop."""
        return float(self.log.t.size * self.scenario.dt_s / max(self.wall_time_s, 1e-12))
