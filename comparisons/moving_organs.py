"""Moving organs: the motion-aware QP filter vs the same filter assuming static fixtures
vs the paper's APF, on the shipped scenes whose organs breathe or pulse.

- Scenes: ``organ_rises_into_instrument`` (an organ rises 35 mm into the parked
  instrument), ``breathing_liver`` (down to a target beside a liver breathing toward
  the path), ``pulsing_vessel`` (past a vessel pulsing toward the path).
- Controllers: ``qp`` (the dampers take the fixture's velocity at the witness point),
  ``qp`` with ``fixture_velocity = false`` (tag ``qp-static``: the same filter, static
  assumption), ``apf`` (the paper's force law on the moving geometry: it sees where the
  fixture is, not how fast it comes; its force goes to the hand, which decides).
- Judged by MuJoCo on the moving geometry: collisions with protected organs, fixture
  penetration, clearance; the RCM error; whether the goal is reached; the step time.
- Figure: the arm's distance to the moving fixture over time, for each controller, with
  the organ's displacement on a second axis.

Run ``python comparisons/moving_organs.py`` (~2 min on 2 cores) or ``--quick``.
Results go to ``comparisons/results/moving_organs/``.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import _common as common
import numpy as np

from vfix.scenarios import load_scenario
from vfix.sim.batch import EpisodeJob, EpisodeOutcome
from vfix.sim.results import EpisodeResult

DEFAULT_OUT = Path(__file__).resolve().parent / "results" / "moving_organs"
SCENES = ("organ_rises_into_instrument", "breathing_liver", "pulsing_vessel")
VARIANTS = {"qp": ("qp", {}), "qp-static": ("qp", {"fixture_velocity": False}), "apf": ("apf", {})}
SEEDS = 5
STRIDE = 10  # the figure keeps every 10th cycle
EPISODE_FIELDS = ("scenario", "variant", "seed", *common.JUDGED_FIELDS, "step_time_median_us")
FIELDS = (
    "scenario", "variant", "episodes", "collision_episodes", "judge_collisions",
    "max_penetration_mm", "min_clearance_mm", "max_rcm_error_mm", "goals_reached",
    "final_tip_error_mm_mean", "step_time_median_us",
)  # fmt: skip


def series(result: EpisodeResult) -> dict:
    """Worker-side extract: the fixture distance and the organ's displacement over time."""
    s, log = result.scenario, result.log
    organ = next(o for o in s.organs if o.motion is not None)
    t = log.t[::STRIDE]
    lift = np.array([organ.motion.motion_at(x).translation_m for x in t])
    return {
        "t": t,
        "fixture_distance": log.fixture_distance[::STRIDE].copy(),
        "displacement": lift @ organ.motion.direction,
    }


def make_jobs(seeds: tuple[int, ...]) -> list[EpisodeJob]:
    jobs = []
    for name in SCENES:
        base = load_scenario(name)
        for tag, (controller, options) in VARIANTS.items():
            overrides = {**base.controller_overrides}
            if options:
                overrides[controller] = {**overrides.get(controller, {}), **options}
            scenario = dataclasses.replace(base, controller_overrides=overrides)
            for seed in seeds:
                jobs.append(EpisodeJob(scenario, controller, seed, tag=tag, post=series))
    return jobs


def step_median(name: str, tag: str, episodes: list[dict]) -> dict:
    return {"step_time_median_us": common.median_of(episodes, "step_time_median_us", 1)}


