"""How many points must a surgeon mark for a fixture that covers the organ?

Tang, Cao, Pan (2013), "A new virtual fixture generation method": the surgeon marks points
near the organ with the robot ("approximately 60 points in four key positions"), close
points are merged into key points, their convex hull "should be able to cover the organ
completely" and is "expanded ... usually by a factor of 1.1 or 1.2". This experiment
runs that pipeline in simulation and measures the coverage of the organ's surface:

    simulate_marking (IK + FK of the Panda through the trocar)
      -> merge_points -> ConvexHull -> inflated(1.1 | 1.15 | 1.2) -> coverage(organ)

over organs (box, sphere, ellipsoid, 2-4 cm, 0.21-0.23 m below the trocar), the number of
marked points, the marking noise and the inflation factor, with 5 seeds each.

Design choices (and why):

- Key positions: ``n_key = max(4, n_points // 4)`` surface points spread by farthest-point
  sampling (``spread_key_positions``), so a surgeon who marks more points also marks more
  places, about 4 marks per place. For a box ``spread_key_positions`` always returns its
  8 corners (the places a surgeon would touch), so on the box ``n_points`` only changes
  the number of marks per corner.
- Marks scatter within the library's default 2 mm of their key position, plus Gaussian
  noise of standard deviation ``noise`` (0, 0.5, 1, 2 mm) in every direction.
- Merge radius: ``min(8 mm, 0.45 x the smallest distance between key positions)``, so
  marks of two different places are never merged (the paper lets the surgeon adjust this
  threshold per operation).
- Coverage: :func:`vfix.fixtures.coverage` with 2000 surface samples (plus a box's 8
  corners, which makes its verdict exact); "full" means every sample inside.
- "Points needed" for an (organ, inflation, noise): the smallest ``n_points`` of the grid
  at which every seed covers 100 %, with the larger ``n_points`` that lose it again.

Run ``python comparisons/fixture_generation.py`` (about 20 s on 2 cores) or ``--quick``
(a few seconds). Results go to ``comparisons/results/fixture_generation/``:
``results.md``, ``results.csv``, ``coverage_vs_points.png``, ``fixture_<organ>.png``.
Every random choice is seeded, so a rerun writes the same numbers. The markdown, its
reading and the points-needed table are in ``fixture_generation_report.py``, the figures
in ``fixture_generation_plots.py``.
"""

from __future__ import annotations

import itertools
import logging
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from tqdm import tqdm

from vfix.fixtures import Fixture, coverage
from vfix.fixtures.marking import MarkedPoints, simulate_marking
from vfix.geometry import Box, Ellipsoid, Shape, Sphere
from vfix.robot import RobotModel, panda_lap_description

# The helper modules sit next to this script (``vfix compare`` loads it by path).
sys.path.insert(0, str(Path(__file__).resolve().parent))
import fixture_generation_plots as plots
import fixture_generation_report as report
from _common import run_as_script, write_csv
from fixture_generation_report import points_needed

DEFAULT_OUT = Path(__file__).resolve().parent / "results" / "fixture_generation"

N_POINTS = (8, 16, 30, 60, 120, 240, 480)
NOISES_M = (0.0, 0.0005, 0.001, 0.002)
INFLATIONS = (1.1, 1.15, 1.2)
SEEDS = (0, 1, 2, 3, 4)
CLUSTER_RADIUS_M = 0.002  # the library default: repeated touches of one spot
COVERAGE_SAMPLES = 2000
MAX_MERGE_RADIUS_M = 0.008
# The fixture pictures show one representative case.
PICTURE_CASE = {"n_points": 60, "noise_m": 0.0005, "inflation": 1.15, "seed": 0}

QUICK = {
    "organs": ("box", "sphere"),
    "n_points": (8, 30),
    "noises_m": (0.0, 0.001),
    "inflations": (1.1, 1.2),
    "seeds": (0, 1),
}

CSV_FIELDS = (
    "organ",
    "n_points",
    "n_key_positions",
    "noise_mm",
    "inflation",
    "n_seeds",
    "coverage_mean",
    "coverage_min",
    "seeds_full",
    "key_points_mean",
    "worst_outside_mm",
    "max_ik_error_um",
)


