"""The figures of ``controllers.py``: tip paths per scenario over the fixtures and organs,
box plots over seeds per scenario and controller, and the step time per episode.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from _common import outline, pyplot, save_figure

from vfix.control import CONTROLLER_NAMES
from vfix.scenarios import load_scenario
from vfix.sim.batch import EpisodeOutcome

COLOURS = dict(
    zip(
        CONTROLLER_NAMES,
        ("tab:red", "tab:orange", "tab:purple", "tab:blue", "tab:cyan", "tab:green"),
        strict=False,
    )
)


def plot_trajectories(path: Path, scenario_path: Path, traces: dict[str, dict], seed: int) -> Path:
    """Tip paths of every controller on one scenario (seed ``seed``), top (x-y) and side
    (y-z).
    """
    plt = pyplot()
    scenario = load_scenario(scenario_path)
    rng = np.random.default_rng(0)
    organs = [(o.shape.sample_surface(600, rng), o.protected) for o in scenario.organs]
    fixtures = next(iter(traces.values()))["fixtures"]
    goal = 1e3 * scenario.operator.goals[-1].position_m
    fig, axes = plt.subplots(1, 2, figsize=(12, 6))
    for ax, (i, j) in zip(axes, ((0, 1), (1, 2)), strict=True):
        for pts, protected in organs:
            ol = 1e3 * outline(pts[:, [i, j]], empty_if_degenerate=True)
            ax.fill(ol[:, 0], ol[:, 1], color="tab:green" if protected else "tab:red",
                    alpha=0.3, lw=0)  # fmt: skip
        for v in fixtures:
            ol = 1e3 * outline(v[:, [i, j]], empty_if_degenerate=True)
            ax.plot(ol[:, 0], ol[:, 1], color="0.3", lw=0.8, ls="--")
        for name, x in traces.items():
            tip = 1e3 * x["tip"]
            ax.plot(tip[:, i], tip[:, j], color=COLOURS.get(name), lw=1.2, label=name)
        ax.plot(goal[i], goal[j], "*", color="gold", mec="k", ms=14, label="goal")
        # Zoom on the tip paths: organs far from the tip (arm_links' obstacle is at the
        # forearm) would otherwise shrink them to a few pixels.
        pts = np.vstack([1e3 * x["tip"][:, [i, j]] for x in traces.values()] + [goal[[i, j]]])
        # Square limits (the larger span, padded) keep the aspect equal in square panels.
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        half = 0.5 * max(float(np.max(hi - lo)) * 1.3, 60.0)
        mid = 0.5 * (lo + hi)
        ax.set_xlim(mid[0] - half, mid[0] + half)
        ax.set_ylim(mid[1] - half, mid[1] + half)
        ax.set_xlabel(f"{'xyz'[i]} [mm]")
        ax.set_ylabel(f"{'xyz'[j]} [mm]")
        ax.set_aspect("equal", adjustable="box")
        ax.grid(alpha=0.3)
    axes[0].set_title("top view")
    axes[1].set_title("side view")
    axes[1].legend(fontsize=8, loc="best")
    fig.suptitle(
        f"{scenario.name}: tip paths, seed {seed} (dashed: fixture outlines, "
        "green: protected organs, red: unprotected)"
    )
    return save_figure(fig, path, top=0.95)


def plot_distribution(
    path: Path, episodes: list[dict], scenarios: list[str], key: str, ylabel: str, title: str
) -> Path:
    """Box plots over seeds: one panel per scenario, one box per controller (reached
    episodes only for time to goal; the count is under each box).
    """
    plt = pyplot()
    cols = min(4, len(scenarios))
    nrows = -(-len(scenarios) // cols)
    # At least 9 in wide: the title must fit when there is a single scenario (quick).
    width = max(4.3 * cols, 9.0)
    fig, axes = plt.subplots(nrows, cols, figsize=(width, 3.8 * nrows), squeeze=False)
    for ax, scen in zip(axes.flat, scenarios, strict=False):
        data, labels = [], []
        for c in CONTROLLER_NAMES:
            sel = [e for e in episodes if e["scenario"] == scen and e["controller"] == c]
            vals = [e[key] for e in sel if e[key] is not None]
            data.append(vals if vals else [np.nan])
            labels.append(f"{c}\n{len(vals)}/{len(sel)}")
        bp = ax.boxplot(data, patch_artist=True, widths=0.6)
        if all(len(v) == 1 and np.isnan(v[0]) for v in data):
            ax.text(0.5, 0.5, "no episode has a value\n(e.g. goal never reached)",
                    transform=ax.transAxes, ha="center", va="center", fontsize=9)  # fmt: skip
            ax.set_yticks([])
        for patch, c in zip(bp["boxes"], CONTROLLER_NAMES, strict=True):
            patch.set_facecolor(COLOURS[c])
            patch.set_alpha(0.5)
        ax.set_xticks(range(1, len(labels) + 1))
        ax.set_xticklabels(labels, fontsize=7, rotation=45)
        ax.set_title(scen, fontsize=10)
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3, axis="y")
    for ax in list(axes.flat)[len(scenarios) :]:
        ax.set_visible(False)
    fig.suptitle(title)
    return save_figure(fig, path)


def plot_step_time(path: Path, episodes: list[dict]) -> Path:
    """Per-episode median and p99 step time per controller, over every scenario."""
    plt = pyplot()
    from matplotlib.patches import Patch

    fig, ax = plt.subplots(figsize=(10, 4.5))
    pos = np.arange(len(CONTROLLER_NAMES))
    for offset, key, hatch in (
        (-0.18, "step_time_median_us", ""),
        (0.18, "step_time_p99_us", "//"),
    ):
        data = [[e[key] for e in episodes if e["controller"] == c] for c in CONTROLLER_NAMES]
        bp = ax.boxplot(data, positions=pos + offset, widths=0.3, patch_artist=True)
        for patch, c in zip(bp["boxes"], CONTROLLER_NAMES, strict=True):
            patch.set_facecolor(COLOURS[c])
            patch.set_alpha(0.5)
            patch.set_hatch(hatch)
    ax.set_xticks(pos)
    ax.set_xticklabels(CONTROLLER_NAMES)
    ax.set_yscale("log")
    ax.set_ylabel("Controller.step wall time [us]")
    ax.axhline(1000, color="k", ls=":", lw=0.8)
    ax.text(pos[-1] + 0.45, 1000, "1 kHz budget", va="bottom", ha="right", fontsize=8)
    ax.grid(alpha=0.3, axis="y", which="both")
    ax.legend(
        handles=[
            Patch(facecolor="0.8", label="per-episode median"),
            Patch(facecolor="0.8", hatch="//", label="per-episode p99"),
        ],
        fontsize=8,
        loc="upper left",
    )
    ax.set_title("Step time per episode, every scenario and seed (2 processes on 2 cores)")
    return save_figure(fig, path)


def _seeds(config: dict) -> str:
    n = len(config["seeds"])
    return f"{n} seed" if n == 1 else f"{n} seeds"


def plot_all(
    out: Path,
    scenarios: list[Path],
    outcomes: list[EpisodeOutcome],
    episodes: list[dict],
    config: dict,
    seed: int,
) -> dict[str, Path]:
    """Every figure: ``trajectory_<scenario>.png`` (the outcomes of seed ``seed`` carry the
    traces), the two distributions and the step time. Returns {name: path}.
    """
    paths = {}
    for scen_path in scenarios:
        traces = {
            o.job.controller: o.extra
            for o in outcomes
            if o.job.tag == scen_path.stem and o.extra is not None
        }
        if traces:
            paths[f"trajectory_{scen_path.stem}"] = plot_trajectories(
                out / f"trajectory_{scen_path.stem}.png", scen_path, traces, seed
            )
    names = sorted({o.scenario_name for o in outcomes})
    paths["time_to_goal_png"] = plot_distribution(
        out / "distribution_time_to_goal.png",
        episodes,
        names,
        "time_to_goal_s",
        "time to goal [s]",
        f"Time to goal over {_seeds(config)} (reached / episodes under each box)",
    )
    paths["clearance_png"] = plot_distribution(
        out / "distribution_min_clearance.png",
        episodes,
        names,
        "min_clearance_mm",
        "min clearance to protected organs [mm]",
        f"Minimum clearance (MuJoCo judge, whole arm) over {_seeds(config)}",
    )
    paths["step_time_png"] = plot_step_time(out / "step_time.png", episodes)
    return paths
