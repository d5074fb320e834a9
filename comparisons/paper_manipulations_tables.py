"""The numbers of ``paper_manipulations.py``: one row per episode, one per (case, mode)
over seeds with the paired per-seed comparison, and the CSV writer.

A case is one fixture (``key4``: the paper's 4 key positions, ``key8``: a box's 8
corners), one intent height of the hand and one guiding gain; its tag reads
``<fixture>/offset<mm>mm`` (both modes) or ``<fixture>/gain<g>`` (``apf-guided`` only).
"""

from __future__ import annotations

import numpy as np
from _common import rounded, stats

from vfix.sim.batch import EpisodeOutcome

MODES = ("apf", "apf-guided")
#: The fixture variants, the primary (the paper's 4 key positions) first.
FIXTURES = ("key4", "key8")

#: The columns that name a case and mode, first in both CSVs.
CASE_FIELDS = ("case", "fixture", "n_key_positions", "intent_offset_mm", "guiding_gain", "mode")
CSV_FIELDS = (
    *CASE_FIELDS,
    "n_seeds",
    "coverage_mean",
    "coverage_min",
    "coverage_max",
    "oscillations_mean",
    "oscillations_min",
    "oscillations_max",
    "arm_oscillations_mean",
    "goal_reached",
    "time_to_goal_s_mean",
    "time_to_goal_s_min",
    "time_to_goal_s_max",
    "jerk_rms_mean",
    "jerk_rms_min",
    "jerk_rms_max",
    "min_instrument_distance_mm_min",
    "min_instrument_distance_mm_mean",
    "min_fixture_distance_mm_min",
    "min_fixture_distance_mm_mean",
    "max_penetration_mm",
    "judge_collisions",
    "master_force_max_n_mean",
    "master_force_raw_max_n_mean",
    "master_force_raw_max_n_max",
    "saturated_episodes",
    "guiding_peak_n_mean",
    "guiding_impulse_ratio_mean",
    "paired_fewer_oscillations",
    "paired_equal_oscillations",
    "paired_earlier",
    "paired_lower_jerk",
    "paired_dt_goal_s_mean",
    "paired_djerk_mean",
)
PAIRED_FIELDS = CSV_FIELDS[-6:]
EPISODE_FIELDS = (
    *CASE_FIELDS,
    "seed",
    "coverage",
    "coverage_worst_outside_mm",
    "fixture_key_points",
    "fixture_thickness_mm",
    "key_points_off_surface_mm",
    "instrument_oscillations",
    "distance_oscillations",
    "goal_reached",
    "time_to_goal_s",
    "jerk_rms",
    "path_length_m",
    "min_instrument_distance_mm",
    "min_fixture_distance_mm",
    "max_penetration_mm",
    "judge_collisions",
    "min_clearance_mm",
    "master_force_max_n",
    "master_force_raw_max_n",
    "master_force_limit_n",
    "master_force_rms_n",
    "repulsive_peak_n",
    "guiding_peak_n",
    "guiding_impulse_ratio",
    "replay_error_n",
    "instrument_distance_check_m",
    "step_time_median_us",
)


