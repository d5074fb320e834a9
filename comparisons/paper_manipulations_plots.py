"""The figures of ``paper_manipulations.py`` (cf. the paper's Figures 12-14), drawn from
the outcomes' thinned time series (``extract``'s ``series``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from _common import outline, pyplot, save_figure
from paper_manipulations_tables import MODES

from vfix.scenarios import Scenario
from vfix.sim.batch import EpisodeOutcome

MODE_LABELS = {"apf": "repulsive only (apf)", "apf-guided": "repulsive + guiding (apf-guided)"}
MODE_COLOURS = {"apf": "tab:red", "apf-guided": "tab:blue"}
FIXTURE_NAMES = {"key4": "4 key positions", "key8": "8 key positions"}
PLOT_SEED = 0
# The manipulation lies in the base frame's y-z plane (x is constant): plot that plane.
PLANE = (1, 2)


def _series(outcomes: list[EpisodeOutcome], tag: str, mode: str) -> list[tuple[int, dict]]:
    return [
        (o.job.seed, o.extra["series"])
        for o in outcomes
        if o.job.tag == tag and o.job.controller == mode
    ]


def _seed0(outcomes: list[EpisodeOutcome], tag: str, mode: str) -> dict:
    plotted = _series(outcomes, tag, mode)
    return next((x for sd, x in plotted if sd == PLOT_SEED), plotted[0][1])


def _extra0(outcomes: list[EpisodeOutcome], tag: str) -> dict:
    return next(o.extra for o in outcomes if o.job.tag == tag and o.job.seed == PLOT_SEED)


def _plot_scene(ax, scenario: Scenario, fixture_vertices: np.ndarray) -> None:
    i, j = PLANE
    rng = np.random.default_rng(0)
    fx = 1e3 * outline(fixture_vertices[:, [i, j]])
    ax.fill(fx[:, 0], fx[:, 1], color="tab:blue", alpha=0.2, lw=0, label="fixture (seed 0)")
    ax.plot(fx[:, 0], fx[:, 1], color="tab:blue", lw=1.2)
    for organ in scenario.organs:
        ol = 1e3 * outline(organ.shape.sample_surface(600, rng)[:, [i, j]])
        ax.fill(ol[:, 0], ol[:, 1], color="tab:green", alpha=0.35, lw=0, label="organ")
    goals = np.array([g.position_m for g in scenario.operator.goals])
    ax.plot(1e3 * goals[0, i], 1e3 * goals[0, j], "o", color="k", ms=6, label="start")
    ax.plot(1e3 * goals[-1, i], 1e3 * goals[-1, j], "*", color="tab:orange", ms=14, label="goal")


def _line_frame(scenario: Scenario) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Start a [m], unit direction u of the hand's straight line and the unit e
    perpendicular to it in the plane of the manipulation, pointing up.
    """
    goals = np.array([g.position_m for g in scenario.operator.goals])
    a = goals[0]
    u = (goals[-1] - a) / np.linalg.norm(goals[-1] - a)
    e = np.array([0.0, 0.0, 1.0]) - u[2] * u
    return a, u, e / np.linalg.norm(e)


def _zoom_row(axes, outcomes, tag: str, scenario: Scenario, vertices: np.ndarray) -> None:
    """Each mode's trajectories, to scale, where the tip meets the fixture: around the
    first point of ``apf``'s seed 0 more than 2 mm above the hand's line.
    """
    i, j = PLANE
    a, u, e = _line_frame(scenario)
    tip = _seed0(outcomes, tag, "apf")["tip"]
    k = int(np.argmax((tip - a) @ e > 0.002))
    y0, z0 = 1e3 * tip[k, i], 1e3 * (a + ((tip[k] - a) @ u) * u)[j]
    for ax, mode in zip(axes, MODES, strict=True):
        _plot_scene(ax, scenario, vertices)
        for sd, x in _series(outcomes, tag, mode):
            bold = sd == PLOT_SEED
            colour = MODE_COLOURS[mode] if bold else "0.6"
            ax.plot(1e3 * x["tip"][:, i], 1e3 * x["tip"][:, j], color=colour,
                    lw=1.8 if bold else 0.5, zorder=3 if bold else 2)  # fmt: skip
        ref = 1e3 * _seed0(outcomes, tag, mode)["tip_reference"]
        ax.plot(ref[:, i], ref[:, j], ":", color=MODE_COLOURS[mode], lw=1.0)
        ax.set(xlim=(y0 - 25, y0 + 45), ylim=(z0 - 5, z0 + 30), xlabel="y [mm]")
        ax.set_aspect("equal", adjustable="box")
        ax.set_title(f"zoom where the tip meets the fixture (to scale): {mode}", fontsize=10)
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("z [mm]")


