"""Episode plots in the manner of the paper's Figures 12-14 (matplotlib, Agg backend).

- trajectory: the tip path in 3-D and in two projections, over the fixtures (blue) and
  the organs (green: protected, red: not);
- distance: the judge's arm-to-fixture distance and organ clearance against time, with
  :math:`d_{th}`;
- force: the master force against time.

Figures are drawn on the Agg canvas directly, never through ``pyplot``, so importing this
module does not change the caller's matplotlib backend or global figure state.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from mpl_toolkits.mplot3d.art3d import Poly3DCollection
from scipy.spatial import ConvexHull as _Hull2D

from vfix._log import logger
from vfix.sim.results import EpisodeResult

_PROJECTIONS = (("x", "y", 0, 1), ("y", "z", 1, 2))


def _outline(points: np.ndarray, i: int, j: int) -> np.ndarray:
    pts = points[:, [i, j]]
    try:
        return pts[_Hull2D(pts).vertices]
    except Exception:  # a degenerate projection: nothing worth drawing
        return pts[:0]


def _organ_points(result: EpisodeResult) -> list[tuple[np.ndarray, bool]]:
    rng = np.random.default_rng(0)
    return [(o.shape.sample_surface(400, rng), o.protected) for o in result.scenario.organs]


def _title(result: EpisodeResult, what: str) -> str:
    return f"{result.scenario.name} / {result.controller_name}: {what}"


def plot_trajectory(result: EpisodeResult, path: str | Path) -> Path:
    """Tip trajectory in 3-D and in the x-y and y-z planes; writes a PNG to ``path``."""
    log, organs = result.log, _organ_points(result)
    goal = result.scenario.operator.goals[-1].position_m
    fig = _figure(15, 5)
    ax = fig.add_subplot(1, 3, 1, projection="3d")
    for pts, protected in organs:
        ax.scatter(*pts.T, s=1, color="tab:green" if protected else "tab:red", alpha=0.4)
    for fixture in result.fixtures:
        faces = fixture.vertices[fixture.triangles]
        ax.add_collection3d(Poly3DCollection(faces, alpha=0.15, facecolor="tab:blue", lw=0.2))
    ax.plot(*log.tip.T, color="k", lw=1.2, label="tip")
    ax.scatter(*goal, color="tab:orange", marker="*", s=80, label="goal")
    ax.set(xlabel="x [m]", ylabel="y [m]", zlabel="z [m]")
    ax.legend(loc="upper left")
    for k, (a, b, i, j) in enumerate(_PROJECTIONS):
        ax2 = fig.add_subplot(1, 3, k + 2)
        for pts, protected in organs:
            poly = _outline(pts, i, j)
            ax2.fill(*poly.T, color="tab:green" if protected else "tab:red", alpha=0.5, lw=0)
        for fixture in result.fixtures:  # over the organs: an uncovered part shows green
            poly = _outline(fixture.vertices, i, j)
            ax2.fill(*poly.T, color="tab:blue", alpha=0.25, lw=0.8, ec="tab:blue")
        ax2.plot(log.tip[:, i], log.tip[:, j], color="k", lw=1.0)
        ax2.plot(log.tip_reference[:, i], log.tip_reference[:, j], "--", color="0.5", lw=0.8)
        ax2.scatter(goal[i], goal[j], color="tab:orange", marker="*", s=80)
        ax2.set(xlabel=f"{a} [m]", ylabel=f"{b} [m]", aspect="equal")
        ax2.set_title(f"{a}-{b} plane (dashed: hand reference)", fontsize=9)
    fig.suptitle(_title(result, "tip trajectory"))
    return _save(fig, path)


def plot_distance(result: EpisodeResult, path: str | Path) -> Path:
    """Judge distances (arm-fixture, arm-organ) and the controller's against time."""
    log, threshold = result.log, result.scenario.threshold_m
    fig = _figure(8, 4)
    ax = fig.add_subplot()
    finite = np.isfinite(log.fixture_distance)
    ax.plot(log.t[finite], log.fixture_distance[finite], label="arm to fixtures (judge)")
    ax.plot(log.t, log.clearance, label="arm to protected organs (judge)")
    ctrl = np.where(np.isfinite(log.controller_distance), log.controller_distance, np.nan)
    ax.plot(log.t, ctrl, ":", color="k", lw=0.8, label="controller's own distance")
    ax.axhline(threshold, color="tab:red", ls="--", lw=0.8, label="$d_{th}$")
    ax.axhline(0.0, color="k", lw=0.5)
    for t, name in result.fixture_events:
        ax.axvline(t, color="0.5", ls="-.", lw=0.8)
        ax.annotate(f"+{name}", (t, threshold), fontsize=8, color="0.3")
    top = max(2.5 * threshold, float(np.nanmin(log.fixture_distance[finite], initial=0.0)) * 1.5)
    ax.set(xlabel="t [s]", ylabel="distance [m]", ylim=(min(-0.005, ax.get_ylim()[0]), top))
    ax.legend(fontsize=8)
    ax.set_title(_title(result, "minimum distance"))
    return _save(fig, path)


def plot_force(result: EpisodeResult, path: str | Path) -> Path:
    """Master force (norm and base-frame components) against time."""
    log = result.log
    fig = _figure(8, 4)
    ax = fig.add_subplot()
    ax.plot(log.t, np.linalg.norm(log.force, axis=1), color="k", label="|F|")
    for k, name in enumerate("xyz"):
        ax.plot(log.t, log.force[:, k], lw=0.8, label=f"F{name}")
    ax.set(xlabel="t [s]", ylabel="force [N]")
    ax.legend(fontsize=8)
    ax.set_title(_title(result, "force on the master"))
    return _save(fig, path)


def plot_episode(result: EpisodeResult, out_dir: str | Path) -> list[Path]:
    """All three plots as ``trajectory.png``, ``distance.png``, ``force.png`` in ``out_dir``."""
    out = Path(out_dir)
    return [
        plot_trajectory(result, out / "trajectory.png"),
        plot_distance(result, out / "distance.png"),
        plot_force(result, out / "force.png"),
    ]


def _figure(width_in: float, height_in: float) -> Figure:
    fig = Figure(figsize=(width_in, height_in))
    FigureCanvasAgg(fig)
    return fig


def _save(fig: Figure, path: str | Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    logger.info("wrote %s", path)
    return path
