"""Helpers shared by the comparison scripts: CSV writing, pyplot and figure saving, 2-D
outlines, summary statistics and the command line of a script run by itself.

The scripts import it by putting ``comparisons/`` on ``sys.path`` (they also run as
``vfix compare <name>``, which loads them by path).
"""

from __future__ import annotations

import argparse
import csv
import time
from collections.abc import Callable, Iterable
from pathlib import Path

import numpy as np


def write_csv(path: Path, rows: list[dict], fields: tuple[str, ...]) -> None:
    """Write ``rows`` with the columns ``fields`` (None as an empty cell)."""
    with path.open("w", newline="", encoding="utf-8") as fh:
        writer = csv.DictWriter(fh, fieldnames=fields, lineterminator="\n")
        writer.writeheader()
        writer.writerows([{k: ("" if r[k] is None else r[k]) for k in fields} for r in rows])


def write_episode_tables(
    out: Path,
    rows: list[dict],
    fields: tuple[str, ...],
    episodes: list[dict],
    episode_fields: tuple[str, ...],
) -> dict[str, Path]:
    """Write ``results.csv`` (the aggregated ``rows``) and ``episodes.csv`` (one row per
    episode) into ``out``.

    Returns:
        ``{"csv": results.csv, "episodes_csv": episodes.csv, "md": results.md}``, the
        markdown for the caller to write.
    """
    paths = {
        "csv": out / "results.csv",
        "episodes_csv": out / "episodes.csv",
        "md": out / "results.md",
    }
    write_csv(paths["csv"], rows, fields)
    write_csv(paths["episodes_csv"], episodes, episode_fields)
    return paths


def results_page(
    title: str, intro: str, table: list[str], reading: list[str], figures: tuple[str, ...] = ()
) -> str:
    """A ``results.md``: the title, the intro, the table's lines, the reading and the
    figures (file names beside it).
    """
    shown = [line for name in figures for line in (f"![{Path(name).stem}]({name})", "")]
    return "\n".join(
        [f"# {title}", "", intro, "", *table, "", "## Reading", "", *reading, "", *shown]
    )


