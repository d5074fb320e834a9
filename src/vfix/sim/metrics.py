"""Per-episode metrics (``metrics.json``), computed from the log and the judge's reports.

Every distance here comes from the MuJoCo judge (:mod:`vfix.sim.judge`), never from the
controller; the controller's own minimum distance is reported next to it for comparison.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from vfix.control.controller import ControlStatus
from vfix.fixtures.protection import protection_report
from vfix.sim.results import STATUS_NAMES, EpisodeResult

#: The tip trajectory is resampled at this period before differentiating for the jerk and
#: the acceleration [s]: at 1 ms a third difference measures servo noise, not the motion.
JERK_SAMPLE_S = 0.01
#: Slack on the rate limit when counting violations [rad/s] (rounding of the command).
RATE_LIMIT_SLACK = 1e-9


@dataclass(frozen=True)
class EpisodeMetrics:
    """Summary of one episode; every length in m, time in s, force in N.

    ``None`` stands for "did not happen" (no collision, goal never reached, no fixture).
    The judge measures a pair whenever it could be in contact or set a new minimum (see
    :mod:`vfix.sim.judge`), so collision counts and minima are exact at cycle resolution;
    ``judge_checks`` says how many ``mj_geomDistance`` calls that took.
    """

    scenario: str
    controller: str
    seed: int
    duration_s: float
    judge_collisions: int
    judge_collision_cycles: int
    first_collision_time_s: float | None
    min_clearance_m: float | None
    min_clearance_pair: list[str] | None
    min_fixture_distance_m: float | None
    max_fixture_penetration_m: float
    fixture_collisions: int
    controller_min_distance_m: float | None
    max_rcm_error_m: float
    goal_reached: bool
    time_to_goal_s: float | None
    final_tip_error_m: float
    path_length_m: float
    jerk_rms: float
    tip_accel_max_mps2: float
    reference_accel_max_mps2: float
    distance_oscillations: int
    master_force_max_n: float
    master_force_rms_n: float
    step_time_us: dict[str, float]
    step_cpu_us: dict[str, float]
    cycle_time_us: dict[str, float]
    realtime_factor: float
    status_counts: dict[str, int]
    fallback_cycles: int
    rate_limit_violations: int | None
    max_joint_accel_rad_s2: float
    judge_checks: int
    judge_cycles: int
    judge_pairs: int
    fixtures: list[str]
    fixtures_added: list[list]
    marking_duration_s: float
    marking_points: int
    marking_contacts: int
    marking_max_rcm_error_m: float
    marking_skipped: dict[str, str]
    #: Per fixture of an organ: its pieces, coverage and over-protection
    #: (:func:`vfix.fixtures.protection.protection_report`); None if not computed.
    fixture_protection: dict[str, dict[str, float]] | None

    def to_dict(self) -> dict:
        """JSON-ready dict (non-finite floats become None)."""
        return {k: _finite(v) for k, v in asdict(self).items()}


def _finite(value):
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    return value


def _or_none(x: float | None) -> float | None:
    return None if x is None or not math.isfinite(x) else float(x)


def _timing(us: np.ndarray) -> dict[str, float]:
    if us.size == 0:
        return {"median": 0.0, "p99": 0.0, "max": 0.0}
    return {
        "median": float(np.median(us)),
        "p99": float(np.percentile(us, 99)),
        "max": float(us.max()),
    }


def count_oscillations(distance_m: np.ndarray, band_m: float, hysteresis_m: float) -> int:
    """Approach-retreat cycles of a distance signal while it is below ``band_m`` [m].

    A cycle is counted when the distance, having fallen by more than ``hysteresis_m`` [m],
    rises again by more than ``hysteresis_m`` (a bounce off the fixture); leaving the band
    resets the detector. A smooth approach and departure counts once at most.
    """
    count, falling, extreme = 0, False, math.inf
    for d in np.asarray(distance_m, dtype=float).tolist():
        if not d < band_m:  # also NaN / inf
            falling, extreme = False, math.inf
            continue
        if falling:
            if d < extreme:
                extreme = d
            elif d - extreme > hysteresis_m:
                count, falling, extreme = count + 1, False, d
        elif d > extreme or extreme == math.inf:
            extreme = d
        elif extreme - d > hysteresis_m:
            falling, extreme = True, d
    return count


def jerk_rms(tip_m: np.ndarray, dt_s: float) -> float:
    """RMS norm of the tip's jerk [m/s^3] from the trajectory resampled every
    :data:`JERK_SAMPLE_S`.
    """
    jerk = _resampled_difference(tip_m, dt_s, 3)
    return float(np.sqrt(np.mean(np.sum(jerk**2, axis=1)))) if len(jerk) else 0.0


def _resampled_difference(p: np.ndarray, dt_s: float, order: int) -> np.ndarray:
    """The ``order``-th difference of ``p`` (N,3) resampled every :data:`JERK_SAMPLE_S`,
    divided by the sample period to that power.
    """
    stride = max(1, round(JERK_SAMPLE_S / dt_s))
    q = p[::stride]
    if len(q) <= order:
        return np.zeros((0, 3))
    return np.diff(q, n=order, axis=0) / (stride * dt_s) ** order


def tip_accel_max(tip_m: np.ndarray, dt_s: float) -> float:
    """Largest norm of the tip's acceleration [m/s^2], from the trajectory resampled
    every :data:`JERK_SAMPLE_S` (as :func:`jerk_rms`).
    """
    a = _resampled_difference(tip_m, dt_s, 2)
    return float(np.sqrt(np.sum(a**2, axis=1)).max(initial=0.0))


def joint_accel(qdot: np.ndarray, dt_s: float) -> np.ndarray:
    """Largest per-joint change of the command per cycle over ``dt_s`` [rad/s^2], (N-1,)."""
    if len(qdot) < 2:
        return np.zeros(0)
    return np.abs(np.diff(qdot, axis=0)).max(axis=1) / dt_s


def compute_metrics(result: EpisodeResult, *, protection: bool = True) -> EpisodeMetrics:
    """The metrics of one episode; without ``protection`` its ``fixture_protection`` is
    None (the Monte Carlo coverage of every fixture: ~0.1 s an episode, which a campaign
    that does not report it need not pay).
    """
    s, log = result.scenario, result.log
    goal, tolerance = s.operator.goals[-1].position_m, s.operator.goal_tolerance_m
    error = np.linalg.norm(log.tip - goal, axis=1)
    inside = np.flatnonzero(error <= tolerance)
    force = np.linalg.norm(log.force, axis=1)
    judge, fixture_judge = result.judge, result.fixture_judge
    codes, counts = np.unique(log.status, return_counts=True)
    marking = result.marking
    accel = joint_accel(log.qdot, s.dt_s)
    limit = result.rate_limit_rad_s2
    violations = (
        None
        if limit is None
        else int(np.count_nonzero(accel * s.dt_s > limit * s.dt_s + RATE_LIMIT_SLACK))
    )
    fallback = np.array([ControlStatus(n).is_fallback for n in STATUS_NAMES])
    return EpisodeMetrics(
        scenario=s.name,
        controller=result.controller_name,
        seed=result.seed,
        duration_s=float(log.t.size * s.dt_s),
        judge_collisions=judge.collisions,
        judge_collision_cycles=judge.collision_cycles,
        first_collision_time_s=judge.first_collision_time_s,
        min_clearance_m=_or_none(judge.min_distance_m),
        min_clearance_pair=None if judge.min_pair is None else list(judge.min_pair),
        min_fixture_distance_m=_or_none(fixture_judge.min_distance_m),
        max_fixture_penetration_m=max(0.0, -fixture_judge.min_distance_m),
        fixture_collisions=fixture_judge.collisions,
        controller_min_distance_m=_or_none(float(np.min(log.controller_distance, initial=np.inf))),
        max_rcm_error_m=float(log.rcm_error.max(initial=0.0)),
        goal_reached=bool(inside.size),
        time_to_goal_s=float(log.t[inside[0]]) if inside.size else None,
        final_tip_error_m=float(error[-1]) if error.size else math.inf,
        path_length_m=float(np.linalg.norm(np.diff(log.tip, axis=0), axis=1).sum()),
        jerk_rms=jerk_rms(log.tip, s.dt_s),
        tip_accel_max_mps2=tip_accel_max(log.tip, s.dt_s),
        reference_accel_max_mps2=tip_accel_max(log.tip_reference, s.dt_s),
        distance_oscillations=count_oscillations(
            log.fixture_distance, s.threshold_m, s.oscillation_hysteresis_m
        ),
        master_force_max_n=float(force.max(initial=0.0)),
        master_force_rms_n=float(np.sqrt(np.mean(force**2))) if force.size else 0.0,
        step_time_us=_timing(log.step_time_us),
        step_cpu_us=_timing(log.step_cpu_us),
        cycle_time_us=_timing(log.cycle_time_us),
        realtime_factor=result.realtime_factor,
        status_counts={STATUS_NAMES[c]: int(n) for c, n in zip(codes, counts, strict=True)},
        fallback_cycles=int(np.count_nonzero(fallback[log.status])),
        rate_limit_violations=violations,
        max_joint_accel_rad_s2=float(accel.max(initial=0.0)),
        judge_checks=judge.checks + fixture_judge.checks,
        judge_cycles=judge.cycles,
        judge_pairs=judge.pairs + fixture_judge.pairs,
        fixtures=[f.name for f in result.fixtures],
        fixtures_added=[[t, name] for t, name in result.fixture_events],
        marking_duration_s=marking.duration_s,
        marking_points=marking.marked_points,
        marking_contacts=0 if marking.judge is None else marking.judge.collisions,
        marking_max_rcm_error_m=marking.max_rcm_error_m,
        marking_skipped=dict(marking.skipped_marks),
        fixture_protection=fixture_protection(result) if protection else None,
    )


def fixture_protection(result: EpisodeResult) -> dict[str, dict[str, float]]:
    """Pieces, coverage and over-protection of each live fixture (or group) of an organ."""
    out = {}
    for f in result.scenario.fixtures:
        pieces = [p for p in result.fixtures if p.name == f.name or p.name.startswith(f.name + "/")]
        if f.organ is None or not pieces:
            continue
        r = protection_report(pieces, result.scenario.organ(f.organ).shape, n_surface=2000)
        out[f.name] = {"pieces": r.n_pieces, "coverage": r.coverage,
                       "over_protection": r.over_protection}  # fmt: skip
    return out


def write_metrics(result: EpisodeResult, path: str | Path) -> dict:
    """Compute the metrics and write them as JSON to ``path``; returns the dict."""
    data = compute_metrics(result).to_dict()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(data, indent=2) + "\n")
    return data
