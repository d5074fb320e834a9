"""The paper's two manipulations: repulsive force only vs repulsive + guiding force.

Tang, Cao, Pan (2013), Figures 12-14 (box scene, d_th = 10 cm): with only the repulsive
potential force "the trajectory becomes shaky when it moves close to the surface of the
virtual fixture" (the force bounces the instrument off, it decreases, the hand's inertia
brings the instrument back, again and again); with the assistive guiding force added it
"guided the surgical instrument past the virtual fixture quickly" and "the instrument
movement was much smoother and more rapid". This experiment runs both manipulations,
``apf`` (repulsive) and ``apf-guided`` (repulsive + guiding), on
``scenarios/paper_manipulations.toml`` and measures the claim: oscillations of the
instrument's distance to the fixture (approach-retreat cycles below d_th), time to goal
and the tip's jerk RMS, over 10 seeds (the seed sets the hand's force noise and tremor,
and the marking noise of the fixture).

Design choices (and why):

- The fixture. The paper marks "approximately 60 points in four key positions" (its
  Fig. 3b) and builds the hull of "four key points" (Fig. 3c). vfix's box fixtures use
  the 8 corners. The primary case here (``key4``) puts the 4 key positions at the corners
  the instrument can touch from the trocar: the ones whose straight shaft line from the
  trocar stays outside the organ (:func:`touchable_corners`; with the trocar above the
  organ, the 4 corners of its top face; each bottom corner is hidden behind the top face).
  Their hull is a lid a fraction of a millimetre thick over the top face, which covers
  almost none of the organ's surface (results.md has the coverage). ``key8`` (the
  scenario file as shipped: all 8 corners, full coverage) is the variant.
- The scene (``paper_manipulations.toml``): one box organ and its marked fixture, the
  simulated hand (0.5 kg, 60 N/m intent spring, 8 N s/m damping) carrying the tip from
  one side of the organ to the other along a straight line at the height of the organ's
  top, so the tip runs toward the fixture and must pass along it. ``paper_box.toml``
  does not test the claim: there the guiding force peaks at 0.2 N against 3 N of
  repulsion and both modes give about 16 oscillations.
- Gains (the paper gives neither): repulsion 3 N at d_th / 4 (as every shipped scene);
  guiding gain 1e-2 N m s, the value at which the guiding force per m/s of tangential
  speed at d_th / 4 (12 N s/m) exceeds the hand's damping. A sweep over the guiding gain
  (2e-3, the shipped paper_box value, to 2e-2) shows what the choice does.
- How hard the hand pushes decides how much the fixture has to bounce it: the intent
  line is also moved 10 mm down (through the organ) and 10 mm up (above the fixture);
  start and goal move with it and the arm starts at the new start (IK, shaft through the
  trocar).
- The guiding and repulsive forces, and the instrument's own distance to the fixture
  (the paper's Fig. 14 quantity; the judge logs the whole arm's), are not logged; each
  episode is replayed through the controller's own force law on its logged joints and
  commands (``vfix.sim.force_replay.replay_apf_forces``: ``APFController.forces``, the
  shaft inside the body against the fixture by the controller's DistanceEngine). The
  replay reproduces the logged master force exactly (``replay_error_n`` in
  episodes.csv) and the controller's logged distance (``instrument_distance_check_m``),
  and gives the guiding force's peak and impulse and the unsaturated master force.

Run ``python comparisons/paper_manipulations.py`` (2-5 min on 2 cores) or
``--quick`` (a few seconds). Results go to ``comparisons/results/paper_manipulations/``:
``results.md``, ``results.csv`` (the tables' numbers), ``episodes.csv`` (one row per
episode) and the figures (``paper_manipulations_plots``). The simulation is
deterministic for a seed, so a rerun writes the same numbers.
"""

from __future__ import annotations

import dataclasses
import itertools
import logging
import sys
from pathlib import Path

import numpy as np

from vfix.errors import ScenarioError
from vfix.fixtures import coverage
from vfix.robot import RobotModel, solve_tip_ik
from vfix.scenarios import SCENARIO_DIR, Scenario, load_scenario
from vfix.sim.batch import EpisodeJob, run_batch
from vfix.sim.force_replay import replay_apf_forces
from vfix.sim.metrics import count_oscillations
from vfix.sim.operator import Goal
from vfix.sim.results import EpisodeResult