def pyplot():
    """``matplotlib.pyplot`` on the Agg backend (files only, no display)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save_figure(
    fig, path: Path, dpi: int = 110, top: float = 1.0, bbox_inches: str | None = "tight"
) -> Path:
    """Lay out (below ``top``, a fraction of the height, to leave room for a suptitle),
    write and close a pyplot figure; ``bbox_inches="tight"`` clips nothing at the edges,
    None keeps the figure's size.
    """
    import matplotlib.pyplot as plt

    fig.tight_layout(rect=(0.0, 0.0, 1.0, top))
    fig.savefig(path, dpi=dpi, bbox_inches=bbox_inches)
    plt.close(fig)
    return path


def outline(points: np.ndarray, empty_if_degenerate: bool = False) -> np.ndarray:
    """Closed 2-D convex outline (K+1, 2) of ``points`` (N, 2); with
    ``empty_if_degenerate``, an empty (0, 2) array where the hull fails (collinear
    points: nothing to draw) instead of the error.
    """
    from scipy.spatial import ConvexHull as Hull2D

    try:
        v = points[Hull2D(points).vertices]
    except Exception:
        if not empty_if_degenerate:
            raise
        return points[:0]
    return np.vstack([v, v[:1]])


def stats(values: Iterable) -> tuple[float | None, float | None, float | None]:
    """(mean, min, max) of the values that are not None; (None, None, None) if none are."""
    v = [x for x in values if x is not None]
    if not v:
        return None, None, None
    return float(np.mean(v)), float(np.min(v)), float(np.max(v))


def rounded(x: float | None, nd: int = 4) -> float | None:
    """``round(x, nd)``, None stays None."""
    return None if x is None else round(x, nd)


def run_as_script(
    main: Callable[..., dict],
    doc: str,
    default_out: Path,
    quick_help: str,
    seeds: int | None = None,
    count: str = "episodes",
    before_paths: Callable[[dict], Iterable[str]] | None = None,
    after_paths: Callable[[dict], Iterable[str]] | None = None,
) -> dict:
    """The ``if __name__ == "__main__":`` of a comparison script: parse ``--out``,
    ``--quick`` (and ``--seeds`` where ``seeds`` is given), run ``main`` and print
    ``<len(result[count])> <count> in <t> s``, the lines of ``before_paths(result)``,
    the written paths, then the lines of ``after_paths(result)``.

    Args:
        main: The script's ``main(out_dir, quick=..., seeds=...)``.
        doc: The script's docstring (its first line describes the command).
        default_out: The script's default output folder (for ``--help``).
        quick_help: What ``--quick`` does.
        seeds: The default number of seeds (for ``--seeds``'s help); None: the script
            has no ``--seeds``.
        count: The key of ``result`` whose length the first line counts.
        before_paths: Extra lines printed before the paths.
        after_paths: Extra lines printed after the paths.

    Returns:
        ``main``'s result.
    """
    parser = argparse.ArgumentParser(description=doc.splitlines()[0])
    parser.add_argument("--out", type=Path, default=None, help=f"default: {default_out}")
    parser.add_argument("--quick", action="store_true", help=quick_help)
    if seeds is not None:
        help_seeds = f"number of seeds (default {seeds})"
        parser.add_argument("--seeds", type=int, default=None, help=help_seeds)
    args = parser.parse_args()
    kwargs = {} if seeds is None else {"seeds": args.seeds}
    t0 = time.perf_counter()
    result = main(args.out, quick=args.quick, **kwargs)
    print(f"{len(result[count])} {count} in {time.perf_counter() - t0:.1f} s")
    for line in before_paths(result) if before_paths else ():
        print(line)
    for name, path in result["paths"].items():
        print(f"  {name}: {path}")
    for line in after_paths(result) if after_paths else ():
        print(line)
    return result


def mm(x: float | None) -> float | None:
    """``x`` [m] in mm, rounded to 0.1 µm; None stays None."""
    return None if x is None else round(1e3 * x, 4)


def judged_columns(outcome, label: str, value) -> dict:
    """The first columns of an episode row: scenario, ``label`` = ``value`` (controller or
    variant), seed, then the judge's (MuJoCo collisions, fixture penetration, clearances,
    RCM error, the goal) in mm, from an :class:`~vfix.sim.batch.EpisodeOutcome`.
    """
    m = outcome.metrics
    return {
        "scenario": outcome.scenario_name,
        label: value,
        "seed": outcome.job.seed,
        "judge_collisions": m["judge_collisions"],
        "max_penetration_mm": mm(m["max_fixture_penetration_m"]),
        "min_clearance_mm": mm(m["min_clearance_m"]),
        "min_fixture_distance_mm": mm(m["min_fixture_distance_m"]),
        "max_rcm_error_mm": mm(m["max_rcm_error_m"]),
        "goal_reached": m["goal_reached"],
        "final_tip_error_mm": mm(m["final_tip_error_m"]),
    }


def judged_summary(group: list[dict]) -> dict:
    """The judge's columns over a group of episode rows of :func:`judged_columns`:
    episodes, collisions (and in how many episodes), the deepest fixture penetration, the
    smallest clearance, the largest RCM error [mm], goals reached, the mean final tip
    error [mm].
    """
    clearances = [e["min_clearance_mm"] for e in group if e["min_clearance_mm"] is not None]
    return {
        "episodes": len(group),
        "collision_episodes": sum(e["judge_collisions"] > 0 for e in group),
        "judge_collisions": sum(e["judge_collisions"] for e in group),
        "max_penetration_mm": max(e["max_penetration_mm"] for e in group),
        "min_clearance_mm": min(clearances) if clearances else None,
        "max_rcm_error_mm": max(e["max_rcm_error_mm"] for e in group),
        "goals_reached": sum(bool(e["goal_reached"]) for e in group),
        "final_tip_error_mm_mean": rounded(stats(e["final_tip_error_mm"] for e in group)[0]),
    }


def median_of(group: list[dict], key: str, nd: int = 2) -> float | None:
    """The median of ``key`` over a group of episode rows, rounded to ``nd`` digits."""
    return rounded(float(np.median([e[key] for e in group])), nd)


def variant_episode_row(outcome) -> dict:
    """An episode row of an experiment over variants (the job's tag): the judge's columns
    and the step time's median and p99 [µs].
    """
    t = outcome.metrics["step_time_us"]
    return {
        **judged_columns(outcome, "variant", outcome.job.tag),
        "step_time_median_us": round(t["median"], 2),
        "step_time_p99_us": round(t["p99"], 2),
    }


def variant_tables(
    out: Path, outcomes: list, scenes, variants, summary: Callable,
    fields: tuple[str, ...], episode_fields: tuple[str, ...],
) -> tuple[list[dict], list[dict], dict[str, Path]]:  # fmt: skip
    """The tables of an experiment over variants (the jobs' tags), written as by
    :func:`write_episode_tables`: an episode row per outcome
    (:func:`variant_episode_row`), and a row per scene and variant: both names, the
    judge's :func:`judged_summary` of its episodes, then ``summary(scene, variant,
    episodes)`` (the experiment's own columns).

    Returns:
        ``(rows, episodes, paths)``.
    """
    episodes = [variant_episode_row(o) for o in outcomes]
    rows = []
    for name in scenes:
        for tag in variants:
            g = [e for e in episodes if e["scenario"] == name and e["variant"] == tag]
            rows.append(
                {"scenario": name, "variant": tag, **judged_summary(g), **summary(name, tag, g)}
            )
    return rows, episodes, write_episode_tables(out, rows, fields, episodes, episode_fields)


#: The judge's columns of :func:`judged_columns`, after scenario, its label and seed.
JUDGED_FIELDS = (
    "judge_collisions", "max_penetration_mm", "min_clearance_mm", "min_fixture_distance_mm",
    "max_rcm_error_mm", "goal_reached", "final_tip_error_mm",
)  # fmt: skip


def timed_batch(
    make_jobs: Callable, out_dir: Path | None, default_out: Path, quick: bool,
    seeds: int | None, default_seeds: int, desc: str,
) -> tuple[Path, tuple[int, ...], list, float]:  # fmt: skip
    """The start of an episode experiment's ``main``: its output folder (created), the
    seeds (one with ``quick``), the outcomes of ``run_batch(make_jobs(seeds))`` and the
    batch's wall time [s].
    """
    from vfix.sim.batch import run_batch

    out = Path(out_dir) if out_dir is not None else default_out
    out.mkdir(parents=True, exist_ok=True)
    chosen = tuple(range(1 if quick else (seeds or default_seeds)))
    start = time.perf_counter()
    outcomes = run_batch(make_jobs(chosen), desc=desc)
    return out, chosen, outcomes, time.perf_counter() - start
