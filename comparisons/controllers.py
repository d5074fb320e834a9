"""Every controller on every shipped scenario: safety, task, smoothness, haptics, cost.

The paper's APF controller (``apf``, ``apf-guided``) and the library's alternatives (the
QP filter on the whole arm ``qp``, on the shaft only ``qp-tip``, with a haptic proxy
``qp-haptic``, and the same task in placo's solver ``placo``) run on each scenario of
``scenarios/`` with 10 seeds, judged by MuJoCo (never by the controller itself):

- safety: judge collisions with protected organs (contact events, whole arm), fixture
  penetration (whole arm), minimum clearance to the organs, lateral RCM error;
- task: goal reached, time to goal, path length of the tip;
- smoothness: tip jerk RMS (10 ms samples), distance oscillations below d_th;
- haptics: the force rendered on the master (max, RMS; 0 for the pure filters);
- cost: ``Controller.step`` wall time per cycle (median, p99) [us].

Design choices (and why):

- Seeds change the marking noise of every marked fixture and, where the scenario has
  them, the hand's force noise and tremor (stomach, paper_manipulations); scenarios
  without hand noise differ between seeds only by their fixtures.
- A pool of 2 processes (the machine has 2 cores) runs the jobs (scenario, controller,
  seed) in a fixed order with ``imap``; outcomes are sorted by (scenario, controller,
  seed). Timing columns measure the machine while the other process runs, so they are
  a little higher than ``vfix bench controller`` and change between runs; everything
  else is deterministic, and the script checks it by rerunning a few episodes in this
  process and comparing every non-timing metric.
- Aggregation over seeds: collisions summed (and the number of episodes with any),
  penetration / RCM error worst case, clearance minimum, time to goal mean over the
  seeds that reached the goal, jerk median (its tail is long), the rest means; step
  time: median over episodes of the per-episode median and p99. The headline table
  aggregates over every scenario and seed; its time to goal is the mean over the
  (scenario, seed) episodes every controller finished, so no controller is favoured by
  skipping the hard ones.

Run ``python comparisons/controllers.py`` (about 10 min on 2 idle cores; ``--seeds N`` for
fewer) or ``--quick`` (one scenario, one seed). Results go to
``comparisons/results/controllers/``: ``results.md``, ``results.csv`` (per scenario and
controller, plus ``all`` rows), ``episodes.csv`` (one row per episode),
``trajectory_<scenario>.png``, ``distribution_time_to_goal.png``,
``distribution_min_clearance.png``, ``step_time.png``. The markdown and its reading are
written by ``controllers_report.py``, the figures by ``controllers_plots.py``.
"""

from __future__ import annotations

import itertools
import sys
import time
from pathlib import Path

from vfix.control import CONTROLLER_NAMES
from vfix.scenarios import shipped_scenarios
from vfix.sim.batch import EpisodeJob, EpisodeOutcome, non_timing, run_batch, run_job
from vfix.sim.results import EpisodeResult

# The helper modules sit next to this script (``vfix compare`` loads it by path).
sys.path.insert(0, str(Path(__file__).resolve().parent))
import controllers_plots as plots
import controllers_report as report
from _common import (
    judged_columns,
    judged_summary,
    median_of,
    rounded,
    run_as_script,
    stats,
    write_episode_tables,
)

DEFAULT_OUT = Path(__file__).resolve().parent / "results" / "controllers"
SEEDS = tuple(range(10))
PLOT_SEED = 0
PROCESSES = 2
TRACE_STRIDE = 10  # overlay trajectories keep every 10th cycle (10 ms)
QUICK = {"scenarios": ("paper_manipulations",), "seeds": (0,)}