def plot_fig12(path: Path, outcomes: list[EpisodeOutcome], cases: dict, tag: str) -> Path:
    """Top: tip trajectories, one panel per mode (cf. the paper's Figure 12). Middle: the
    same, zoomed where the tip meets the fixture. Bottom: the deviation from the hand's
    line against the position along it, and the tip's speed, both modes overlaid.
    """
    plt = pyplot()
    i, j = PLANE
    scenario = cases[tag]["scenario"]
    vertices = _extra0(outcomes, tag)["fixture_vertices"]
    fig = plt.figure(figsize=(13, 12.5))
    grid = fig.add_gridspec(3, 2, height_ratios=(1.0, 1.0, 1.1))
    top = [fig.add_subplot(grid[0, 0])]
    top.append(fig.add_subplot(grid[0, 1], sharex=top[0], sharey=top[0]))
    zoom = [fig.add_subplot(grid[1, 0])]
    zoom.append(fig.add_subplot(grid[1, 1], sharex=zoom[0], sharey=zoom[0]))
    dev_ax, speed_ax = fig.add_subplot(grid[2, 0]), fig.add_subplot(grid[2, 1])
    a, u, e = _line_frame(scenario)
    along_fx = 1e3 * (vertices - a) @ u
    for ax, mode in zip(top, MODES, strict=True):
        plotted, seed0 = _series(outcomes, tag, mode), _seed0(outcomes, tag, mode)
        _plot_scene(ax, scenario, vertices)
        for _, x in plotted:
            ax.plot(1e3 * x["tip"][:, i], 1e3 * x["tip"][:, j], color="0.6", lw=0.6)
        ref, tip = 1e3 * seed0["tip_reference"], 1e3 * seed0["tip"]
        ax.plot(ref[:, i], ref[:, j], ":", color=MODE_COLOURS[mode], lw=1.0, label="hand (seed 0)")
        ax.plot(tip[:, i], tip[:, j], color=MODE_COLOURS[mode], lw=1.8, label="tip (seed 0)")
        ax.plot([], [], color="0.6", lw=0.6, label=f"tip, {len(plotted)} seeds")
        ax.set_title(MODE_LABELS[mode])
        ax.set_xlabel("y [mm]")
        ax.set_aspect("equal", adjustable="box")
        ax.grid(alpha=0.3)
    top[0].set_ylabel("z [mm]")
    top[1].legend(fontsize=7, loc="lower right", ncol=2)
    _zoom_row(zoom, outcomes, tag, scenario, vertices)
    for mode in MODES:
        c = MODE_COLOURS[mode]
        for sd, x in _series(outcomes, tag, mode):
            rel = x["tip"] - a
            s, h = 1e3 * rel @ u, 1e3 * rel @ e
            bold = sd == PLOT_SEED
            dev_ax.plot(s, h, color=c, lw=1.6 if bold else 0.5, alpha=1.0 if bold else 0.35,
                        label=f"{mode}, seed 0 (thin: other seeds)" if bold else None)  # fmt: skip
            v = 1e3 * np.linalg.norm(np.diff(x["tip"], axis=0), axis=1) / np.diff(x["t"])
            speed_ax.plot(x["t"][1:], v, color=c, lw=1.4 if bold else 0.4,
                          alpha=1.0 if bold else 0.3, label=mode if bold else None)  # fmt: skip
    dev_ax.axvspan(along_fx.min(), along_fx.max(), color="tab:blue", alpha=0.1,
                   label="fixture's extent along the line")  # fmt: skip
    dev_ax.axhline(0.0, color="k", lw=0.8, ls=":", label="the hand's line")
    dev_ax.set_xlabel("position along the hand's line [mm]")
    dev_ax.set_ylabel("tip above the hand's line [mm]")
    dev_ax.set_title("Deviation from the intended path (vertical axis stretched)")
    dev_ax.grid(alpha=0.3)
    dev_ax.legend(fontsize=7, loc="upper left")
    speed_ax.set_xlabel("t [s]")
    speed_ax.set_ylabel("tip speed [mm/s]")
    speed_ax.set_ylim(bottom=0.0)
    speed_ax.set_title("Tip speed (tremor 9 Hz on both)")
    speed_ax.grid(alpha=0.3)
    speed_ax.legend(fontsize=8, loc="upper right")
    fx = cases[tag]["fixture"]
    fig.suptitle(
        "Tip trajectories in the plane of the manipulation (cf. paper Fig. 12), "
        f"{FIXTURE_NAMES[fx]}, d_th = {scenario.threshold_m * 100:g} cm"
    )
    return save_figure(fig, path)


