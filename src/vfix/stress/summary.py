"""What a stress episode records, and the per-controller summary of a campaign.

Thresholds (the library's safety claim, as ``vfix check`` uses them): a fixture
*penetration* is an episode whose arm went more than :data:`MAX_PENETRATION_M` into a
fixture (MuJoCo's distance between the arm's capsules and the fixture meshes); an *RCM
violation* an episode whose shaft left the trocar by more than :data:`MAX_RCM_ERROR_M`;
an *overrun* a cycle whose ``Controller.step`` took longer than :data:`STEP_BUDGET_US`.
A judge collision with an organ whose fixture does not cover it completely is counted
apart (``collisions_with_uncovered_organs``): there the fixture failed, not the controller.
"""

from __future__ import annotations

import json
from collections import Counter
from typing import Any

import numpy as np

from vfix.scenarios.schema import Scenario
from vfix.sim.episode import message_pattern
from vfix.sim.metrics import compute_metrics
from vfix.sim.regression import MAX_PENETRATION_M, MAX_RCM_ERROR_M
from vfix.sim.results import STATUS_NAMES, EpisodeResult

STEP_BUDGET_US = 1000.0


def episode_record(
    result: EpisodeResult, scenario: Scenario, coverage: dict[str, float]
) -> dict[str, Any]:
    """The JSON-ready record of one controller's episode."""
    m = compute_metrics(result, protection=False)  # not part of the record
    log = result.log
    organ = m.min_clearance_pair[1] if m.judge_collisions and m.min_clearance_pair else None
    fixture = None  # no collision: no coverage (not a fixture whose organ is None)
    if organ is not None:
        fixture = next((f.name for f in scenario.fixtures if f.organ == organ), None)
    messages: Counter[str] = Counter()
    for text, n in result.messages.items():
        messages[message_pattern(text)] += n
    return {
        "judge_collisions": m.judge_collisions,
        "collision_organ": organ,
        "collision_organ_coverage": None if fixture is None else coverage[fixture],
        "min_clearance_m": m.min_clearance_m,
        "max_fixture_penetration_m": m.max_fixture_penetration_m,
        "max_rcm_error_m": m.max_rcm_error_m,
        "goal_reached": m.goal_reached,
        "status_counts": m.status_counts,
        "fallback_messages": dict(sorted(messages.items())),
        "overruns": int(np.count_nonzero(log.step_time_us > STEP_BUDGET_US)),
        "step_time_us_max": round(float(log.step_time_us.max(initial=0.0)), 1),
        "step_cpu_us_max": round(float(log.step_cpu_us.max(initial=0.0)), 1),
        "rate_limit_violations": m.rate_limit_violations,
        "max_joint_accel_rad_s2": round(m.max_joint_accel_rad_s2, 3),
        "tip_accel_max_mps2": round(m.tip_accel_max_mps2, 4),
    }


def failed(r: dict[str, Any]) -> bool:
    """Whether one controller's episode broke a safety claim (or raised); an episode
    not run for an invalid start did not.
    """
    if "invalid_start" in r:
        return False
    return (
        "error" in r
        or r["judge_collisions"] > 0
        or r["max_fixture_penetration_m"] > MAX_PENETRATION_M
        or r["max_rcm_error_m"] > MAX_RCM_ERROR_M
    )


#: The statuses of the QP filter's fallbacks (what "infeasible cycles" counts): the full
#: problem had no solution, or the solver gave none.
INFEASIBLE_STATUSES = ("comfort_relaxed", "rcm_relaxed", "hold_infeasible", "hold_solver")


def _infeasible(r: dict[str, Any]) -> int:
    return sum(r["status_counts"].get(s, 0) for s in INFEASIBLE_STATUSES)


