"""The paper's two manipulations: repulsive force only vs repulsive + guiding force.

Tang, Cao, Pan (2013), Figures 12-14 (box scene, d_th = 10 cm): with only the repulsive
potential force "the trajectory becomes shaky when it moves close to the surface of the
virtual fixture" (the force bounces the instrument off, it decreases, the hand's inertia
brings the instrument back, again and again); with the assistive guiding force added it
"guided the surgical instrument past the virtual fixture quickly" and "the instrument
movement was much smoother and more rapid". This experiment runs both manipulations,
``apf`` (repulsive) and ``apf-guided`` (repulsive + guiding), on
``scenarios/paper_manipulations.toml`` and measures the claim: distance oscillations
(approach-retreat cycles below d_th), time to goal and the tip's jerk RMS, over 10 seeds
(the seed sets the hand's force noise and tremor, and the marking noise of the fixture).

Design choices (and why):

- The scene (``paper_manipulations.toml``): one box organ and its marked fixture, the
  simulated hand (0.5 kg, 60 N/m intent spring, 8 N s/m damping) carrying the tip from
  one side of the organ to the other along a straight line at the height of the organ's
  top (4.5 mm inside the fixture), so the tip runs toward the fixture and must pass
  along it. ``paper_box.toml`` does not test the claim: there the guiding force peaks at
  0.2 N against 3 N of repulsion and both modes give about 16 oscillations.
- Gains: repulsion 3 N at d_th / 4 (as every shipped scene); guiding gain 1e-2 N m s,
  the value at which the guiding force per m/s of tangential speed at d_th / 4
  (12 N s/m) exceeds the hand's damping. A sweep over the guiding gain (2e-3, the
  shipped paper_box value, to 2e-2) shows what the choice does.
- How hard the hand pushes decides how much the fixture has to bounce it: the intent
  line is also moved 10 mm down (through the organ) and 10 mm up (above the fixture);
  start and goal move with it and the arm starts at the new start (IK, shaft through the
  trocar).
- The guiding and repulsive forces are not logged apart; each episode is replayed
  through the controller's own force law on its logged joints and commands
  (``APFController.forces``), which reproduces the logged master force exactly
  (``replay_error_n`` in episodes.csv), and gives the guiding force's peak and its
  impulse relative to the repulsive one: the evidence that the guiding force acts.

Run ``python comparisons/paper_manipulations.py`` (1-2 min on 2 cores) or ``--quick``
(a few seconds). Results go to ``comparisons/results/paper_manipulations/``:
``results.md``, ``results.csv`` (the tables' numbers), ``episodes.csv`` (one row per
episode), ``fig12_trajectory.png``, ``fig13_force.png``, ``fig14_distance.png``,
``trajectories_by_intent.png``, ``claim_metrics.png``. The simulation is deterministic
for a seed, so a rerun writes the same numbers.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import itertools
import time
from pathlib import Path

import numpy as np

from vfix.control import make_controller
from vfix.control.apf import APFController
from vfix.errors import ScenarioError
from vfix.fixtures import FixtureSet
from vfix.robot import RobotModel, solve_tip_ik
from vfix.scenarios import SCENARIO_DIR, Scenario, load_scenario
from vfix.sim.batch import EpisodeJob, EpisodeOutcome, run_batch
from vfix.sim.operator import Goal
from vfix.sim.results import EpisodeResult

DEFAULT_OUT = Path(__file__).resolve().parent / "results" / "paper_manipulations"
SCENARIO_PATH = SCENARIO_DIR / "paper_manipulations.toml"

MODES = ("apf", "apf-guided")
MODE_LABELS = {"apf": "repulsive only (apf)", "apf-guided": "repulsive + guiding (apf-guided)"}
MODE_COLOURS = {"apf": "tab:red", "apf-guided": "tab:blue"}
SEEDS = tuple(range(10))
INTENT_OFFSETS_M = (-0.010, 0.0, 0.010)
GUIDING_GAINS = (2e-3, 5e-3, 1e-2, 2e-2)
PLOT_SEED = 0
SERIES_STRIDE = 5  # plotted time series keep every 5th control cycle (5 ms)
PROCESSES = 2
QUICK = {"seeds": (0, 1), "offsets_m": (0.0,), "gains": ()}
# The manipulation lies in the base frame's y-z plane (x is constant): plot that plane.
PLANE = (1, 2)

CSV_FIELDS = (
    "case",
    "intent_offset_mm",
    "guiding_gain",
    "mode",
    "n_seeds",
    "oscillations_mean",
    "oscillations_min",
    "oscillations_max",
    "goal_reached",
    "time_to_goal_s_mean",
    "time_to_goal_s_min",
    "time_to_goal_s_max",
    "jerk_rms_mean",
    "jerk_rms_min",
    "jerk_rms_max",
    "min_fixture_distance_mm_min",
    "min_fixture_distance_mm_mean",
    "max_penetration_mm",
    "judge_collisions",
    "master_force_max_n_mean",
    "guiding_peak_n_mean",
    "guiding_impulse_ratio_mean",
    "paired_fewer_oscillations",
    "paired_equal_oscillations",
    "paired_earlier",
    "paired_lower_jerk",
    "paired_dt_goal_s_mean",
    "paired_djerk_mean",
)
EPISODE_FIELDS = (
    "case",
    "intent_offset_mm",
    "guiding_gain",
    "mode",
    "seed",
    "distance_oscillations",
    "goal_reached",
    "time_to_goal_s",
    "jerk_rms",
    "path_length_m",
    "min_fixture_distance_mm",
    "max_penetration_mm",
    "judge_collisions",
    "min_clearance_mm",
    "master_force_max_n",
    "master_force_rms_n",
    "repulsive_peak_n",
    "guiding_peak_n",
    "guiding_impulse_ratio",
    "replay_error_n",
    "step_time_median_us",
)


# --- the episodes -----------------------------------------------------------------------


def intent_variant(scenario: Scenario, robot: RobotModel, offset_m: float) -> Scenario:
    """The scenario with the hand's goals (and the start, the first goal) moved by
    ``offset_m`` [m] along z; the arm starts with the tip at the moved start.

    Raises:
        ScenarioError: The scenario's arm does not start at its first goal, or the moved
            start is out of reach.
    """
    robot.update(scenario.home_q)
    start = scenario.operator.goals[0].position_m
    if np.linalg.norm(robot.tip_position() - start) > 1e-6:
        raise ScenarioError(
            f"{scenario.name}: the tip must start at the first goal {start.tolist()} [m] "
            f"(it starts at {robot.tip_position().tolist()}); intent offsets move both"
        )
    if offset_m == 0.0:
        return scenario
    shift = np.array([0.0, 0.0, offset_m])
    goals = tuple(Goal(g.position_m + shift, g.t_s) for g in scenario.operator.goals)
    ik = solve_tip_ik(
        robot, goals[0].position_m, scenario.trocar_in_base, scenario.home_q, tolerance_m=1e-10
    )
    if not ik.converged:
        raise ScenarioError(
            f"{scenario.name}: start moved by {offset_m} m is out of reach "
            f"(IK tip error {ik.tip_error:.2e} m)"
        )
    return dataclasses.replace(
        scenario,
        home_q=ik.q,
        operator=dataclasses.replace(scenario.operator, goals=goals),
    )


def gain_variant(scenario: Scenario, guiding_gain: float) -> Scenario:
    """The scenario with ``apf-guided``'s guiding gain set to ``guiding_gain`` [N m s]."""
    overrides = dict(scenario.controller_overrides)
    overrides["apf-guided"] = {**overrides.get("apf-guided", {}), "guiding_gain": guiding_gain}
    return dataclasses.replace(scenario, controller_overrides=overrides)