def plot_fig13(path: Path, outcomes: list[EpisodeOutcome], cases: dict, tag: str) -> Path:
    """Force at the tip against time for seed 0, one panel per mode (cf. Figure 13)."""
    plt = pyplot()
    limit = _extra0(outcomes, tag)["max_force_n"]
    fig, axes = plt.subplots(1, 2, figsize=(13, 4.2), sharey=True)
    peak = 0.0
    for ax, mode in zip(axes, MODES, strict=True):
        x = _seed0(outcomes, tag, mode)
        t, master = x["t"], np.linalg.norm(x["master"], axis=1)
        peak = max(peak, float(master.max()))
        ax.plot(t, master, color="k", lw=1.6, label="|F| master")
        ax.plot(t, np.linalg.norm(x["repulsive"], axis=1), color="tab:red", lw=1.0,
                ls="--", label="|F_r / k| repulsive")  # fmt: skip
        ax.plot(t, np.linalg.norm(x["guiding"], axis=1), color="tab:blue", lw=1.0,
                label="|F_g / k| guiding")  # fmt: skip
        ax.set_title(MODE_LABELS[mode])
        ax.set_xlabel("t [s]")
        ax.grid(alpha=0.3)
    for ax in axes:
        if peak > 0.8 * limit:
            ax.axhline(limit, color="0.3", ls=":", lw=0.9, label=f"master limit {limit:g} N")
        ax.set_ylim(bottom=0.0)
        ax.legend(fontsize=8)
    axes[0].set_ylabel("force at the tip [N]")
    fig.suptitle(
        f"Virtual force at the tip, seed {PLOT_SEED}, {FIXTURE_NAMES[cases[tag]['fixture']]} "
        "(cf. paper Fig. 13)"
    )
    return save_figure(fig, path)


def plot_fig14(path: Path, outcomes: list[EpisodeOutcome], cases: dict, tag: str) -> Path:
    """The instrument's minimum distance to the fixture against time (the paper's Fig. 14
    quantity), one panel per mode, and both modes' seed 0 together; the whole arm's
    distance (judge) dashed. Distance axes from 0.
    """
    plt = pyplot()
    d_th = cases[tag]["scenario"].threshold_m
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.4), sharey=True)
    for ax, mode in zip(axes[:2], MODES, strict=True):
        for sd, x in _series(outcomes, tag, mode):
            d = 1e3 * x["instrument_distance"]
            if sd == PLOT_SEED:
                arm = np.where(np.isfinite(x["fixture_distance"]), x["fixture_distance"], np.nan)
                ax.plot(x["t"], 1e3 * arm, color="k", lw=1.0, ls="--",
                        label="whole arm (judge), seed 0", zorder=4)  # fmt: skip
                ax.plot(x["t"], d, color=MODE_COLOURS[mode], lw=1.8, zorder=3,
                        label="instrument, seed 0")  # fmt: skip
            else:
                ax.plot(x["t"], d, color="0.6", lw=0.6)
        ax.plot([], [], color="0.6", lw=0.6, label="instrument, other seeds")
        ax.set_title(MODE_LABELS[mode])
    for mode in MODES:
        x = _seed0(outcomes, tag, mode)
        axes[2].plot(x["t"], 1e3 * x["instrument_distance"], color=MODE_COLOURS[mode], lw=1.6,
                     label=f"{mode}, seed 0")  # fmt: skip
    axes[2].set_title("instrument, both modes (seed 0)")
    for ax in axes:
        ax.axhline(1e3 * d_th, color="k", ls=":", lw=0.8, label="d_th")
        ax.set_xlabel("t [s]")
        ax.set_ylim(bottom=0.0)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="lower right")
    axes[0].set_ylabel("min distance to the fixture [mm]")
    fig.suptitle(
        "Minimum distance between the instrument (shaft inside the body) and the fixture "
        f"(cf. paper Fig. 14), {FIXTURE_NAMES[cases[tag]['fixture']]}"
    )
    return save_figure(fig, path)


def _box_faces(shape) -> list[np.ndarray]:
    s = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)])
    c = shape.to_base(s * shape.half_extents)
    quads = ((0, 1, 3, 2), (4, 5, 7, 6), (0, 1, 5, 4), (2, 3, 7, 6), (0, 2, 6, 4), (1, 3, 7, 5))
    return [c[list(q)] for q in quads]


