"""The figures of ``paper_stomach.py``: renders, trajectories, forces, distances.

Each function takes ``seed0``: controller name -> the worker extract of one episode (the
plotted seed), and writes one PNG.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from _common import outline, pyplot, save_figure

from vfix.scenarios import Scenario

COLOURS = {"apf": "tab:red", "apf-guided": "tab:blue", "qp": "tab:green"}
PLANES = ((0, 1, "top view"), (0, 2, "side view"))


def plot_renders(path: Path, images: list[tuple[str, np.ndarray]], what: str) -> Path:
    """The MuJoCo images side by side (cf. the paper's screenshots, Figs. 15-17)."""
    plt = pyplot()
    fig, axes = plt.subplots(1, len(images), figsize=(6.4 * len(images), 5.2))
    for ax, (title, image) in zip(axes, images, strict=True):
        ax.imshow(image)
        ax.set_title(title, fontsize=11)
        ax.axis("off")
    fig.suptitle(
        f"MuJoCo renders, {what}: liver (brown), gallbladder (green), stomach (pink) with the "
        "lesion (red), pancreas (yellow), spleen (purple)",
        y=1.03,
    )
    return save_figure(fig, path)


def plot_trajectory(path: Path, seed0: dict, scenario: Scenario, seed: int) -> Path:
    """Tip paths over the organs and the fixtures, top and side views (projections), one
    column per controller (cf. the paper's Fig. 17, in the layout of its Fig. 12).
    """
    plt = pyplot()
    rng = np.random.default_rng(0)
    organs = [(o, o.shape.sample_surface(800, rng)) for o in scenario.organs]
    fig, axes = plt.subplots(2, len(seed0), figsize=(5.2 * len(seed0), 9.5), squeeze=False)
    paths = np.vstack([1e3 * x["series"][k] for x in seed0.values() for k in ("tip", "ref")])
    lo, hi = paths.min(axis=0) - 25, paths.max(axis=0) + 25  # the same limits in every column
    for col, (c, x) in enumerate(seed0.items()):
        tip, ref = 1e3 * x["series"]["tip"], 1e3 * x["series"]["ref"]
        for row, (i, j, view) in enumerate(PLANES):
            ax = axes[row, col]
            for o, pts in organs:
                ol = 1e3 * outline(pts[:, [i, j]])
                ax.fill(*ol.T, color="tab:green" if o.protected else "tab:red", alpha=0.25, lw=0)
                if o.name != "stomach":  # it shares its centre with the lesion
                    ax.annotate(o.name, ol[:-1].mean(axis=0), fontsize=7, color="0.3", ha="center")
            for v in x["vertices"]:
                ax.plot(*(1e3 * outline(v[:, [i, j]])).T, "--", color="tab:blue", lw=0.7)
            ax.plot(ref[:, i], ref[:, j], ":", color="0.4", lw=1.0, label="hand's reference")
            ax.plot(tip[:, i], tip[:, j], color=COLOURS[c], lw=1.5, label="tip")
            goals = 1e3 * np.array([g.position_m for g in scenario.operator.goals])
            ax.plot(goals[:, i], goals[:, j], "*", color="tab:orange", ms=10, label="hand's goals")
            ax.set(xlim=(lo[i], hi[i]), ylim=(lo[j], hi[j]), aspect="equal")
            ax.set(xlabel=f"{'xyz'[i]} [mm]", ylabel=f"{'xyz'[j]} [mm]", title=f"{c}: {view}")
            ax.grid(alpha=0.3)
    axes[1, 0].plot([], [], "--", color="tab:blue", lw=0.7, label="fixture outlines")
    axes[1, 0].legend(fontsize=7, loc="upper right")
    fig.suptitle(
        f"Stomach scene, seed {seed}: tip paths (green: protected organs, red: stomach and "
        f"lesion; projections), d_th = {1e3 * scenario.threshold_m:g} mm"
    )
    return save_figure(fig, path)


def plot_force(path: Path, runs: dict, scenario: Scenario, seed: int, saturation_n: float) -> Path:
    """Force at the tip against time for the APF controllers (cf. Fig. 13): the master's
    saturated force, the law's raw force and its repulsive and guiding parts, for ``seed``
    (top) and the seed with the largest raw peak (bottom); ``runs``: (controller, seed) ->
    extract. Log axis: the raw peaks lie far above the saturation.
    """
    plt = pyplot()
    apfs = sorted({c for c, _ in runs if c.startswith("apf")})
    fig, axes = plt.subplots(2, len(apfs), figsize=(6.5 * len(apfs), 8), sharex=True)
    curves = (
        ("raw", "raw |sum F/k| (unsaturated)", "0.55", "--", 1.2),
        ("master", "master |F| (saturated)", "k", "-", 1.2),
        ("rep", "repulsive |F_r/k|", "tab:red", "-", 0.8),
        ("gui", "guiding |F_g/k|", "tab:blue", "-", 0.8),
    )
    for col, c in enumerate(apfs):
        worst = max((sd for k, sd in runs if k == c), key=lambda sd: runs[(c, sd)]["raw_peak_n"])
        for row, (sd, what) in enumerate(((seed, ""), (worst, ", the largest raw peak"))):
            ax, s = axes[row, col], runs[(c, sd)]["series"]
            for key, label, colour, ls, lw in curves:
                ax.plot(s["t"], s[key], ls, color=colour, lw=lw, label=label)
            ax.axhline(
                saturation_n, color="tab:purple", ls=":", label=f"saturation {saturation_n:g} N"
            )
            for f in scenario.scheduled_fixtures:
                ax.axvline(f.t_s, color="tab:cyan", lw=0.8, label=f"{f.name} added")
            ax.set_yscale("log")
            ax.set_ylim(1e-2, None)
            ax.set(ylabel="force at the tip [N], log axis", title=f"{c}, seed {sd}{what}")
            ax.grid(alpha=0.3)
        axes[1, col].set_xlabel("t [s]")
    axes[0, 0].legend(fontsize=7, loc="upper left")
    fig.suptitle(
        "Force fed back to the master (peak per 5 ms; below 0.01 N not shown; qp renders none)"
    )
    return save_figure(fig, path)


def plot_distance(path: Path, seed0: dict, scenario: Scenario, seed: int) -> Path:
    """The instrument's distance to each fixture (top, from the shaft's surface: the
    paper's Fig. 14 measures from its axis, 4 mm more)
    and its clearance to each organ with the whole arm's (bottom), against time.
    """
    plt = pyplot()
    d_th, top = 1e3 * scenario.threshold_m, 3e3 * scenario.threshold_m
    fig, axes = plt.subplots(2, len(seed0), figsize=(5.4 * len(seed0), 7.5), sharex=True)
    for col, (c, x) in enumerate(seed0.items()):
        s = x["series"]
        for row, (key, names) in enumerate((("inst", x["fixtures"]), ("clear", x["organs"]))):
            ax = axes[row, col]
            y = np.where(np.isfinite(s[key]), 1e3 * s[key], np.nan)
            for j, name in enumerate(names):
                ax.plot(s["t"], y[:, j], lw=1.0, label=name)
            if row == 0:
                ax.axhline(d_th, color="k", ls=":", lw=0.8, label="d_th")
                ax.set_title(f"{c}: instrument to each fixture", fontsize=10)
            else:
                ax.plot(s["t"], 1e3 * s["arm_clear"], "k--", lw=0.8, label="whole arm (judge)")
                ax.set_title(f"{c}: instrument to each organ (MuJoCo)", fontsize=10)
            ax.axhline(0.0, color="0.3", lw=0.6)
            ax.set_ylim(min(0.0, 1.1 * np.nanmin(y)), top)
            ax.grid(alpha=0.3)
        axes[1, col].set_xlabel("t [s]")
    axes[0, 0].set_ylabel("distance [mm]")
    axes[1, 0].set_ylabel("clearance [mm]")
    axes[0, 0].legend(fontsize=7, loc="lower left")
    axes[1, 0].legend(fontsize=7, loc="lower left")
    fig.suptitle(
        f"Seed {seed}: distances against time (axes cut at {top:g} mm; vf_gallbladder "
        "exists from t = 2 s)"
    )
    return save_figure(fig, path)