EPISODE_FIELDS = (
    "scenario",
    "controller",
    "seed",
    "judge_collisions",
    "judge_collision_cycles",
    "max_penetration_mm",
    "min_clearance_mm",
    "min_fixture_distance_mm",
    "max_rcm_error_mm",
    "goal_reached",
    "time_to_goal_s",
    "final_tip_error_mm",
    "path_length_m",
    "jerk_rms",
    "distance_oscillations",
    "master_force_max_n",
    "master_force_rms_n",
    "step_time_median_us",
    "step_time_p99_us",
    "step_time_max_us",
    "episode_wall_s",
)
CSV_FIELDS = (
    "scenario",
    "controller",
    "episodes",
    "collision_episodes",
    "judge_collisions",
    "max_penetration_mm",
    "min_clearance_mm",
    "max_rcm_error_mm",
    "goals_reached",
    "time_to_goal_s_mean",
    "time_to_goal_s_common_mean",
    "common_episodes",
    "path_length_m_mean",
    "jerk_rms_median",
    "oscillations_mean",
    "master_force_max_n_mean",
    "master_force_rms_n_mean",
    "step_time_median_us",
    "step_time_p99_us",
    "step_time_p99_max_us",
)
#: Columns of results.csv / episodes.csv that measure the machine (differ between runs).
TIMING_FIELDS = (
    "step_time_median_us",
    "step_time_p99_us",
    "step_time_p99_max_us",
    "step_time_max_us",
    "episode_wall_s",
)


def trace(result: EpisodeResult) -> dict | None:
    """Worker-side extract for the overlays: the thinned tip path and the fixtures of
    the plotted seed (None for the other seeds).
    """
    if result.seed != PLOT_SEED:
        return None
    return {
        "tip": result.log.tip[::TRACE_STRIDE].copy(),
        "fixtures": [f.vertices.copy() for f in result.fixtures],
    }


def make_jobs(scenarios: list[Path], seeds: tuple[int, ...]) -> list[EpisodeJob]:
    """(scenario, controller, seed) jobs, in that nested order."""
    return [
        EpisodeJob(str(path), controller, seed, tag=path.stem, post=trace)
        for path, controller, seed in itertools.product(scenarios, CONTROLLER_NAMES, seeds)
    ]


def episode_row(o: EpisodeOutcome) -> dict:
    """One CSV row per episode."""
    m = o.metrics
    return {
        **judged_columns(o, "controller", o.job.controller),
        "judge_collision_cycles": m["judge_collision_cycles"],
        "time_to_goal_s": m["time_to_goal_s"],
        "path_length_m": round(m["path_length_m"], 6),
        "jerk_rms": round(m["jerk_rms"], 6),
        "distance_oscillations": m["distance_oscillations"],
        "master_force_max_n": round(m["master_force_max_n"], 6),
        "master_force_rms_n": round(m["master_force_rms_n"], 6),
        "step_time_median_us": round(m["step_time_us"]["median"], 2),
        "step_time_p99_us": round(m["step_time_us"]["p99"], 2),
        "step_time_max_us": round(m["step_time_us"]["max"], 2),
        "episode_wall_s": round(o.wall_time_s, 3),
    }


def aggregate(group: list[dict], common: set[tuple[str, int]]) -> dict:
    """The aggregated numbers of some episodes (see the module docstring)."""
    reached = [e for e in group if e["goal_reached"]]
    in_common = [e for e in group if (e["scenario"], e["seed"]) in common]
    return {
        **judged_summary(group),
        "time_to_goal_s_mean": rounded(stats(e["time_to_goal_s"] for e in reached)[0]),
        "time_to_goal_s_common_mean": rounded(stats(e["time_to_goal_s"] for e in in_common)[0]),
        "common_episodes": len(in_common),
        "path_length_m_mean": rounded(stats(e["path_length_m"] for e in group)[0]),
        "jerk_rms_median": median_of(group, "jerk_rms", 3),
        "oscillations_mean": rounded(stats(e["distance_oscillations"] for e in group)[0], 3),
        "master_force_max_n_mean": rounded(stats(e["master_force_max_n"] for e in group)[0]),
        "master_force_rms_n_mean": rounded(stats(e["master_force_rms_n"] for e in group)[0]),
        "step_time_median_us": median_of(group, "step_time_median_us"),
        "step_time_p99_us": median_of(group, "step_time_p99_us"),
        "step_time_p99_max_us": max(e["step_time_p99_us"] for e in group),
    }


