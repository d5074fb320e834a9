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
Every random choice is seeded, so a rerun writes the same numbers.
"""

from __future__ import annotations

import argparse
import csv
import itertools
import logging
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from tqdm import tqdm

from vfix.fixtures import Fixture, coverage
from vfix.fixtures.marking import MarkedPoints, simulate_marking
from vfix.fixtures.picture import plot_fixture_generation
from vfix.geometry import Box, Ellipsoid, Shape, Sphere
from vfix.robot import RobotModel, panda_lap_description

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


@dataclass(frozen=True)
class Needed:
    """Marked points needed for 100 % coverage in one (organ, inflation, noise) case.

    Attributes:
        first: Smallest n_points of the grid at which every seed covers 100 %, or None.
        lost_at: Larger n_points of the grid at which some seed does not.
    """

    first: int | None
    lost_at: tuple[int, ...]

    def text(self, grid_max: int) -> str:
        """``"60"``, ``"16 (not at 480)"`` or ``"> 480"``."""
        if self.first is None:
            return f"> {grid_max}"
        lost = ", ".join(map(str, self.lost_at))
        return f"{self.first} (not at {lost})" if lost else str(self.first)


def points_needed(rows: list[dict]) -> dict[tuple[str, float, float], Needed]:
    """(organ, inflation, noise_mm) -> the marked points needed for full coverage."""
    out: dict[tuple[str, float, float], Needed] = {}
    cases = sorted({(r["organ"], r["inflation"], r["noise_mm"]) for r in rows})
    for case in cases:
        series = sorted(
            (r["n_points"], r["seeds_full"] == r["n_seeds"])
            for r in rows
            if (r["organ"], r["inflation"], r["noise_mm"]) == case
        )
        full = [n for n, ok in series if ok]
        first = full[0] if full else None
        lost = tuple(n for n, ok in series if first is not None and n > first and not ok)
        out[case] = Needed(first, lost)
    return out


def write_csv(path: Path, rows: list[dict]) -> None:
    """Write the aggregated rows (the numbers of the markdown tables)."""
    with path.open("w", newline="", encoding="utf-8") as fh:
        writer = csv.DictWriter(fh, fieldnames=CSV_FIELDS, lineterminator="\n")
        writer.writeheader()
        writer.writerows(rows)


def write_markdown(path: Path, rows: list[dict], config: dict, reading: str) -> None:
    """results.md: set-up, points-needed table, coverage table, the reading."""
    organs, inflations, noises = config["organs"], config["inflations"], config["noises_m"]
    grid_max = max(config["n_points"])
    needed = points_needed(rows)
    noise_mm = [round(v * 1e3, 6) for v in noises]
    lines = [
        "# Fixture generation: coverage vs marked points, noise and inflation",
        "",
        "Written by `comparisons/fixture_generation.py` (its docstring has the design).",
        f"Organs (robot base frame, trocar at {config['trocar_mm']} mm): "
        + "; ".join(config["organ_descriptions"])
        + ".",
        f"Marks: n_points in {list(config['n_points'])}, at max(4, n_points // 4) key "
        "positions spread over the surface (box: its 8 corners), each mark within "
        f"{CLUSTER_RADIUS_M * 1e3:g} mm of its key position plus Gaussian noise; "
        f"{len(config['seeds'])} seeds; coverage from {COVERAGE_SAMPLES} surface samples.",
        "",
        "## Marked points needed for 100 % coverage on every seed",
        "",
        "Smallest n_points of the grid at which every seed covers the whole organ surface; "
        f"`(not at N)`: a larger N loses it again; `> {grid_max}`: never in the grid.",
        "",
        "| organ | inflation | " + " | ".join(f"noise {v:g} mm" for v in noise_mm) + " |",
        "|---|---|" + "---|" * len(noise_mm),
    ]
    for organ, s in itertools.product(organs, inflations):
        cells = [needed[(organ, s, v)].text(grid_max) for v in noise_mm]
        lines.append(f"| {organ} | {s:g} | " + " | ".join(cells) + " |")
    lines += [
        "",
        "## Mean coverage [%] over seeds (seeds with 100 % in brackets)",
        "",
        "Key points: mean number after merging, at the smallest / largest noise.",
        "",
        "| organ | n_points | key positions | key points | "
        + " | ".join(f"{v:g} mm, x{s:g}" for v in noise_mm for s in inflations)
        + " |",
        "|---|---|---|---|" + "---|" * (len(noise_mm) * len(inflations)),
    ]
    index = {(r["organ"], r["n_points"], r["noise_mm"], r["inflation"]): r for r in rows}
    for organ, n in itertools.product(organs, config["n_points"]):
        cells = []
        for v, s in itertools.product(noise_mm, inflations):
            r = index[(organ, n, v, s)]
            cells.append(f"{100 * r['coverage_mean']:.1f} ({r['seeds_full']})")
        places = index[(organ, n, noise_mm[0], inflations[0])]["n_key_positions"]
        keys = "/".join(
            f"{index[(organ, n, v, inflations[0])]['key_points_mean']:g}"
            for v in (noise_mm[0], noise_mm[-1])
        )
        lines.append(f"| {organ} | {n} | {places} | {keys} | " + " | ".join(cells) + " |")
    lines += ["", "## Reading", "", reading, ""]
    path.write_text("\n".join(lines), encoding="utf-8")


def reading_of(rows: list[dict], config: dict, organs: dict[str, Shape]) -> str:
    """One paragraph saying what the numbers show; every number is computed from them."""
    needed = points_needed(rows)
    inflations = config["inflations"]
    noise_mm = [round(v * 1e3, 6) for v in config["noises_m"]]
    grid_max = max(config["n_points"])
    ref = 0.5 if 0.5 in noise_mm else noise_mm[0]
    index = {(r["organ"], r["n_points"], r["noise_mm"], r["inflation"]): r for r in rows}
    sentences = []
    per_organ = "; ".join(
        f"{organ}: "
        + ", ".join(f"{needed[(organ, s, ref)].text(grid_max)} at x{s:g}" for s in inflations)
        for organ in organs
    )
    sentences.append(
        f"With {ref:g} mm marking noise, full coverage on every seed needs {per_organ} "
        "marked points."
    )
    curved = [o for o in organs if not isinstance(organs[o], Box)]
    if curved and 60 in config["n_points"]:
        at60 = ", ".join(
            f"{o} {100 * index[(o, 60, ref, max(inflations))]['coverage_mean']:.0f} %"
            for o in curved
        )
        sentences.append(
            f"Curved organs are the hard case: with 60 marks (the paper's number; here at "
            f"{n_key_positions(60)} key positions) a x{max(inflations):g} fixture covers only "
            f"{at60} of the surface, because the hull of K surface points cuts under the "
            "surface between them, and scaling a face about the centre by s only brings it "
            "out to the surface where the face's key points lie within an angle theta of the "
            "surface point with cos(theta) >= 1/s (theta <= "
            f"{np.degrees(np.arccos(1 / max(inflations))):.0f} deg at x{max(inflations):g}, "
            f"{np.degrees(np.arccos(1 / min(inflations))):.0f} deg at x{min(inflations):g}): "
            "the key positions must be dense."
        )
        lo, hi = noise_mm[0], noise_mm[-1]
        o = curved[0]
        c_lo = 100 * index[(o, 60, lo, max(inflations))]["coverage_mean"]
        c_hi = 100 * index[(o, 60, hi, max(inflations))]["coverage_mean"]
        k_lo = index[(o, 60, lo, max(inflations))]["key_points_mean"]
        k_hi = index[(o, 60, hi, max(inflations))]["key_points_mean"]
        if c_hi > c_lo:
            sentences.append(
                f"Noise does not hurt them, it helps (the {o} at 60 marks, "
                f"x{max(inflations):g}: {c_lo:.0f} % at {lo:g} mm, {c_hi:.0f} % at {hi:g} mm): "
                "the merge radius (0.45 x the gap between key positions) becomes smaller than "
                f"a cluster of noisy marks, so clusters split ({k_lo:g} key points at {lo:g} mm, "
                f"{k_hi:g} at {hi:g} mm, for {n_key_positions(60)} key positions) and the marks "
                "scattered outward become hull vertices that push the fixture out."
            )
        else:
            sentences.append(
                f"Noise lowers their coverage (the {o} at 60 marks, x{max(inflations):g}: "
                f"{c_lo:.0f} % at {lo:g} mm, {c_hi:.0f} % at {hi:g} mm)."
            )
    boxes = [o for o in organs if isinstance(organs[o], Box)]
    for o in boxes:
        h = float(organs[o].half_extents.min())
        sentences.append(
            f"The {o} is covered by its 8 corners with few marks at low noise; what limits "
            "it is noise, "
            "because scaling about the centroid gives the thinnest side the smallest clearance "
            f"((s - 1) x {1e3 * h:g} mm = {1e3 * h * (min(inflations) - 1):.1f} mm at "
            f"x{min(inflations):g}), so the marks must average the noise down below that."
        )
    merged = sorted(
        {
            (r["organ"], r["n_points"], r["noise_mm"])
            for r in rows
            if r["key_points_mean"] < r["n_key_positions"]
        }
    )
    if merged:
        cases = ", ".join(f"{o} {n} marks at {v:g} mm" for o, n, v in merged)
        sentences.append(
            "More marks are not always better: the merge rule chains points closer than the "
            "threshold, so with many noisy marks two clusters can bridge and two key "
            f"positions collapse into one key point (fewer key points than places in: {cases}), "
            "which uncovers a whole corner or cap."
        )
    lost = [(k, v) for k, v in needed.items() if v.lost_at]
    if lost:
        sentences.append(
            "Cases that lose full coverage again at a larger n_points: "
            + ", ".join(f"{o} x{s:g} {v:g} mm at {list(n.lost_at)}" for (o, s, v), n in lost)
            + "."
        )
    worst = max(rows, key=lambda r: r["worst_outside_mm"])
    sentences.append(
        f"The largest miss of the organ surface was {worst['worst_outside_mm']:.1f} mm "
        f"({worst['organ']}, {worst['n_points']} marks, {worst['noise_mm']:g} mm, "
        f"x{worst['inflation']:g}); IK missed a target by at most "
        f"{max(r['max_ik_error_um'] for r in rows):.2f} um, so the marks are where the "
        "surgeon aimed."
    )
    return " ".join(sentences)


def plot_coverage(path: Path, rows: list[dict], config: dict) -> None:
    """Grid: rows = noise levels, columns = organs; mean coverage vs n_points per
    inflation, with the seeds' min-max band."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    organs, inflations = config["organs"], config["inflations"]
    noise_mm = [round(v * 1e3, 6) for v in config["noises_m"]]
    fig, axes = plt.subplots(
        len(noise_mm),
        len(organs),
        figsize=(4.2 * len(organs), 2.6 * len(noise_mm)),
        sharex=True,
        squeeze=False,
    )
    colours = dict(
        zip(inflations, ("tab:red", "tab:orange", "tab:green", "tab:blue"), strict=False)
    )
    for (i, v), (j, organ) in itertools.product(enumerate(noise_mm), enumerate(organs)):
        ax = axes[i, j]
        for s in inflations:
            sel = sorted(
                (r for r in rows if (r["organ"], r["noise_mm"], r["inflation"]) == (organ, v, s)),
                key=lambda r: r["n_points"],
            )
            n = [r["n_points"] for r in sel]
            mean = [100 * r["coverage_mean"] for r in sel]
            low = [100 * r["coverage_min"] for r in sel]
            ax.plot(n, mean, "o-", color=colours[s], label=f"inflation x{s:g}", ms=4)
            ax.fill_between(n, low, mean, color=colours[s], alpha=0.15, lw=0)
            full = [r["n_points"] for r in sel if r["seeds_full"] == r["n_seeds"]]
            # Nested stars (largest for the smallest inflation) so none hides another.
            size = 15 - 4 * inflations.index(s)
            ax.plot(full, [100.0] * len(full), "*", color=colours[s], ms=size, mec="k", mew=0.5)
        ax.axhline(100.0, color="k", lw=0.6, ls=":")
        ax.set_xscale("log")
        ax.set_xticks(list(config["n_points"]))
        ax.set_xticklabels([str(n) for n in config["n_points"]])
        ax.minorticks_off()
        ax.grid(alpha=0.3)
        if i == 0:
            ax.set_title(organ)
        if j == 0:
            ax.set_ylabel(f"noise {v:g} mm\ncoverage [%]")
        if i == len(noise_mm) - 1:
            ax.set_xlabel("marked points")
    axes[0, 0].legend(fontsize=7, loc="lower right")
    fig.suptitle(
        "Organ surface inside the fixture: mean over seeds (line), worst seed (band), "
        "* = every seed 100 %",
        fontsize=10,
    )
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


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
    reading = reading_of(rows, config, organs)
    paths = {
        "csv": out / "results.csv",
        "md": out / "results.md",
        "coverage_png": out / "coverage_vs_points.png",
    }
    write_csv(paths["csv"], rows)
    write_markdown(paths["md"], rows, config, reading)
    plot_coverage(paths["coverage_png"], rows, config)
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
    rng = np.random.default_rng(0)
    for organ_name, (marked, fx) in pictures.items():
        cov = coverage(fx, organs[organ_name], n_samples=COVERAGE_SAMPLES, seed=0)
        p = plot_fixture_generation(
            out / f"fixture_{organ_name}.png",
            marked,
            fx,
            organs[organ_name].sample_surface(1500, rng),
            title=(
                f"{organ_name}: {len(marked.points)} marks -> {len(fx.key_points)} key points "
                f"-> hull x{fx.inflation:g}; coverage {100 * cov.fraction_inside:.1f} %"
            ),
        )
        paths[f"fixture_{organ_name}"] = p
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


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=None, help=f"default: {DEFAULT_OUT}")
    parser.add_argument("--quick", action="store_true", help="a tiny subset, seconds")
    args = parser.parse_args()
    t0 = time.perf_counter()
    result = main(args.out, quick=args.quick)
    print(f"{len(result['rows'])} rows in {time.perf_counter() - t0:.1f} s")
    for name, path in result["paths"].items():
        print(f"  {name}: {path}")
    grid_max = max(result["config"]["n_points"])
    print("points needed for 100 % coverage on every seed (organ, inflation, noise mm):")
    for (organ, s, v), n in result["points_needed"].items():
        print(f"  {organ:9s} x{s:<5g} {v:g} mm: {n.text(grid_max)}")