def plot_fixtures(path: Path, outcomes: list[EpisodeOutcome], cases: dict, tags: dict) -> Path:
    """The organ and each fixture variant (seed 0) in 3-D, with the key points."""
    plt = pyplot()
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    fig = plt.figure(figsize=(6.0 * len(tags), 5.2))
    for n, (fx, tag) in enumerate(tags.items()):
        ax = fig.add_subplot(1, len(tags), n + 1, projection="3d")
        scenario, extra = cases[tag]["scenario"], _extra0(outcomes, tag)
        organ = scenario.organ(scenario.fixtures[0].organ).shape
        faces = [1e3 * f for f in _box_faces(organ)]
        ax.add_collection3d(Poly3DCollection(faces, color="tab:green", alpha=0.25, lw=0.5,
                                             edgecolor="darkgreen"))  # fmt: skip
        v, tri = 1e3 * extra["fixture_vertices"], extra["fixture_triangles"]
        ax.add_collection3d(Poly3DCollection(v[tri], color="tab:blue", alpha=0.35, lw=0.3,
                                             edgecolor="navy"))  # fmt: skip
        ax.scatter(*(1e3 * extra["key_points"]).T, color="k", s=18, depthshade=False)
        lo, hi = (
            np.minimum(np.min(faces, axis=(0, 1)), v.min(axis=0)) - 5,
            np.maximum(np.max(faces, axis=(0, 1)), v.max(axis=0)) + 5,
        )
        mid, r = (lo + hi) / 2, (hi - lo).max() / 2
        ax.set(xlim=(mid[0] - r, mid[0] + r), ylim=(mid[1] - r, mid[1] + r),
               zlim=(mid[2] - r, mid[2] + r))  # fmt: skip
        ax.set(xlabel="x [mm]", ylabel="y [mm]", zlabel="z [mm]")
        ax.view_init(elev=22, azim=-60)
        cov = extra["coverage"]
        ax.set_title(
            f"{FIXTURE_NAMES[fx]}: fixture (blue) over the organ (green)\n"
            f"seed 0: thinnest width {1e3 * extra['fixture_thickness_m']:.2f} mm, "
            f"coverage {100 * cov:.1f} %",
            fontsize=10,
        )
    trocar_z = 1e3 * next(iter(cases.values()))["scenario"].trocar_in_base[2]
    fig.suptitle(
        f"The fixtures (black: their key points, the merged marks; the trocar is above, at "
        f"z = {trocar_z:.0f} mm)"
    )
    return save_figure(fig, path)


def plot_by_intent(path: Path, outcomes: list[EpisodeOutcome], cases: dict, fx: str) -> Path:
    """Seed 0's trajectory at every intent height: rows = modes, columns = heights."""
    plt = pyplot()
    i, j = PLANE
    tags = sorted((t for t, c in cases.items() if c["fixture"] == fx and "/offset" in t),
                  key=lambda t: cases[t]["offset_m"])  # fmt: skip
    fig, axes = plt.subplots(
        2, len(tags), figsize=(5.2 * len(tags), 5.4), sharex=True, sharey=True, squeeze=False
    )
    for c, tag in enumerate(tags):
        for r, mode in enumerate(MODES):
            ax, x = axes[r, c], _seed0(outcomes, tag, mode)
            _plot_scene(ax, cases[tag]["scenario"], _extra0(outcomes, tag)["fixture_vertices"])
            ref, tip = 1e3 * x["tip_reference"], 1e3 * x["tip"]
            ax.plot(ref[:, i], ref[:, j], ":", color=MODE_COLOURS[mode], lw=1.0, label="hand")
            ax.plot(tip[:, i], tip[:, j], color=MODE_COLOURS[mode], lw=1.6, label="tip")
            ax.set_title(f"{mode}, intent {1e3 * cases[tag]['offset_m']:+g} mm", fontsize=10)
            ax.set_aspect("equal", adjustable="box")
            ax.grid(alpha=0.3)
            if r == 1:
                ax.set_xlabel("y [mm]")
            if c == 0:
                ax.set_ylabel("z [mm]")
    axes[0, 0].legend(fontsize=7, loc="lower left", ncol=2)
    fig.suptitle(
        f"Seed {PLOT_SEED}, {FIXTURE_NAMES[fx]}: the hand's intent line lower (through the "
        "organ) to higher"
    )
    return save_figure(fig, path)