def summarise(episodes: list[dict]) -> list[dict]:
    """Rows per (scenario, controller), then ``all`` rows per controller."""
    controllers = sorted({e["controller"] for e in episodes})
    finished: dict[tuple[str, int], set[str]] = {}
    for e in episodes:
        if e["goal_reached"]:
            finished.setdefault((e["scenario"], e["seed"]), set()).add(e["controller"])
    common = {k for k, v in finished.items() if v == set(controllers)}
    groups: dict[tuple[str, str], list[dict]] = {}
    for e in episodes:
        groups.setdefault((e["scenario"], e["controller"]), []).append(e)
    rows = [
        {"scenario": s, "controller": c, **aggregate(g, common)}
        for (s, c), g in sorted(groups.items())
    ]
    for c in controllers:
        group = [e for e in episodes if e["controller"] == c]
        rows.append({"scenario": "all", "controller": c, **aggregate(group, common)})
    return rows


def check_determinism(outcomes: list[EpisodeOutcome], n_reruns: int) -> list[dict]:
    """Rerun ``n_reruns`` episodes (spread over the batch) in this process; per rerun,
    the non-timing metrics that differ from the pool's (empty: identical).
    """
    picks = sorted({round(i * (len(outcomes) - 1) / max(n_reruns - 1, 1)) for i in range(n_reruns)})
    checks = []
    for i in picks:
        first = outcomes[i]
        again = run_job(first.job)
        a, b = non_timing(first.metrics), non_timing(again.metrics)
        diff = sorted(k for k in a if a[k] != b.get(k))
        checks.append(
            {
                "scenario": first.scenario_name,
                "controller": first.job.controller,
                "seed": first.job.seed,
                "differing": diff,
                "values": {k: (a[k], b.get(k)) for k in diff},
            }
        )
    return checks


# --- main -------------------------------------------------------------------------------


def main(out_dir: Path | None = None, quick: bool = False, seeds: int | None = None) -> dict:
    """Run every controller on every shipped scenario over seeds; write tables and plots.

    Args:
        out_dir: Output folder (default ``comparisons/results/controllers``).
        quick: One scenario (paper_manipulations), one seed.
        seeds: Number of seeds (0..seeds-1) instead of the default 10.

    Returns:
        ``{"rows": aggregated rows (results.csv), "episodes": per-episode rows
        (episodes.csv), "determinism": rerun checks, "paths": {name: Path},
        "config": the grid}``.
    """
    out = Path(out_dir) if out_dir is not None else DEFAULT_OUT
    out.mkdir(parents=True, exist_ok=True)
    paths_in = shipped_scenarios()
    config = {"scenarios": tuple(p.stem for p in paths_in), "seeds": SEEDS}
    if quick:
        config.update(QUICK)
    if seeds is not None:
        config["seeds"] = tuple(range(seeds))
    scenarios = [p for p in paths_in if p.stem in config["scenarios"]]
    jobs = make_jobs(scenarios, config["seeds"])
    start = time.perf_counter()
    outcomes = run_batch(jobs, processes=PROCESSES, desc="controllers x scenarios x seeds")
    wall = time.perf_counter() - start
    outcomes.sort(key=lambda o: (o.scenario_name, o.job.controller, o.job.seed))
    checks = check_determinism(outcomes, 1 if quick else 3)
    episodes = [episode_row(o) for o in outcomes]
    rows = summarise(episodes)
    reading = report.reading_of(rows, checks)
    paths = write_episode_tables(out, rows, CSV_FIELDS, episodes, EPISODE_FIELDS)
    report.write_markdown(paths["md"], rows, config, checks, reading, wall, PROCESSES)
    paths.update(plots.plot_all(out, scenarios, outcomes, episodes, config, PLOT_SEED))
    return {
        "rows": rows,
        "episodes": episodes,
        "determinism": checks,
        "paths": paths,
        "config": config,
    }


def _headline_lines(result: dict) -> list[str]:
    """The headline table (printed by the script)."""
    return report.headline_table(result["rows"])


if __name__ == "__main__":
    run_as_script(
        main,
        __doc__,
        DEFAULT_OUT,
        "one scenario, one seed",
        seeds=len(SEEDS),
        before_paths=_headline_lines,
    )