def scenario_gain(scenario: Scenario) -> float:
    """The scenario's guiding gain for ``apf-guided`` [N m s]."""
    return float(scenario.overrides_for("apf-guided")["guiding_gain"])


def replay_forces(result: EpisodeResult) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The episode's APF forces at the tip, replayed through the controller's force law.

    Returns:
        (repulsive, guiding, master), each (N, 3) [N]: the sums of :math:`F_r/k` and
        :math:`F_g/k` over the pairs used, and the saturated master force.
    """
    s, log = result.scenario, result.log
    overrides = s.overrides_for(result.controller_name)
    overrides.setdefault("threshold_m", s.threshold_m)  # what the episode does
    robot = RobotModel(s.robot)
    controller = make_controller(
        result.controller_name, robot, FixtureSet(result.fixtures), s.trocar_in_base, **overrides
    )
    if not isinstance(controller, APFController):
        raise ScenarioError(f"{result.controller_name!r} is not an APF controller")
    n = log.t.size
    rep, gui, master = np.zeros((n, 3)), np.zeros((n, 3)), np.zeros((n, 3))
    for k in range(n):
        robot.update(log.q[k])
        master[k], used, _ = controller.forces(log.v_des[k])
        for f in used:
            rep[k] += f.repulsive / f.k
            gui[k] += f.guiding / f.k
    return rep, gui, master


def extract(result: EpisodeResult) -> dict:
    """Worker-side extract: force statistics of the replay and thinned time series."""
    log = result.log
    rep, gui, master = replay_forces(result)
    rep_n, gui_n = np.linalg.norm(rep, axis=1), np.linalg.norm(gui, axis=1)
    sl = slice(None, None, SERIES_STRIDE)
    return {
        "repulsive_peak_n": float(rep_n.max(initial=0.0)),
        "guiding_peak_n": float(gui_n.max(initial=0.0)),
        # Equal time steps: the ratio of the sums is the ratio of the impulses.
        "guiding_impulse_ratio": float(gui_n.sum() / rep_n.sum()) if rep_n.sum() > 0 else 0.0,
        "replay_error_n": float(np.abs(master - log.force).max(initial=0.0)),
        "fixture_vertices": result.fixtures[0].vertices.copy(),
        "series": {
            "t": log.t[sl].copy(),
            "tip": log.tip[sl].copy(),
            "tip_reference": log.tip_reference[sl].copy(),
            "fixture_distance": log.fixture_distance[sl].copy(),
            "master": log.force[sl].copy(),
            "repulsive": rep[sl],
            "guiding": gui[sl],
        },
    }


def make_jobs(
    scenario: Scenario, config: dict
) -> tuple[list[EpisodeJob], dict[str, tuple[float, float]]]:
    """The jobs in a fixed order, and case tag -> (intent offset [m], guiding gain).

    Cases ``offset<mm>``: both modes at the scenario's gain; cases ``gain<g>``: only
    ``apf-guided`` at intent offset 0 (``apf`` has no guiding gain).
    """
    robot = RobotModel(scenario.robot)
    g0 = scenario_gain(scenario)
    jobs, cases = [], {}
    for dz in config["offsets_m"]:
        tag = f"offset{1e3 * dz:+g}mm"
        cases[tag] = (dz, g0)
        variant = intent_variant(scenario, robot, dz)
        for mode, seed in itertools.product(MODES, config["seeds"]):
            jobs.append(EpisodeJob(variant, mode, seed, tag=tag, post=extract))
    base = intent_variant(scenario, robot, 0.0)
    for g in config["gains"]:
        if g == g0:  # that case is offset 0
            continue
        tag = f"gain{g:g}"
        cases[tag] = (0.0, g)
        for seed in config["seeds"]:
            jobs.append(
                EpisodeJob(gain_variant(base, g), "apf-guided", seed, tag=tag, post=extract)
            )
    return jobs, cases


# --- numbers ----------------------------------------------------------------------------


def episode_row(o: EpisodeOutcome, cases: dict[str, tuple[float, float]]) -> dict:
    """One CSV row per episode (``step_time_median_us`` is the only timing column)."""
    m, x = o.metrics, o.extra
    dz, g = cases[o.job.tag]
    min_d = m["min_fixture_distance_m"]
    return {
        "case": o.job.tag,
        "intent_offset_mm": round(1e3 * dz, 6),
        "guiding_gain": g if o.job.controller == "apf-guided" else 0.0,
        "mode": o.job.controller,
        "seed": o.job.seed,
        "distance_oscillations": m["distance_oscillations"],
        "goal_reached": m["goal_reached"],
        "time_to_goal_s": m["time_to_goal_s"],
        "jerk_rms": round(m["jerk_rms"], 6),
        "path_length_m": round(m["path_length_m"], 6),
        "min_fixture_distance_mm": None if min_d is None else round(1e3 * min_d, 4),
        "max_penetration_mm": round(1e3 * m["max_fixture_penetration_m"], 4),
        "judge_collisions": m["judge_collisions"],
        "min_clearance_mm": round(1e3 * m["min_clearance_m"], 4),
        "master_force_max_n": round(m["master_force_max_n"], 6),
        "master_force_rms_n": round(m["master_force_rms_n"], 6),
        "repulsive_peak_n": round(x["repulsive_peak_n"], 6),
        "guiding_peak_n": round(x["guiding_peak_n"], 6),
        "guiding_impulse_ratio": round(x["guiding_impulse_ratio"], 6),
        "replay_error_n": x["replay_error_n"],
        "step_time_median_us": round(m["step_time_us"]["median"], 2),
    }


def _stats(values: list) -> tuple[float | None, float | None, float | None]:
    v = [x for x in values if x is not None]
    if not v:
        return None, None, None
    return float(np.mean(v)), float(np.min(v)), float(np.max(v))


def _r(x: float | None, nd: int = 4) -> float | None:
    return None if x is None else round(x, nd)


def summarise(episodes: list[dict]) -> list[dict]:
    """One row per (case, mode) over seeds, with the paired per-seed comparison of the
    two modes on the ``apf-guided`` row of offset cases."""
    groups: dict[tuple[str, str], list[dict]] = {}
    for e in episodes:
        groups.setdefault((e["case"], e["mode"]), []).append(e)
    rows = []
    for (case, mode), group in groups.items():
        osc = _stats([e["distance_oscillations"] for e in group])
        ttg = _stats([e["time_to_goal_s"] for e in group])
        jerk = _stats([e["jerk_rms"] for e in group])
        dmin = _stats([e["min_fixture_distance_mm"] for e in group])
        row = {
            "case": case,
            "intent_offset_mm": group[0]["intent_offset_mm"],
            "guiding_gain": group[0]["guiding_gain"],
            "mode": mode,
            "n_seeds": len(group),
            "oscillations_mean": _r(osc[0], 3),
            "oscillations_min": osc[1],
            "oscillations_max": osc[2],
            "goal_reached": sum(bool(e["goal_reached"]) for e in group),
            "time_to_goal_s_mean": _r(ttg[0]),
            "time_to_goal_s_min": _r(ttg[1]),
            "time_to_goal_s_max": _r(ttg[2]),
            "jerk_rms_mean": _r(jerk[0], 3),
            "jerk_rms_min": _r(jerk[1], 3),
            "jerk_rms_max": _r(jerk[2], 3),
            "min_fixture_distance_mm_min": _r(dmin[1], 3),
            "min_fixture_distance_mm_mean": _r(dmin[0], 3),
            "max_penetration_mm": max(e["max_penetration_mm"] for e in group),
            "judge_collisions": sum(e["judge_collisions"] for e in group),
            "master_force_max_n_mean": _r(float(np.mean([e["master_force_max_n"] for e in group]))),
            "guiding_peak_n_mean": _r(float(np.mean([e["guiding_peak_n"] for e in group]))),
            "guiding_impulse_ratio_mean": _r(
                float(np.mean([e["guiding_impulse_ratio"] for e in group]))
            ),
        }
        row.update(dict.fromkeys(CSV_FIELDS[-6:]))
        rows.append(row)
    for row in rows:
        if row["mode"] != "apf-guided" or (row["case"], "apf") not in groups:
            continue
        base = {e["seed"]: e for e in groups[(row["case"], "apf")]}
        pairs = [(base[e["seed"]], e) for e in groups[(row["case"], "apf-guided")]]
        reached = [(a, b) for a, b in pairs if a["goal_reached"] and b["goal_reached"]]
        row.update(
            paired_fewer_oscillations=sum(
                b["distance_oscillations"] < a["distance_oscillations"] for a, b in pairs
            ),
            paired_equal_oscillations=sum(
                b["distance_oscillations"] == a["distance_oscillations"] for a, b in pairs
            ),
            paired_earlier=sum(b["time_to_goal_s"] < a["time_to_goal_s"] for a, b in reached),
            paired_lower_jerk=sum(b["jerk_rms"] < a["jerk_rms"] for a, b in pairs),
            paired_dt_goal_s_mean=_r(
                float(np.mean([b["time_to_goal_s"] - a["time_to_goal_s"] for a, b in reached]))
                if reached
                else None
            ),
            paired_djerk_mean=_r(
                float(np.mean([b["jerk_rms"] - a["jerk_rms"] for a, b in pairs])), 3
            ),
        )
    return rows


def write_csv(path: Path, rows: list[dict], fields: tuple[str, ...]) -> None:
    """Write ``rows`` with the columns ``fields`` (None as an empty cell)."""
    with path.open("w", newline="", encoding="utf-8") as fh:
        writer = csv.DictWriter(fh, fieldnames=fields, lineterminator="\n")
        writer.writeheader()
        writer.writerows([{k: ("" if r[k] is None else r[k]) for k in fields} for r in rows])


# --- markdown ---------------------------------------------------------------------------


def _span(row: dict, key: str, fmt: str) -> str:
    mean, lo, hi = row[f"{key}_mean"], row[f"{key}_min"], row[f"{key}_max"]
    if mean is None:
        return "-"
    return f"{mean:{fmt}} ({lo:{fmt}}-{hi:{fmt}})"


def _offset_label(mm: float) -> str:
    if mm == 0:
        return "0 (the scenario)"
    return f"{mm:+g} mm"


def write_markdown(path: Path, rows: list[dict], config: dict, reading: str) -> None:
    """results.md: set-up, the claim table, the paired comparison, the gain sweep."""
    n = len(config["seeds"])
    lines = [
        "# The paper's manipulations: repulsive only vs repulsive + guiding",
        "",
        "Written by `comparisons/paper_manipulations.py` (its docstring has the design).",
        f"Scene `scenarios/paper_manipulations.toml`: {config['scene']}",
        f"{n} seeds ({config['seeds'][0]}-{config['seeds'][-1]}: hand force noise "
        f"{config['noise_n']:g} N, tremor {1e3 * config['tremor_m']:g} mm, marking noise); "
        "every number is the mean over seeds with (min-max). Oscillations: approach-retreat "
        "cycles of the arm-to-fixture distance below d_th, reversals > 1 mm "
        "(`distance_oscillations`); jerk: RMS of the tip's third derivative at 10 ms "
        "[m/s^3]; guiding impulse: the integral of |F_g| over the integral of |F_r| at the "
        "tip (replayed).",
        "",
        "## Repulsive only vs repulsive + guiding, by the height of the hand's intent",
        "",
        "Intent height: the hand's straight line from start to goal, relative to the "
        "organ's top (0: along the top, 4.5 mm inside the fixture; -10 mm: through the "
        "organ; +10 mm: 5.5 mm above the fixture).",
        "",
        "| intent | mode | oscillations | time to goal [s] | jerk RMS [m/s^3] | "
        "min distance [mm] | max master force [N] | guiding peak [N] | guiding impulse | "
        "collisions |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    offsets = [r for r in rows if r["case"].startswith("offset")]
    for r in sorted(offsets, key=lambda r: (r["intent_offset_mm"], MODES.index(r["mode"]))):
        reached = "" if r["goal_reached"] == r["n_seeds"] else f" [{r['goal_reached']}/{n}]"
        lines.append(
            f"| {_offset_label(r['intent_offset_mm'])} | {r['mode']} | "
            f"{_span(r, 'oscillations', '.1f')} | {_span(r, 'time_to_goal_s', '.2f')}{reached} | "
            f"{_span(r, 'jerk_rms', '.1f')} | {r['min_fixture_distance_mm_min']:.1f} | "
            f"{r['master_force_max_n_mean']:.2f} | {r['guiding_peak_n_mean']:.2f} | "
            f"{r['guiding_impulse_ratio_mean']:.2f} | {r['judge_collisions']} |"
        )
    lines += [
        "",
        "## Paired by seed: repulsive + guiding against repulsive only",
        "",
        f"Seeds (of {n}) where the guided manipulation had fewer (equal) oscillations, "
        "reached the goal earlier, had a lower jerk; mean differences guided - repulsive.",
        "",
        "| intent | fewer (equal) oscillations | earlier at goal | mean dt to goal [s] | "
        "lower jerk | mean d jerk [m/s^3] |",
        "|---|---|---|---|---|---|",
    ]
    for r in sorted(offsets, key=lambda r: r["intent_offset_mm"]):
        if r["mode"] != "apf-guided":
            continue
        dt = "-" if r["paired_dt_goal_s_mean"] is None else f"{r['paired_dt_goal_s_mean']:+.3f}"
        lines.append(
            f"| {_offset_label(r['intent_offset_mm'])} | {r['paired_fewer_oscillations']} "
            f"({r['paired_equal_oscillations']}) | {r['paired_earlier']} | {dt} | "
            f"{r['paired_lower_jerk']} | {r['paired_djerk_mean']:+.2f} |"
        )
    gains = sorted(
        [r for r in rows if r["case"].startswith("gain")]
        + [r for r in offsets if r["intent_offset_mm"] == 0],
        key=lambda r: (r["mode"] != "apf", r["guiding_gain"]),
    )
    lines += [
        "",
        "## Guiding gain (intent 0)",
        "",
        f"The scenario uses {config['gain']:g} N m s; 2e-3 is paper_box.toml's value.",
        "",
        "| mode | guiding gain [N m s] | oscillations | time to goal [s] | jerk RMS [m/s^3] | "
        "min distance [mm] | max master force [N] | guiding peak [N] | guiding impulse |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in gains:
        lines.append(
            f"| {r['mode']} | {r['guiding_gain']:g} | {_span(r, 'oscillations', '.1f')} | "
            f"{_span(r, 'time_to_goal_s', '.2f')} | {_span(r, 'jerk_rms', '.1f')} | "
            f"{r['min_fixture_distance_mm_min']:.1f} | {r['master_force_max_n_mean']:.2f} | "
            f"{r['guiding_peak_n_mean']:.2f} | {r['guiding_impulse_ratio_mean']:.2f} |"
        )
    lines += [
        "",
        "## Figures",
        "",
        "- `fig12_trajectory.png` (cf. Fig. 12): the tip in the plane of the manipulation, "
        "every seed, seed 0 bold with the hand's reference dotted.",
        "- `fig13_force.png` (cf. Fig. 13): force at the tip against time, seed 0: the "
        "repulsive and guiding parts and the master force.",
        "- `fig14_distance.png` (cf. Fig. 14): minimum arm-to-fixture distance against time.",
        "- `trajectories_by_intent.png`: seed 0 at every intent height; "
        "`claim_metrics.png`: the claim's numbers against intent height and guiding gain.",
        "",
        "## Reading",
        "",
        reading,
        "",
    ]
    path.write_text("\n".join(lines), encoding="utf-8")


def _row(rows: list[dict], offset_mm: float, mode: str) -> dict | None:
    for r in rows:
        if r["case"].startswith("offset") and (r["intent_offset_mm"], r["mode"]) == (
            offset_mm,
            mode,
        ):
            return r
    return None


def _verdict(g: dict, n: int) -> str:
    """How the paired numbers bear on 'smoother and more rapid'."""
    faster = g["paired_earlier"] == n
    smoother = g["paired_lower_jerk"] == n
    fewer = g["paired_fewer_oscillations"]
    if faster and smoother and fewer == n:
        return "confirmed on every seed (fewer oscillations, earlier, lower jerk)"
    parts = []
    parts.append(f"earlier on {g['paired_earlier']}/{n} seeds")
    parts.append(f"lower jerk on {g['paired_lower_jerk']}/{n}")
    parts.append(f"fewer oscillations on {fewer}/{n} (equal on {g['paired_equal_oscillations']})")
    return ", ".join(parts)


def reading_of(rows: list[dict], config: dict) -> str:
    """One paragraph saying what the numbers show; every number is computed from them."""
    n = len(config["seeds"])
    s = []
    a, g = _row(rows, 0.0, "apf"), _row(rows, 0.0, "apf-guided")
    if a is None or g is None:
        return "The run has no intent-0 case."
    s.append(
        f"With the hand moving along the organ's top (intent 0), repulsion alone gave "
        f"{a['oscillations_mean']:.1f} oscillations, {a['time_to_goal_s_mean']:.2f} s to the "
        f"goal and a jerk RMS of {a['jerk_rms_mean']:.1f} m/s^3 (mean of {n} seeds); with the "
        f"guiding force {g['oscillations_mean']:.1f}, {g['time_to_goal_s_mean']:.2f} s and "
        f"{g['jerk_rms_mean']:.1f} m/s^3: the paper's 'smoother and more rapid' is "
        f"{_verdict(g, n)}."
    )
    s.append(
        f"The guiding force does act: it peaks at {g['guiding_peak_n_mean']:.1f} N at the "
        f"tip and its impulse is {g['guiding_impulse_ratio_mean']:.2f} of the repulsive one; "
        f"it also keeps the tip farther off (closest {g['min_fixture_distance_mm_min']:.1f} "
        f"mm against {a['min_fixture_distance_mm_min']:.1f} mm) with a smaller peak master "
        f"force ({g['master_force_max_n_mean']:.1f} N against "
        f"{a['master_force_max_n_mean']:.1f} N), because it turns the approach into a slide "
        "before the repulsion has to stop it."
    )
    lo = min(config["offsets_m"]) * 1e3
    hi = max(config["offsets_m"]) * 1e3
    if lo < 0 < hi:
        al, gl = _row(rows, lo, "apf"), _row(rows, lo, "apf-guided")
        ah, gh = _row(rows, hi, "apf"), _row(rows, hi, "apf-guided")
        s.append(
            "How much the guiding force helps depends on how hard the hand pushes into the "
            f"fixture: with the intent {abs(lo):g} mm lower (through the organ) repulsion "
            f"alone bounces the hand hard (peak master force {al['master_force_max_n_mean']:.1f}"
            f" N, jerk {al['jerk_rms_mean']:.1f} m/s^3, {al['oscillations_mean']:.1f} "
            f"oscillations, {al['time_to_goal_s_mean']:.2f} s) and the guiding force removes "
            f"most of it ({gl['master_force_max_n_mean']:.1f} N, {gl['jerk_rms_mean']:.1f} "
            f"m/s^3, {gl['oscillations_mean']:.1f}, {gl['time_to_goal_s_mean']:.2f} s); with "
            f"it {hi:g} mm higher, above the fixture, the two differ little (jerk "
            f"{ah['jerk_rms_mean']:.1f} vs {gh['jerk_rms_mean']:.1f} m/s^3, "
            f"{ah['time_to_goal_s_mean']:.2f} vs {gh['time_to_goal_s_mean']:.2f} s)."
        )
    sweep = sorted(
        (r for r in rows if r["mode"] == "apf-guided" and r["intent_offset_mm"] == 0),
        key=lambda r: r["guiding_gain"],
    )
    if len(sweep) > 1:
        low = sweep[0]
        s.append(
            f"The gain matters: at {low['guiding_gain']:g} N m s (paper_box's value) the "
            f"guiding force peaks at {low['guiding_peak_n_mean']:.2f} N and the result is "
            f"close to repulsion alone ({low['time_to_goal_s_mean']:.2f} s, jerk "
            f"{low['jerk_rms_mean']:.1f} m/s^3); up to {sweep[-1]['guiding_gain']:g} every "
            f"step up is faster ({sweep[-1]['time_to_goal_s_mean']:.2f} s at the largest)."
            if all(
                b["time_to_goal_s_mean"] < a_["time_to_goal_s_mean"]
                for a_, b in itertools.pairwise(sweep)
            )
            else f"The gain matters: at {low['guiding_gain']:g} N m s (paper_box's value) "
            f"the guiding force peaks at {low['guiding_peak_n_mean']:.2f} N; time to goal "
            "over the sweep: "
            + ", ".join(f"{r['guiding_gain']:g}: {r['time_to_goal_s_mean']:.2f} s" for r in sweep)
            + "."
        )
    smooth = min(r["oscillations_min"] for r in rows if r["case"].startswith("offset"))
    s.append(
        "Where this differs from the paper: the oscillation count never drops to zero and "
        "separates the modes by about one, because at d_th = 10 cm even the smoothest pass "
        f"here counts {smooth:g} (the distance dips at the fixture's near and far top "
        "edges); the shaking the paper describes shows in the jerk, the hand's excursions "
        "(fig12, dotted) and the master force peaks (fig13) more than in the count. The hand "
        "is a simulated mass-spring-damper driven along a fixed straight line, not a surgeon "
        "on an Omega 7 who adapts, so the numbers say what the two force laws do to one "
        "reproducible hand, and only for a guiding gain chosen large enough (the sweep)."
    )
    return " ".join(s)


# --- plots ------------------------------------------------------------------------------


def _outline(points: np.ndarray) -> np.ndarray:
    """Closed 2-D convex outline of ``points`` (N, 2)."""
    from scipy.spatial import ConvexHull as Hull2D

    v = points[Hull2D(points).vertices]
    return np.vstack([v, v[:1]])


def _plot_scene(ax, scenario: Scenario, fixture_vertices: np.ndarray) -> None:
    i, j = PLANE
    rng = np.random.default_rng(0)
    fx = 1e3 * _outline(fixture_vertices[:, [i, j]])
    ax.fill(fx[:, 0], fx[:, 1], color="tab:blue", alpha=0.15, lw=0, label="fixture (seed 0)")
    ax.plot(fx[:, 0], fx[:, 1], color="tab:blue", lw=0.8)
    for organ in scenario.organs:
        pts = organ.shape.sample_surface(600, rng)[:, [i, j]]
        ol = 1e3 * _outline(pts)
        ax.fill(ol[:, 0], ol[:, 1], color="tab:green", alpha=0.35, lw=0, label="organ")
    goals = np.array([g.position_m for g in scenario.operator.goals])
    ax.plot(1e3 * goals[0, i], 1e3 * goals[0, j], "o", color="k", ms=6, label="start")
    ax.plot(1e3 * goals[-1, i], 1e3 * goals[-1, j], "*", color="tab:orange", ms=14, label="goal")


def _series(outcomes: list[EpisodeOutcome], tag: str, mode: str) -> list[tuple[int, dict]]:
    return [
        (o.job.seed, o.extra["series"])
        for o in outcomes
        if o.job.tag == tag and o.job.controller == mode
    ]


def _axis_names() -> tuple[str, str]:
    return "xyz"[PLANE[0]], "xyz"[PLANE[1]]


def plot_fig12(path: Path, outcomes: list[EpisodeOutcome], variants: dict, tag: str) -> Path:
    """Tip trajectories, one panel per mode (cf. the paper's Figure 12)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    i, j = PLANE
    an, bn = _axis_names()
    fig, axes = plt.subplots(1, 2, figsize=(13, 4.8), sharex=True, sharey=True)
    for ax, mode in zip(axes, MODES, strict=True):
        plotted = _series(outcomes, tag, mode)
        seed0 = next((x for sd, x in plotted if sd == PLOT_SEED), plotted[0][1])
        vertices = next(
            o.extra["fixture_vertices"]
            for o in outcomes
            if o.job.tag == tag and o.job.controller == mode
        )
        _plot_scene(ax, variants[tag], vertices)
        for _, x in plotted:
            ax.plot(1e3 * x["tip"][:, i], 1e3 * x["tip"][:, j], color="0.6", lw=0.6)
        ref = 1e3 * seed0["tip_reference"]
        ax.plot(ref[:, i], ref[:, j], ":", color=MODE_COLOURS[mode], lw=1.0, label="hand (seed 0)")
        tip = 1e3 * seed0["tip"]
        ax.plot(tip[:, i], tip[:, j], color=MODE_COLOURS[mode], lw=1.8, label="tip (seed 0)")
        ax.plot([], [], color="0.6", lw=0.6, label=f"tip, {len(plotted)} seeds")
        ax.set_title(MODE_LABELS[mode])
        ax.set_xlabel(f"{an} [mm]")
        ax.set_aspect("equal", adjustable="box")
        ax.grid(alpha=0.3)
    axes[0].set_ylabel(f"{bn} [mm]")
    axes[1].legend(fontsize=7, loc="upper right", ncol=2)
    fig.suptitle(
        "Tip trajectories in the plane of the manipulation (cf. paper Fig. 12), "
        f"d_th = {variants[tag].threshold_m * 100:g} cm"
    )
    return _save(fig, path)


def plot_fig13(path: Path, outcomes: list[EpisodeOutcome], tag: str) -> Path:
    """Force at the tip against time for seed 0, one panel per mode (cf. Figure 13)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(13, 4.2), sharey=True)
    for ax, mode in zip(axes, MODES, strict=True):
        x = next(v for sd, v in _series(outcomes, tag, mode) if sd == PLOT_SEED)
        t = x["t"]
        ax.plot(t, np.linalg.norm(x["master"], axis=1), color="k", lw=1.6, label="|F| master")
        ax.plot(t, np.linalg.norm(x["repulsive"], axis=1), color="tab:red", lw=1.0,
                ls="--", label="|F_r / k| repulsive")  # fmt: skip
        ax.plot(t, np.linalg.norm(x["guiding"], axis=1), color="tab:blue", lw=1.0,
                label="|F_g / k| guiding")  # fmt: skip
        ax.set_title(MODE_LABELS[mode])
        ax.set_xlabel("t [s]")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    axes[0].set_ylabel("force at the tip [N]")
    fig.suptitle(f"Virtual force at the tip, seed {PLOT_SEED} (cf. paper Fig. 13)")
    return _save(fig, path)


def plot_fig14(path: Path, outcomes: list[EpisodeOutcome], variants: dict, tag: str) -> Path:
    """Minimum arm-to-fixture distance against time, one panel per mode (cf. Figure 14)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    d_th = variants[tag].threshold_m
    fig, axes = plt.subplots(1, 2, figsize=(13, 4.2), sharey=True)
    for ax, mode in zip(axes, MODES, strict=True):
        plotted = _series(outcomes, tag, mode)
        for sd, x in plotted:
            d = np.where(np.isfinite(x["fixture_distance"]), 1e3 * x["fixture_distance"], np.nan)
            if sd == PLOT_SEED:
                ax.plot(x["t"], d, color=MODE_COLOURS[mode], lw=1.8, label=f"seed {sd}", zorder=3)
            else:
                ax.plot(x["t"], d, color="0.6", lw=0.6)
        ax.plot([], [], color="0.6", lw=0.6, label="other seeds")
        ax.axhline(1e3 * d_th, color="k", ls=":", lw=0.8, label="d_th")
        ax.set_title(MODE_LABELS[mode])
        ax.set_xlabel("t [s]")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, loc="lower right")
    axes[0].set_ylabel("min distance arm - fixture [mm]")
    fig.suptitle("Minimum distance to the fixture during the manipulation (cf. paper Fig. 14)")
    return _save(fig, path)