def markdown(rows: list[dict], n_seeds: int, wall_s: float) -> str:
    head = (
        "| scene | variant | collisions (episodes) | max fixture penetration [mm] | "
        "min clearance [mm] | max RCM err [mm] | goals | step median [us] |\n"
        "|---|---|---|---|---|---|---|---|"
    )
    lines = [
        f"| {r['scenario']} | {r['variant']} | {r['judge_collisions']} "
        f"({r['collision_episodes']}) | {r['max_penetration_mm']:.2f} | "
        f"{r['min_clearance_mm']:.1f} | {r['max_rcm_error_mm']:.4f} | "
        f"{r['goals_reached']}/{r['episodes']} | {r['step_time_median_us']} |"
        for r in rows
    ]
    aware = [r for r in rows if r["variant"] == "qp"]
    static = [r for r in rows if r["variant"] == "qp-static"]
    apf = [r for r in rows if r["variant"] == "apf"]
    reading = [
        f"- Motion-aware `qp`: {sum(r['judge_collisions'] for r in aware)} judge collisions, "
        f"deepest fixture penetration {max(r['max_penetration_mm'] for r in aware):.2f} mm, "
        f"RCM error <= {max(r['max_rcm_error_mm'] for r in aware):.4f} mm over "
        f"{sum(r['episodes'] for r in aware)} episodes.",
        "- The same filter assuming static fixtures (`qp-static`): deepest penetration "
        + ", ".join(f"{r['scenario']} {r['max_penetration_mm']:.2f} mm" for r in static)
        + "; it reacts only to the distance it sees shrink, one cycle late each time, so an "
        "organ that comes at it fast runs into its fixture (0.5 mm is the safety bound).",
        "- `apf`: "
        + ", ".join(
            f"{r['scenario']} {r['judge_collisions']} collisions, {r['max_penetration_mm']:.2f} mm"
            for r in apf
        )
        + ". Its force pushes the hand back from where the fixture is now; it has no term "
        "for how fast the fixture comes, and the hand, not the robot, decides.",
    ]
    intro = (
        f"Written by `comparisons/moving_organs.py` (its docstring has the design). "
        f"{len(SCENES)} scenes x {len(VARIANTS)} variants x {n_seeds} seeds in "
        f"{wall_s:.0f} s on 2 processes. Judged by MuJoCo on the moving geometry."
    )
    return common.results_page("Moving organs", intro, [head, *lines], reading)


def plot(path: Path, outcomes: list[EpisodeOutcome]) -> Path:
    plt = common.pyplot()
    fig, axes = plt.subplots(1, len(SCENES), figsize=(5.2 * len(SCENES), 3.8), squeeze=False)
    colours = {"qp": "tab:blue", "qp-static": "tab:orange", "apf": "tab:red"}
    for ax, name in zip(axes[0], SCENES, strict=True):
        first = [o for o in outcomes if o.scenario_name == name and o.job.seed == 0]
        for o in first:
            x = o.extra
            ax.plot(x["t"], 1e3 * x["fixture_distance"], color=colours[o.job.tag], label=o.job.tag)
        ax.axhline(0.0, color="k", lw=0.6)
        ax.set_title(f"{name} (seed 0)")
        ax.set_xlabel("t [s]")
        ax.set_ylabel("arm to moving fixture [mm] (judge)")
        twin = ax.twinx()
        x = first[0].extra
        twin.plot(x["t"], 1e3 * x["displacement"], color="0.6", ls=":", label="organ displacement")
        twin.set_ylabel("organ displacement [mm]", color="0.4")
        lo = min(float(np.min(1e3 * o.extra["fixture_distance"])) for o in first)
        ax.set_ylim(min(lo * 1.1, -0.5), None)
        ax.legend(loc="upper right", fontsize=8)
    return common.save_figure(fig, path)


def main(out_dir: Path | None = None, quick: bool = False, seeds: int | None = None) -> dict:
    """Run the comparison; write results.md, results.csv, episodes.csv and distance.png.

    Returns:
        ``{"rows", "episodes", "paths"}``.
    """
    out, chosen, outcomes, wall = common.timed_batch(
        make_jobs, out_dir, DEFAULT_OUT, quick, seeds, SEEDS, "moving organs"
    )
    rows, episodes, paths = common.variant_tables(
        out, outcomes, SCENES, VARIANTS, step_median, FIELDS, EPISODE_FIELDS
    )
    paths["md"].write_text(markdown(rows, len(chosen), wall), encoding="utf-8")
    paths["distance_png"] = plot(out / "distance.png", outcomes)
    return {"rows": rows, "episodes": episodes, "paths": paths}


if __name__ == "__main__":
    common.run_as_script(main, __doc__, DEFAULT_OUT, "one seed", seeds=SEEDS)