def make_organs(trocar_in_base: np.ndarray) -> dict[str, Shape]:
    """The three organs, 2-4 cm in size, centred 0.21-0.23 m below the trocar [m]."""
    t = np.asarray(trocar_in_base, dtype=float)
    return {
        "box": Box([0.02, 0.015, 0.01], center_in_base=t + [0.02, 0.03, -0.22]),
        "sphere": Sphere(0.015, center_in_base=t + [-0.03, 0.0, -0.23]),
        "ellipsoid": Ellipsoid([0.02, 0.015, 0.01], center_in_base=t + [0.0, -0.03, -0.21]),
    }


def n_key_positions(n_points: int) -> int:
    """Places marked for ``n_points`` marks: about 4 marks per place, at least 4 places."""
    return max(4, n_points // 4)


def merge_radius_m(key_positions: np.ndarray) -> float:
    """0.45 x the smallest gap between key positions, at most 8 mm [m]."""
    d = np.linalg.norm(key_positions[:, None] - key_positions[None], axis=2)
    gap = float(d[np.triu_indices(len(d), 1)].min())
    return min(MAX_MERGE_RADIUS_M, 0.45 * gap)


@dataclass(frozen=True)
class Trial:
    """One marking, its fixtures and their coverage.

    Attributes:
        organ: Organ name.
        n_points: Number of marks.
        noise_m: Marking noise standard deviation [m].
        seed: Seed of the marking.
        n_key_positions: Places marked.
        key_points: Key points after merging.
        max_ik_error_m: Largest IK miss of a mark [m].
        coverage: Inflation -> (fraction of the organ surface inside, worst miss [m]).
    """

    organ: str
    n_points: int
    noise_m: float
    seed: int
    n_key_positions: int
    key_points: int
    max_ik_error_m: float
    coverage: dict[float, tuple[float, float]]


def run_trial(
    robot: RobotModel,
    organ_name: str,
    organ: Shape,
    trocar: np.ndarray,
    n_points: int,
    noise_m: float,
    seed: int,
    inflations: tuple[float, ...],
) -> tuple[MarkedPoints, dict[float, Fixture], Trial]:
    """Mark, merge, build one fixture per inflation and measure their coverage."""
    n_key = n_key_positions(n_points)
    marked = simulate_marking(
        robot,
        organ,
        trocar,
        n_points=n_points,
        n_key_positions=n_key,
        cluster_radius_m=CLUSTER_RADIUS_M,
        noise_m=noise_m,
        seed=seed,
    )
    radius = merge_radius_m(marked.key_positions)
    fixtures = {
        s: Fixture.from_points(marked.points, merge_radius=radius, inflation=s, name="organ")
        for s in inflations
    }
    cov = {}
    for s, fx in fixtures.items():
        report = coverage(fx, organ, n_samples=COVERAGE_SAMPLES, seed=seed)
        cov[s] = (report.fraction_inside, report.worst_outside_m)
    trial = Trial(
        organ=organ_name,
        n_points=n_points,
        noise_m=noise_m,
        seed=seed,
        n_key_positions=len(marked.key_positions),
        key_points=len(next(iter(fixtures.values())).key_points),
        max_ik_error_m=marked.max_ik_error_m,
        coverage=cov,
    )
    return marked, fixtures, trial


def summarise(trials: list[Trial], inflations: tuple[float, ...]) -> list[dict]:
    """One row per (organ, n_points, noise, inflation), aggregated over seeds."""
    rows = []
    key = lambda t: (t.organ, t.n_points, t.noise_m)  # noqa: E731
    groups: dict[tuple, list[Trial]] = {}
    for t in trials:
        groups.setdefault(key(t), []).append(t)
    for (organ, n, noise), group in groups.items():
        for s in inflations:
            frac = np.array([t.coverage[s][0] for t in group])
            worst = max(t.coverage[s][1] for t in group)
            rows.append(
                {
                    "organ": organ,
                    "n_points": n,
                    "n_key_positions": group[0].n_key_positions,
                    "noise_mm": round(noise * 1e3, 6),
                    "inflation": s,
                    "n_seeds": len(group),
                    "coverage_mean": round(float(frac.mean()), 6),
                    "coverage_min": round(float(frac.min()), 6),
                    "seeds_full": int(np.sum(frac == 1.0)),
                    "key_points_mean": round(float(np.mean([t.key_points for t in group])), 3),
                    "worst_outside_mm": round(worst * 1e3, 4),
                    "max_ik_error_um": round(max(t.max_ik_error_m for t in group) * 1e6, 4),
                }
            )
    return rows


def main(out_dir: Path | None = None, quick: bool = False) -> dict:
    """Run the sweep and write results.md, results.csv and the PNGs.

    Args:
        out_dir: Output folder (default ``comparisons/results/fixture_generation``).
        quick: A tiny subset (2 organs, 2 point counts, 2 noises, 2 inflations, 2 seeds).

    Returns:
        ``{"rows": aggregated rows (the CSV), "points_needed": {(organ, inflation,
        noise_mm): Needed}, "paths": {name: Path}, "config": the grid}``.
    """
    out = Path(out_dir) if out_dir is not None else DEFAULT_OUT
    out.mkdir(parents=True, exist_ok=True)
    robot = RobotModel(panda_lap_description())
    trocar = np.asarray(robot.description.trocar_in_base, dtype=float)
    all_organs = make_organs(trocar)
    config = {
        "organs": tuple(all_organs),
        "n_points": N_POINTS,
        "noises_m": NOISES_M,
        "inflations": INFLATIONS,
        "seeds": SEEDS,
    }
    if quick:
        config.update(QUICK)
    organs = {name: all_organs[name] for name in config["organs"]}
    config["trocar_mm"] = [round(1e3 * float(x), 3) for x in trocar]
    config["organ_descriptions"] = [_describe(name, o, trocar) for name, o in organs.items()]

    vfix_logger = logging.getLogger("vfix")
    level = vfix_logger.level
    # coverage() warns on every partial fixture; partial fixtures are the point here.
    vfix_logger.setLevel(logging.ERROR)
    grid = list(itertools.product(organs, config["n_points"], config["noises_m"], config["seeds"]))
    trials: list[Trial] = []
    pictures: dict[str, tuple[MarkedPoints, Fixture]] = {}
    try:
        for organ_name, n, noise, seed in tqdm(grid, desc="fixture generation", unit="marking"):
            marked, fixtures, trial = run_trial(
                robot, organ_name, organs[organ_name], trocar, n, noise, seed, config["inflations"]
            )
            trials.append(trial)
            case = {"n_points": n, "noise_m": noise, "seed": seed}
            want = {k: PICTURE_CASE[k] for k in case}
            if case == want and PICTURE_CASE["inflation"] in fixtures:
                pictures[organ_name] = (marked, fixtures[PICTURE_CASE["inflation"]])
    finally:
        vfix_logger.setLevel(level)

    rows = summarise(trials, config["inflations"])
    reading = report.reading_of(rows, config, organs, n_key_positions(60))
    paths = {
        "csv": out / "results.csv",
        "md": out / "results.md",
        "coverage_png": out / "coverage_vs_points.png",
    }
    write_csv(paths["csv"], rows, CSV_FIELDS)
    report.write_markdown(paths["md"], rows, config, reading, CLUSTER_RADIUS_M, COVERAGE_SAMPLES)
    plots.plot_coverage(paths["coverage_png"], rows, config)
    if not pictures:  # quick grids may miss the picture case: draw their first trial
        organ_name = config["organs"][0]
        marked, fixtures, _ = run_trial(
            robot,
            organ_name,
            organs[organ_name],
            trocar,
            config["n_points"][-1],
            config["noises_m"][-1],
            0,
            (config["inflations"][-1],),
        )
        pictures[organ_name] = (marked, next(iter(fixtures.values())))
    paths.update(plots.plot_pictures(out, pictures, organs, COVERAGE_SAMPLES))
    return {"rows": rows, "points_needed": points_needed(rows), "paths": paths, "config": config}


def _describe(name: str, organ: Shape, trocar: np.ndarray) -> str:
    below = 1e3 * float(trocar[2] - organ.center_in_base[2])
    if isinstance(organ, Box):
        size = "x".join(f"{2e3 * h:g}" for h in organ.half_extents)
    elif isinstance(organ, Sphere):
        size = f"diameter {2e3 * organ.radius:g}"
    else:
        size = "x".join(f"{2e3 * r:g}" for r in organ.radii)
    return f"{name} {size} mm, centre {below:g} mm below the trocar"


def _needed_lines(result: dict) -> list[str]:
    """The points-needed table as text (printed by the script)."""
    grid_max = max(result["config"]["n_points"])
    return [
        "points needed for 100 % coverage on every seed (organ, inflation, noise mm):",
        *(
            f"  {organ:9s} x{s:<5g} {v:g} mm: {n.text(grid_max)}"
            for (organ, s, v), n in result["points_needed"].items()
        ),
    ]


if __name__ == "__main__":
    run_as_script(
        main,
        __doc__,
        DEFAULT_OUT,
        "a tiny subset, seconds",
        count="rows",
        after_paths=_needed_lines,
    )