def plot_by_intent(path: Path, outcomes: list[EpisodeOutcome], variants: dict, cases) -> Path:
    """Seed 0's trajectory at every intent height: rows = modes, columns = heights."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    i, j = PLANE
    an, bn = _axis_names()
    tags = sorted((t for t in cases if t.startswith("offset")), key=lambda t: cases[t][0])
    fig, axes = plt.subplots(
        2, len(tags), figsize=(5.2 * len(tags), 7), sharex=True, sharey=True, squeeze=False
    )
    for c, tag in enumerate(tags):
        for r, mode in enumerate(MODES):
            ax = axes[r, c]
            x = next(v for sd, v in _series(outcomes, tag, mode) if sd == PLOT_SEED)
            vertices = next(
                o.extra["fixture_vertices"]
                for o in outcomes
                if o.job.tag == tag and o.job.controller == mode
            )
            _plot_scene(ax, variants[tag], vertices)
            ref, tip = 1e3 * x["tip_reference"], 1e3 * x["tip"]
            ax.plot(ref[:, i], ref[:, j], ":", color=MODE_COLOURS[mode], lw=1.0, label="hand")
            ax.plot(tip[:, i], tip[:, j], color=MODE_COLOURS[mode], lw=1.6, label="tip")
            ax.set_title(f"{mode}, intent {1e3 * cases[tag][0]:+g} mm", fontsize=10)
            ax.set_aspect("equal", adjustable="box")
            ax.grid(alpha=0.3)
            if r == 1:
                ax.set_xlabel(f"{an} [mm]")
            if c == 0:
                ax.set_ylabel(f"{bn} [mm]")
    axes[0, -1].legend(fontsize=7, loc="upper right")
    fig.suptitle(f"Seed {PLOT_SEED}: the hand's intent line lower (through the organ) to higher")
    return _save(fig, path)


def plot_claim(path: Path, rows: list[dict]) -> Path:
    """Oscillations, time to goal and jerk against intent height (top) and guiding gain
    (bottom): mean over seeds with the min-max range."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    metrics = (
        ("oscillations", "distance oscillations"),
        ("time_to_goal_s", "time to goal [s]"),
        ("jerk_rms", "jerk RMS [m/s^3]"),
    )
    fig, axes = plt.subplots(2, 3, figsize=(14, 7.5))
    offsets = [r for r in rows if r["case"].startswith("offset")]
    for col, (key, label) in enumerate(metrics):
        ax = axes[0, col]
        for mode in MODES:
            sel = sorted(
                (r for r in offsets if r["mode"] == mode), key=lambda r: r["intent_offset_mm"]
            )
            x = [r["intent_offset_mm"] for r in sel]
            y = np.array([r[f"{key}_mean"] for r in sel], dtype=float)
            lo = np.array([r[f"{key}_min"] for r in sel], dtype=float)
            hi = np.array([r[f"{key}_max"] for r in sel], dtype=float)
            ax.errorbar(x, y, yerr=np.vstack([y - lo, hi - y]), fmt="o-", capsize=4,
                        color=MODE_COLOURS[mode], label=MODE_LABELS[mode])  # fmt: skip
        ax.set_xlabel("intent height vs the organ's top [mm]")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
        ax = axes[1, col]
        guided = sorted(
            (r for r in rows if r["mode"] == "apf-guided" and r["intent_offset_mm"] == 0),
            key=lambda r: r["guiding_gain"],
        )
        base = next(r for r in offsets if r["mode"] == "apf" and r["intent_offset_mm"] == 0)
        x = [r["guiding_gain"] for r in guided]
        y = np.array([r[f"{key}_mean"] for r in guided], dtype=float)
        lo = np.array([r[f"{key}_min"] for r in guided], dtype=float)
        hi = np.array([r[f"{key}_max"] for r in guided], dtype=float)
        ax.errorbar(x, y, yerr=np.vstack([y - lo, hi - y]), fmt="o-", capsize=4,
                    color=MODE_COLOURS["apf-guided"], label="repulsive + guiding")  # fmt: skip
        ax.axhline(base[f"{key}_mean"], color=MODE_COLOURS["apf"], ls="--",
                   label="repulsive only (no gain)")  # fmt: skip
        ax.set_xscale("log")
        # Ticks at the gains run, in plain numbers: log-axis minor labels overlap here.
        ax.set_xticks(x)
        ax.set_xticklabels([f"{g:g}" for g in x])
        ax.minorticks_off()
        ax.set_xlabel("guiding gain gamma [N m s] (intent 0)")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=8)
    axes[1, 0].legend(fontsize=8)
    fig.suptitle("The paper's claim in numbers: mean over seeds, bars = min-max")
    return _save(fig, path)


