"""Plots that put several episodes of one scene side by side (the paper's Figures 12-14)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from vfix.sim.results import EpisodeResult


def plot_overlay(results: dict[str, EpisodeResult], out_dir: str | Path) -> list[Path]:
    """Tip trajectories (Fig. 12), master force magnitude (Fig. 13) and minimum distance
    to the fixtures (Fig. 14) of every controller, one figure each.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.5))
    for name, r in results.items():
        tip = r.log.tip * 1e3
        axes[0].plot(tip[:, 0], tip[:, 1], label=name)
        axes[1].plot(tip[:, 1], tip[:, 2], label=name)
    goal = next(iter(results.values())).log.tip_reference[-1] * 1e3
    for ax, (i, j), labels in zip(axes, ((0, 1), (1, 2)), (("x", "y"), ("y", "z")), strict=True):
        ax.plot(goal[i], goal[j], "*", ms=14, color="tab:orange", label="goal")
        ax.set_xlabel(f"{labels[0]} [mm]")
        ax.set_ylabel(f"{labels[1]} [mm]")
        ax.set_aspect("equal", adjustable="datalim")
        ax.grid(alpha=0.3)
    axes[0].legend()
    fig.suptitle(f"{_scene(results)}: tip trajectories (cf. paper Fig. 12)")
    paths.append(_save(fig, out / "overlay_trajectory.png"))

    for key, ylabel, fname, title in (
        ("force", "|F| on the master [N]", "overlay_force.png", "master force (cf. Fig. 13)"),
        ("fixture_distance", "min distance to fixtures [mm]", "overlay_distance.png",
         "minimum distance (cf. Fig. 14)"),
    ):  # fmt: skip
        fig, ax = plt.subplots(figsize=(9, 4))
        for name, r in results.items():
            y = getattr(r.log, key)
            y = (
                np.linalg.norm(y, axis=1)
                if y.ndim == 2
                else np.where(np.isfinite(y), y * 1e3, np.nan)
            )
            ax.plot(r.log.t, y, label=name, lw=1)
        ax.set_xlabel("t [s]")
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3)
        ax.legend()
        ax.set_title(f"{_scene(results)}: {title}")
        paths.append(_save(fig, out / fname))
    return paths


def _scene(results: dict[str, EpisodeResult]) -> str:
    return next(iter(results.values())).scenario.name


def _save(fig, path: Path) -> Path:
    import matplotlib.pyplot as plt

    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
