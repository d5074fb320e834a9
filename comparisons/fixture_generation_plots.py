"""The figures of ``fixture_generation.py``: coverage against the number of marked points
(per noise and organ), and one fixture picture per organ.
"""

from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np
from _common import pyplot, save_figure

from vfix.fixtures import Fixture, coverage
from vfix.fixtures.marking import MarkedPoints
from vfix.fixtures.picture import plot_fixture_generation
from vfix.geometry import Shape


def plot_coverage(path: Path, rows: list[dict], config: dict) -> Path:
    """Grid: rows = noise levels, columns = organs; mean coverage vs n_points per
    inflation, with the seeds' min-max band.
    """
    plt = pyplot()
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
    return save_figure(fig, path, bbox_inches=None)


def plot_pictures(
    out: Path,
    pictures: dict[str, tuple[MarkedPoints, Fixture]],
    organs: dict[str, Shape],
    coverage_samples: int,
) -> dict[str, Path]:
    """``fixture_<organ>.png`` per organ: its marks, key points and fixture over the
    organ's surface, titled with the coverage. Returns {name: path}.
    """
    paths = {}
    rng = np.random.default_rng(0)
    for organ_name, (marked, fx) in pictures.items():
        cov = coverage(fx, organs[organ_name], n_samples=coverage_samples, seed=0)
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
    return paths