def _save(fig, path: Path) -> Path:
    import matplotlib.pyplot as plt

    fig.tight_layout()
    fig.savefig(path, dpi=110, bbox_inches="tight")  # nothing clipped at the edges
    plt.close(fig)
    return path


# --- main -------------------------------------------------------------------------------


def main(out_dir: Path | None = None, quick: bool = False, seeds: int | None = None) -> dict:
    """Run both manipulations over seeds, intent heights and guiding gains; write the
    tables and figures.

    Args:
        out_dir: Output folder (default ``comparisons/results/paper_manipulations``).
        quick: 2 seeds, intent 0 only, no gain sweep (a few seconds).
        seeds: Number of seeds (0..seeds-1) instead of the default 10.

    Returns:
        ``{"rows": aggregated rows (results.csv), "episodes": per-episode rows
        (episodes.csv), "paths": {name: Path}, "config": the grid}``.
    """
    out = Path(out_dir) if out_dir is not None else DEFAULT_OUT
    out.mkdir(parents=True, exist_ok=True)
    scenario = load_scenario(SCENARIO_PATH)
    config = {"seeds": SEEDS, "offsets_m": INTENT_OFFSETS_M, "gains": GUIDING_GAINS}
    if quick:
        config.update(QUICK)
    if seeds is not None:
        config["seeds"] = tuple(range(seeds))
    params = scenario.operator.params
    config.update(
        scene=scenario.description,
        gain=scenario_gain(scenario),
        noise_n=params.noise_force_n,
        tremor_m=params.tremor_amplitude_m,
    )
    jobs, cases = make_jobs(scenario, config)
    variants = {}
    for job in jobs:
        if job.controller == "apf":
            variants.setdefault(job.tag, job.scenario)
    outcomes = run_batch(jobs, processes=PROCESSES, desc="paper manipulations")
    outcomes.sort(key=lambda o: (o.job.tag, o.job.controller, o.job.seed))
    episodes = [episode_row(o, cases) for o in outcomes]
    rows = summarise(episodes)
    rows.sort(key=lambda r: (r["case"], r["mode"]))
    reading = reading_of(rows, config)
    paths = {
        "csv": out / "results.csv",
        "episodes_csv": out / "episodes.csv",
        "md": out / "results.md",
    }
    write_csv(paths["csv"], rows, CSV_FIELDS)
    write_csv(paths["episodes_csv"], episodes, EPISODE_FIELDS)
    write_markdown(paths["md"], rows, config, reading)
    tag0 = next(t for t, (dz, _) in cases.items() if t.startswith("offset") and dz == 0.0)
    paths["fig12"] = plot_fig12(out / "fig12_trajectory.png", outcomes, variants, tag0)
    paths["fig13"] = plot_fig13(out / "fig13_force.png", outcomes, tag0)
    paths["fig14"] = plot_fig14(out / "fig14_distance.png", outcomes, variants, tag0)
    paths["by_intent"] = plot_by_intent(
        out / "trajectories_by_intent.png", outcomes, variants, cases
    )
    paths["claim"] = plot_claim(out / "claim_metrics.png", rows)
    return {"rows": rows, "episodes": episodes, "paths": paths, "config": config}


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=None, help=f"default: {DEFAULT_OUT}")
    parser.add_argument("--quick", action="store_true", help="2 seeds, intent 0 only")
    parser.add_argument("--seeds", type=int, default=None, help="number of seeds (default 10)")
    args = parser.parse_args()
    t0 = time.perf_counter()
    result = main(args.out, quick=args.quick, seeds=args.seeds)
    print(f"{len(result['episodes'])} episodes in {time.perf_counter() - t0:.1f} s")
    for name, path in result["paths"].items():
        print(f"  {name}: {path}")
