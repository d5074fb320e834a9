"""``vfix demo``: the paper's box scene with APF (repulsive), APF + guiding and the
whole-arm QP filter, side by side: a printed table, plots and renders.
"""

from __future__ import annotations

from pathlib import Path

from vfix.fixtures.picture import box_organ_marking_picture
from vfix.scenarios import shipped_scenarios
from vfix.sim.comparison_plots import plot_overlay
from vfix.sim.episode import run_episode
from vfix.sim.outputs import RUN_FILES, output_set, write_episode

DEMO_CONTROLLERS = ("apf", "apf-guided", "qp")
#: Every file the demo writes: its own, then one run folder per controller.
DEMO_FILES = (
    "fixture_generation.png", "overlay_trajectory.png", "overlay_force.png",
    "overlay_distance.png", "table.md", *(f"{c}/{f}" for c in DEMO_CONTROLLERS for f in RUN_FILES),
)  # fmt: skip
TABLE_COLUMNS = (
    ("judge_collisions", "collisions", "{:d}"),
    ("min_clearance_m", "clearance [mm]", "{:.1f}", 1e3),
    ("min_fixture_distance_m", "min d fixture [mm]", "{:.2f}", 1e3),
    ("max_rcm_error_m", "max RCM err [mm]", "{:.3f}", 1e3),
    ("time_to_goal_s", "time to goal [s]", "{:.2f}"),
    ("distance_oscillations", "oscillations", "{:d}"),
    ("jerk_rms", "jerk RMS [m/s^3]", "{:.1f}"),
    ("master_force_max_n", "max force [N]", "{:.2f}"),
)


def format_table(rows: dict[str, dict]) -> str:
    """A markdown table: one row per controller, the key metrics as columns."""
    head = "| controller | " + " | ".join(c[1] for c in TABLE_COLUMNS) + " |"
    lines = [head, "|" + "---|" * (len(TABLE_COLUMNS) + 1)]
    for name, m in rows.items():
        cells = []
        for key, _, fmt, *scale in TABLE_COLUMNS:
            value = m.get(key)
            cells.append("-" if value is None else fmt.format(value * scale[0] if scale else value))
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def run_demo(out_dir: str | Path, scenario: str | Path | None = None) -> int:
    """Run the demo into ``out_dir``; prints the table; returns an exit code.

    Its files are one set (:func:`~vfix.sim.outputs.output_set` with :data:`DEMO_FILES`):
    an error or Ctrl-C leaves the previous demo's files as they were.
    """
    out = Path(out_dir)
    with output_set(out, DEMO_FILES) as stage:
        summary = box_organ_marking_picture(stage / "fixture_generation.png")
        print(summary.replace(str(stage), str(out)))  # where the picture ends up
        scenario = scenario or next(p for p in shipped_scenarios() if p.stem == "paper_box")
        results, rows = {}, {}
        for name in DEMO_CONTROLLERS:
            result = run_episode(scenario, name, progress=True)
            rows[name] = write_episode(result, stage / name)
            results[name] = result
        plot_overlay(results, stage)
        table = format_table(rows)
        (stage / "table.md").write_text(table + "\n")
    print(table)
    print(f"\nwrote {out}/<controller>/ (metrics, time series, plots, renders) and {out}/*.png")
    return 0