def _errorbar(ax, sel: list[dict], xkey: str, key: str, **kw) -> None:
    x = [r[xkey] for r in sel]
    y = np.array([r[f"{key}_mean"] for r in sel], dtype=float)
    lo = np.array([r[f"{key}_min"] for r in sel], dtype=float)
    hi = np.array([r[f"{key}_max"] for r in sel], dtype=float)
    kw.setdefault("ls", "-")
    ax.errorbar(x, y, yerr=np.vstack([y - lo, hi - y]), fmt="o", capsize=4, **kw)


def plot_claim(path: Path, rows: list[dict], fixtures: tuple[str, ...]) -> Path:
    """Oscillations, time to goal and jerk against intent height (top, both fixtures) and
    guiding gain (bottom, the primary fixture): mean over seeds with the min-max range.
    """
    plt = pyplot()
    metrics = (
        ("oscillations", "instrument distance oscillations"),
        ("time_to_goal_s", "time to goal [s]"),
        ("jerk_rms", "jerk RMS [m/s^3]"),
    )
    fig, axes = plt.subplots(2, 3, figsize=(14, 7.5))
    offsets = [r for r in rows if "/offset" in r["case"]]
    for col, (key, label) in enumerate(metrics):
        ax = axes[0, col]
        for fx, mode in ((f, m) for f in fixtures for m in MODES):
            sel = sorted((r for r in offsets if (r["fixture"], r["mode"]) == (fx, mode)),
                         key=lambda r: r["intent_offset_mm"])  # fmt: skip
            _errorbar(ax, sel, "intent_offset_mm", key, color=MODE_COLOURS[mode],
                      ls="-" if fx == fixtures[0] else "--", mfc="w" if fx != fixtures[0] else None,
                      label=f"{mode}, {FIXTURE_NAMES[fx]}")  # fmt: skip
        ax.set_xlabel("intent height vs the organ's top [mm]")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
        ax = axes[1, col]
        fx = fixtures[0]
        guided = sorted(
            (r for r in rows if r["fixture"] == fx and r["mode"] == "apf-guided"
             and r["intent_offset_mm"] == 0),
            key=lambda r: r["guiding_gain"],
        )  # fmt: skip
        base = next((r for r in offsets if (r["fixture"], r["mode"], r["intent_offset_mm"])
                     == (fx, "apf", 0)), None)  # fmt: skip
        _errorbar(ax, guided, "guiding_gain", key, color=MODE_COLOURS["apf-guided"],
                  label="repulsive + guiding")  # fmt: skip
        if base is not None:
            ax.axhline(base[f"{key}_mean"], color=MODE_COLOURS["apf"], ls="--",
                       label="repulsive only (no gain)")  # fmt: skip
        ax.set_xscale("log")
        # Ticks at the gains run, in plain numbers: log-axis minor labels overlap here.
        ax.set_xticks([r["guiding_gain"] for r in guided])
        ax.set_xticklabels([f"{r['guiding_gain']:g}" for r in guided])
        ax.minorticks_off()
        ax.set_xlabel(f"guiding gain gamma [N m s] (intent 0, {FIXTURE_NAMES[fx]})")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    for ax in axes.flat:  # from 0: the differences are small next to the values
        ax.set_ylim(bottom=0.0)
    axes[0, 0].legend(fontsize=7)
    axes[1, 0].legend(fontsize=8)
    fig.suptitle("The paper's claim in numbers: mean over seeds, bars = min-max (axes from 0)")
    return save_figure(fig, path)


def plot_all(
    out: Path, outcomes: list[EpisodeOutcome], cases: dict, rows: list[dict], fixtures
) -> dict[str, Path]:
    """Every figure; the primary fixture's Figs 12-14 without suffix, the others' with
    ``_<fixture>``. Returns {name: path}.
    """
    tag0 = {fx: f"{fx}/offset+0mm" for fx in fixtures if f"{fx}/offset+0mm" in cases}
    paths = {}
    for fx, tag in tag0.items():
        sfx = "" if fx == fixtures[0] else f"_{fx}"
        paths[f"fig12{sfx}"] = plot_fig12(out / f"fig12_trajectory{sfx}.png", outcomes, cases, tag)
        paths[f"fig13{sfx}"] = plot_fig13(out / f"fig13_force{sfx}.png", outcomes, cases, tag)
        paths[f"fig14{sfx}"] = plot_fig14(out / f"fig14_distance{sfx}.png", outcomes, cases, tag)
    paths["fixtures"] = plot_fixtures(out / "fig_fixtures.png", outcomes, cases, tag0)
    paths["by_intent"] = plot_by_intent(
        out / "trajectories_by_intent.png", outcomes, cases, fixtures[0]
    )
    paths["claim"] = plot_claim(out / "claim_metrics.png", rows, fixtures)
    return paths