def episode_row(o: EpisodeOutcome, cases: dict[str, dict]) -> dict:
    """One CSV row per episode (``step_time_median_us`` is the only timing column)."""
    m, x, c = o.metrics, o.extra, cases[o.job.tag]
    min_d = m["min_fixture_distance_m"]
    return {
        "case": o.job.tag,
        "fixture": c["fixture"],
        "n_key_positions": x["n_key_positions"],
        "intent_offset_mm": round(1e3 * c["offset_m"], 6),
        "guiding_gain": c["gain"] if o.job.controller == "apf-guided" else 0.0,
        "mode": o.job.controller,
        "seed": o.job.seed,
        "coverage": round(x["coverage"], 6),
        "coverage_worst_outside_mm": round(1e3 * x["coverage_worst_outside_m"], 4),
        "fixture_key_points": x["fixture_key_points"],
        "fixture_thickness_mm": round(1e3 * x["fixture_thickness_m"], 4),
        "key_points_off_surface_mm": round(1e3 * x["key_points_off_surface_m"], 4),
        "instrument_oscillations": x["instrument_oscillations"],
        "distance_oscillations": m["distance_oscillations"],
        "goal_reached": m["goal_reached"],
        "time_to_goal_s": m["time_to_goal_s"],
        "jerk_rms": round(m["jerk_rms"], 6),
        "path_length_m": round(m["path_length_m"], 6),
        "min_instrument_distance_mm": round(1e3 * x["min_instrument_distance_m"], 4),
        "min_fixture_distance_mm": None if min_d is None else round(1e3 * min_d, 4),
        "max_penetration_mm": round(1e3 * m["max_fixture_penetration_m"], 4),
        "judge_collisions": m["judge_collisions"],
        "min_clearance_mm": round(1e3 * m["min_clearance_m"], 4),
        "master_force_max_n": round(m["master_force_max_n"], 6),
        "master_force_raw_max_n": round(x["master_raw_peak_n"], 6),
        "master_force_limit_n": x["max_force_n"],
        "master_force_rms_n": round(m["master_force_rms_n"], 6),
        "repulsive_peak_n": round(x["repulsive_peak_n"], 6),
        "guiding_peak_n": round(x["guiding_peak_n"], 6),
        "guiding_impulse_ratio": round(x["guiding_impulse_ratio"], 6),
        "replay_error_n": x["replay_error_n"],
        "instrument_distance_check_m": x["instrument_distance_check_m"],
        "step_time_median_us": round(m["step_time_us"]["median"], 2),
    }


def _mean(group: list[dict], key: str, nd: int = 4) -> float:
    return round(float(np.mean([e[key] for e in group])), nd)


def saturated(e: dict) -> bool:
    """The episode's master force reached the master's limit (the raw force exceeded it)."""
    return e["master_force_raw_max_n"] > e["master_force_limit_n"] * (1 - 1e-9)


def _group_row(case: str, mode: str, group: list[dict]) -> dict:
    osc = stats([e["instrument_oscillations"] for e in group])
    ttg = stats([e["time_to_goal_s"] for e in group])
    jerk = stats([e["jerk_rms"] for e in group])
    cov = stats([e["coverage"] for e in group])
    dmin = stats([e["min_fixture_distance_mm"] for e in group])
    imin = stats([e["min_instrument_distance_mm"] for e in group])
    row = {
        "case": case,
        "fixture": group[0]["fixture"],
        "n_key_positions": group[0]["n_key_positions"],
        "intent_offset_mm": group[0]["intent_offset_mm"],
        "guiding_gain": group[0]["guiding_gain"],
        "mode": mode,
        "n_seeds": len(group),
        "coverage_mean": rounded(cov[0]),
        "coverage_min": rounded(cov[1]),
        "coverage_max": rounded(cov[2]),
        "oscillations_mean": rounded(osc[0], 3),
        "oscillations_min": osc[1],
        "oscillations_max": osc[2],
        "arm_oscillations_mean": _mean(group, "distance_oscillations", 3),
        "goal_reached": sum(bool(e["goal_reached"]) for e in group),
        "time_to_goal_s_mean": rounded(ttg[0]),
        "time_to_goal_s_min": rounded(ttg[1]),
        "time_to_goal_s_max": rounded(ttg[2]),
        "jerk_rms_mean": rounded(jerk[0], 3),
        "jerk_rms_min": rounded(jerk[1], 3),
        "jerk_rms_max": rounded(jerk[2], 3),
        "min_instrument_distance_mm_min": rounded(imin[1], 3),
        "min_instrument_distance_mm_mean": rounded(imin[0], 3),
        "min_fixture_distance_mm_min": rounded(dmin[1], 3),
        "min_fixture_distance_mm_mean": rounded(dmin[0], 3),
        "max_penetration_mm": max(e["max_penetration_mm"] for e in group),
        "judge_collisions": sum(e["judge_collisions"] for e in group),
        "master_force_max_n_mean": _mean(group, "master_force_max_n"),
        "master_force_raw_max_n_mean": _mean(group, "master_force_raw_max_n"),
        "master_force_raw_max_n_max": round(max(e["master_force_raw_max_n"] for e in group), 4),
        "saturated_episodes": sum(saturated(e) for e in group),
        "guiding_peak_n_mean": _mean(group, "guiding_peak_n"),
        "guiding_impulse_ratio_mean": _mean(group, "guiding_impulse_ratio"),
    }
    row.update(dict.fromkeys(PAIRED_FIELDS))
    return row