# The helper modules sit next to this script (``vfix compare`` loads it by path).
sys.path.insert(0, str(Path(__file__).resolve().parent))
import paper_manipulations_plots as plots
import paper_manipulations_report as report
from _common import run_as_script, write_episode_tables
from paper_manipulations_fixtures import (
    fixture_facts,
    fixture_variant,
    hull_sizes,
    n_key_positions,
    thinnest_width,
)
from paper_manipulations_tables import (
    CSV_FIELDS,
    EPISODE_FIELDS,
    FIXTURES,
    MODES,
    episode_row,
    summarise,
)

__all__ = ["CSV_FIELDS", "EPISODE_FIELDS", "FIXTURES", "MODES", "QUICK", "main"]

DEFAULT_OUT = Path(__file__).resolve().parent / "results" / "paper_manipulations"
SCENARIO_PATH = SCENARIO_DIR / "paper_manipulations.toml"

SEEDS = tuple(range(10))
INTENT_OFFSETS_M = (-0.010, 0.0, 0.010)
GUIDING_GAINS = (2e-3, 5e-3, 1e-2, 2e-2)
PROCESSES = 2
SERIES_STRIDE = 5  # plotted time series keep every 5th control cycle (5 ms)
QUICK = {"seeds": (0, 1), "offsets_m": (0.0,), "gains": (), "fixtures": ("key4",)}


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


def extract(result: EpisodeResult) -> dict:
    """Worker-side extract: the fixture, force and distance statistics of the replay and
    thinned time series.
    """
    s, log, fixture = result.scenario, result.log, result.fixtures[0]
    r = replay_apf_forces(result)
    rep_n, gui_n = np.linalg.norm(r.repulsive_n, axis=1), np.linalg.norm(r.guiding_n, axis=1)
    organ = s.organ(s.fixtures[0].organ).shape
    vfix_log = logging.getLogger("vfix")
    level = vfix_log.level
    vfix_log.setLevel(logging.ERROR)  # the 4-key lid's low coverage is expected: results.md
    try:
        cov = coverage(fixture, organ)
    finally:
        vfix_log.setLevel(level)
    inst = r.instrument_distance_m
    sl = slice(None, None, SERIES_STRIDE)
    return {
        "n_key_positions": n_key_positions(s),
        "fixture_key_points": len(fixture.key_points),
        "fixture_thickness_m": thinnest_width(fixture.vertices, fixture.triangles),
        "key_points_off_surface_m": float(organ.signed_distance(fixture.key_points).max()),
        "coverage": cov.fraction_inside,
        "coverage_worst_outside_m": cov.worst_outside_m,
        "repulsive_peak_n": float(rep_n.max(initial=0.0)),
        "guiding_peak_n": float(gui_n.max(initial=0.0)),
        # Equal time steps: the ratio of the sums is the ratio of the impulses.
        "guiding_impulse_ratio": float(gui_n.sum() / rep_n.sum()) if rep_n.sum() > 0 else 0.0,
        "master_raw_peak_n": float(
            np.linalg.norm(r.repulsive_n + r.guiding_n, axis=1).max(initial=0.0)
        ),
        "max_force_n": r.max_force_n,
        "replay_error_n": float(np.abs(r.master_n - log.force).max(initial=0.0)),
        "min_instrument_distance_m": float(inst.min()),
        "instrument_oscillations": count_oscillations(
            inst, s.threshold_m, s.oscillation_hysteresis_m
        ),
        "instrument_distance_check_m": float(np.abs(inst - log.controller_distance).max()),
        "key_points": np.array(fixture.key_points),
        "fixture_vertices": fixture.vertices.copy(),
        "fixture_triangles": fixture.triangles.copy(),
        "series": {
            "t": log.t[sl].copy(),
            "tip": log.tip[sl].copy(),
            "tip_reference": log.tip_reference[sl].copy(),
            "fixture_distance": log.fixture_distance[sl].copy(),
            "instrument_distance": inst[sl].copy(),
            "master": log.force[sl].copy(),
            "repulsive": r.repulsive_n[sl],
            "guiding": r.guiding_n[sl],
        },
    }