def _controller_summary(records: list[dict[str, Any]], name: str) -> dict[str, Any]:
    runs = [(rec, rec["results"][name]) for rec in records if name in rec.get("results", {})]
    ok = [(rec, r) for rec, r in runs if "error" not in r and "invalid_start" not in r]
    rs = [r for _, r in ok]
    status, fallbacks = Counter(), Counter()
    for r in rs:
        status.update(r["status_counts"])
        fallbacks.update(r["fallback_messages"])
    collided = [(rec, r) for rec, r in ok if r["judge_collisions"]]
    uncovered = [r for _, r in collided if (r["collision_organ_coverage"] or 0.0) < 1.0]
    violations = [r.get("rate_limit_violations") for r in rs]
    return {
        "episodes": len(ok),
        "errors": sum("error" in r for _, r in runs),
        "invalid_starts": sum("invalid_start" in r for _, r in runs),
        "judge_collisions": sum(r["judge_collisions"] for r in rs),
        "collision_episodes": len(collided),
        "collisions_with_uncovered_organs": len(uncovered),
        "fixture_penetrations": sum(r["max_fixture_penetration_m"] > MAX_PENETRATION_M for r in rs),
        "max_penetration_m": max((r["max_fixture_penetration_m"] for r in rs), default=0.0),
        "rcm_violations": sum(r["max_rcm_error_m"] > MAX_RCM_ERROR_M for r in rs),
        "max_rcm_error_m": max((r["max_rcm_error_m"] for r in rs), default=0.0),
        "infeasible_cycles": {
            "total": sum(status[s] for s in INFEASIBLE_STATUSES),
            **{s: status[s] for s in INFEASIBLE_STATUSES},
            "episodes": sum(_infeasible(r) > 0 for r in rs),
            "fallback_messages": dict(sorted(fallbacks.items())),
        },
        "invalid_input_cycles": status["invalid_input"],
        "status_counts": {s: status[s] for s in STATUS_NAMES if status[s]},
        "goal_reached_episodes": sum(bool(r["goal_reached"]) for r in rs),
        "overruns": sum(r["overruns"] for r in rs),
        "overrun_episodes": sum(r["overruns"] > 0 for r in rs),
        "max_step_us": max((r["step_time_us_max"] for r in rs), default=0.0),
        "max_step_cpu_us": max((r.get("step_cpu_us_max", 0.0) for r in rs), default=0.0),
        # None: the controller has no rate limit of its own to violate.
        "rate_limit_violations": None if any(v is None for v in violations) else sum(violations),
        "rate_limit_violation_episodes": sum(bool(v) for v in violations),
        "max_joint_accel_rad_s2": max((r["max_joint_accel_rad_s2"] for r in rs), default=0.0),
        "tip_accel_max_mps2": max((r["tip_accel_max_mps2"] for r in rs), default=0.0),
        "failing_seeds": [rec["seed"] for rec, r in runs if failed(r)],
    }


def summarize(
    records: list[dict[str, Any]],
    controllers: tuple[str, ...],
    *,
    seed: int,
    duration_s: float,
    overrides: dict[str, dict[str, Any]] | None = None,
    moving_fraction: float = 0.0,
) -> dict[str, Any]:
    """The campaign summary from its records (in episode order)."""
    flags = "" if duration_s == 2.5 else f" --duration {duration_s}"
    if moving_fraction:
        flags += f" --moving-fraction {moving_fraction}"
    for name, values in (overrides or {}).items():
        flags += "".join(f" --set {name}.{k}={json.dumps(v)}" for k, v in values.items())
    coverage = [v for rec in records for v in rec.get("coverage", {}).values()]
    moves = Counter(m for rec in records for m in rec.get("moves", []))
    return {
        "campaign_seed": seed,
        "episodes": len(records),
        "duration_s": duration_s,
        "thresholds": {
            "penetration_m": MAX_PENETRATION_M,
            "rcm_error_m": MAX_RCM_ERROR_M,
            "step_budget_us": STEP_BUDGET_US,
        },
        "overrides": overrides or {},
        "replay": "vfix stress --replay SEED --controller NAME --out DIR" + flags,
        "generator_errors": [rec["seed"] for rec in records if "error" in rec],
        "coverage": {
            "fixtures": len(coverage),
            "complete": sum(v >= 1.0 for v in coverage),
            "min_fraction": min(coverage, default=1.0),
        },
        "moves": dict(sorted(moves.items())),
        "controllers": {name: _controller_summary(records, name) for name in controllers},
    }