def _paired(base: list[dict], guided: list[dict]) -> dict:
    """Per-seed comparison of ``apf-guided`` (``guided``) against ``apf`` (``base``)."""
    by_seed = {e["seed"]: e for e in base}
    pairs = [(by_seed[e["seed"]], e) for e in guided if e["seed"] in by_seed]
    reached = [(a, b) for a, b in pairs if a["goal_reached"] and b["goal_reached"]]
    osc = "instrument_oscillations"
    return {
        "paired_fewer_oscillations": sum(b[osc] < a[osc] for a, b in pairs),
        "paired_equal_oscillations": sum(b[osc] == a[osc] for a, b in pairs),
        "paired_earlier": sum(b["time_to_goal_s"] < a["time_to_goal_s"] for a, b in reached),
        "paired_lower_jerk": sum(b["jerk_rms"] < a["jerk_rms"] for a, b in pairs),
        "paired_dt_goal_s_mean": rounded(
            float(np.mean([b["time_to_goal_s"] - a["time_to_goal_s"] for a, b in reached]))
            if reached
            else None
        ),
        "paired_djerk_mean": rounded(
            float(np.mean([b["jerk_rms"] - a["jerk_rms"] for a, b in pairs])), 3
        ),
    }


def summarise(episodes: list[dict]) -> list[dict]:
    """One row per (case, mode) over seeds, sorted by (case, mode); the ``apf-guided`` row
    of a case that also ran ``apf`` carries the paired per-seed comparison.
    """
    groups: dict[tuple[str, str], list[dict]] = {}
    for e in episodes:
        groups.setdefault((e["case"], e["mode"]), []).append(e)
    rows = [_group_row(case, mode, group) for (case, mode), group in groups.items()]
    for row in rows:
        if row["mode"] == "apf-guided" and (row["case"], "apf") in groups:
            row.update(_paired(groups[(row["case"], "apf")], groups[(row["case"], "apf-guided")]))
    rows.sort(key=lambda r: (FIXTURES.index(r["fixture"]), r["case"], r["mode"]))
    return rows


def fixture_stats(episodes: list[dict], fx: str) -> dict:
    """(min, mean, max) over the seeds of the fixture ``fx``'s coverage, worst point
    outside, key points, thickness and key points' distance off the surface.
    """
    group = {e["seed"]: e for e in episodes if e["fixture"] == fx}.values()  # one per seed
    pick = {k: [e[k] for e in group] for k in ("coverage", "coverage_worst_outside_mm")}
    for k in ("fixture_key_points", "fixture_thickness_mm", "key_points_off_surface_mm"):
        pick[k] = [e[k] for e in group]
    return {k: (min(v), float(np.mean(v)), max(v)) for k, v in pick.items()}


def offset_row(rows: list[dict], fixture: str, offset_mm: float, mode: str) -> dict | None:
    """The row of an intent-offset case, or None."""
    for r in rows:
        if "/offset" in r["case"] and (r["fixture"], r["intent_offset_mm"], r["mode"]) == (
            fixture,
            offset_mm,
            mode,
        ):
            return r
    return None