def make_jobs(scenario: Scenario, config: dict) -> tuple[list[EpisodeJob], dict[str, dict]]:
    """The jobs in a fixed order, and case tag -> {fixture, offset_m, gain, scenario}.

    Cases ``<fixture>/offset<mm>mm``: both modes at the scenario's gain; cases
    ``<fixture>/gain<g>``: only ``apf-guided`` at intent offset 0 (``apf`` has no guiding
    gain), for the primary fixture only.
    """
    robot = RobotModel(scenario.robot)
    g0 = scenario_gain(scenario)
    jobs, cases = [], {}
    for fx in config["fixtures"]:
        base = fixture_variant(scenario, fx)
        for dz in config["offsets_m"]:
            tag = f"{fx}/offset{1e3 * dz:+g}mm"
            variant = intent_variant(base, robot, dz)
            cases[tag] = {"fixture": fx, "offset_m": dz, "gain": g0, "scenario": variant}
            for mode, seed in itertools.product(MODES, config["seeds"]):
                jobs.append(EpisodeJob(variant, mode, seed, tag=tag, post=extract))
        if fx != config["fixtures"][0]:
            continue
        for g in config["gains"]:
            if g == g0:  # that case is offset 0
                continue
            tag = f"{fx}/gain{g:g}"
            variant = gain_variant(intent_variant(base, robot, 0.0), g)
            cases[tag] = {"fixture": fx, "offset_m": 0.0, "gain": g, "scenario": variant}
            for seed in config["seeds"]:
                jobs.append(EpisodeJob(variant, "apf-guided", seed, tag=tag, post=extract))
    return jobs, cases


def scene_numbers(scenario: Scenario) -> dict:
    """The organ's size, the trocar's height above it and the pass's length (results.md)."""
    organ = scenario.organ(scenario.fixtures[0].organ).shape
    goals = [g.position_m for g in scenario.operator.goals]
    top = organ.to_base(organ.half_extents)[2]
    return {
        "organ_mm": " x ".join(f"{2e3 * h:g}" for h in organ.half_extents),
        "trocar_above_mm": 1e3 * (scenario.trocar_in_base[2] - top),
        "pass_mm": 1e3 * float(np.linalg.norm(goals[-1] - goals[0])),
    }


# --- main -------------------------------------------------------------------------------


def main(out_dir: Path | None = None, quick: bool = False, seeds: int | None = None) -> dict:
    """Run both manipulations over the fixtures, seeds, intent heights and guiding gains;
    write the tables and figures.

    Args:
        out_dir: Output folder (default ``comparisons/results/paper_manipulations``).
        quick: 2 seeds, the 4-key fixture at intent 0 only, no gain sweep (seconds).
        seeds: Number of seeds (0..seeds-1) instead of the default 10.

    Returns:
        ``{"rows": aggregated rows (results.csv), "episodes": per-episode rows
        (episodes.csv), "paths": {name: Path}, "config": the grid}``.
    """
    out = Path(out_dir) if out_dir is not None else DEFAULT_OUT
    out.mkdir(parents=True, exist_ok=True)
    scenario = load_scenario(SCENARIO_PATH)
    config = {
        "seeds": SEEDS,
        "offsets_m": INTENT_OFFSETS_M,
        "gains": GUIDING_GAINS,
        "fixtures": FIXTURES,
    }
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
        operator=params,
        threshold_m=scenario.threshold_m,
        fixture_def=scenario.fixtures[0],
        trocar_m=scenario.trocar_in_base,
        repulsive_gain=float(scenario.overrides_for("apf")["repulsive_gain"]),
        facts=fixture_facts(scenario, config["fixtures"]),
        **scene_numbers(scenario),
    )
    jobs, cases = make_jobs(scenario, config)
    outcomes = run_batch(jobs, processes=PROCESSES, desc="paper manipulations")
    outcomes.sort(key=lambda o: (o.job.tag, o.job.controller, o.job.seed))
    config["hulls"] = hull_sizes(outcomes, cases)
    episodes = [episode_row(o, cases) for o in outcomes]
    rows = summarise(episodes)
    config["max_force_n"] = episodes[0]["master_force_limit_n"]
    paths = write_episode_tables(out, rows, CSV_FIELDS, episodes, EPISODE_FIELDS)
    report.write_markdown(paths["md"], rows, episodes, config)
    paths.update(plots.plot_all(out, outcomes, cases, rows, config["fixtures"]))
    return {"rows": rows, "episodes": episodes, "paths": paths, "config": config}


if __name__ == "__main__":
    run_as_script(main, __doc__, DEFAULT_OUT, "2 seeds, key4 at intent 0 only", seeds=len(SEEDS))
