"""Every controller on every shipped scenario: safety, task, smoothness, haptics, cost.

The paper's APF controller (``apf``, ``apf-guided``) and the library's alternatives (the
QP filter on the whole arm ``qp``, on the shaft only ``qp-tip``, with a haptic proxy
``qp-haptic``, and the same task in placo's solver ``placo``) run on each scenario of
``scenarios/`` with 10 seeds, judged by MuJoCo (never by the controller itself):

- safety: judge collisions with protected organs (contact events, whole arm), fixture
  penetration (whole arm), minimum clearance to the organs, lateral RCM error;
- task: goal reached, time to goal, path length of the tip;
- smoothness: tip jerk RMS (10 ms samples), distance oscillations below d_th;
- haptics: the force rendered on the master (max, RMS; 0 for the pure filters);
- cost: ``Controller.step`` wall time per cycle (median, p99) [us].

Design choices (and why):

- Seeds change the marking noise of every marked fixture and, where the scenario has
  them, the hand's force noise and tremor (stomach, paper_manipulations); scenarios
  without hand noise differ between seeds only by their fixtures.
- A pool of 2 processes (the machine has 2 cores) runs the jobs (scenario, controller,
  seed) in a fixed order with ``imap``; outcomes are sorted by (scenario, controller,
  seed). Timing columns measure the machine while the other process runs, so they are
  a little higher than ``vfix bench controller`` and change between runs; everything
  else is deterministic, and the script checks it by rerunning a few episodes in this
  process and comparing every non-timing metric.
- Aggregation over seeds: collisions summed (and the number of episodes with any),
  penetration / RCM error worst case, clearance minimum, time to goal mean over the
  seeds that reached the goal, jerk median (its tail is long), the rest means; step
  time: median over episodes of the per-episode median and p99. The headline table
  aggregates over every scenario and seed; its time to goal is the mean over the
  (scenario, seed) episodes every controller finished, so no controller is favoured by
  skipping the hard ones.

Run ``python comparisons/controllers.py`` (about 10 min on 2 idle cores; ``--seeds N`` for
fewer) or ``--quick`` (one scenario, one seed). Results go to
``comparisons/results/controllers/``: ``results.md``, ``results.csv`` (per scenario and
controller, plus ``all`` rows), ``episodes.csv`` (one row per episode),
``trajectory_<scenario>.png``, ``distribution_time_to_goal.png``,
``distribution_min_clearance.png``, ``step_time.png``.
"""

from __future__ import annotations

import argparse
import csv
import itertools
import time
from pathlib import Path

import numpy as np

from vfix.control import CONTROLLER_NAMES
from vfix.scenarios import load_scenario, shipped_scenarios
from vfix.sim.batch import EpisodeJob, EpisodeOutcome, non_timing, run_batch, run_job
from vfix.sim.results import EpisodeResult

DEFAULT_OUT = Path(__file__).resolve().parent / "results" / "controllers"
SEEDS = tuple(range(10))
PLOT_SEED = 0
PROCESSES = 2
TRACE_STRIDE = 10  # overlay trajectories keep every 10th cycle (10 ms)
QUICK = {"scenarios": ("paper_manipulations",), "seeds": (0,)}
COLOURS = dict(
    zip(
        CONTROLLER_NAMES,
        ("tab:red", "tab:orange", "tab:purple", "tab:blue", "tab:cyan", "tab:green"),
        strict=False,
    )
)

EPISODE_FIELDS = (
    "scenario",
    "controller",
    "seed",
    "judge_collisions",
    "judge_collision_cycles",
    "max_penetration_mm",
    "min_clearance_mm",
    "min_fixture_distance_mm",
    "max_rcm_error_mm",
    "goal_reached",
    "time_to_goal_s",
    "final_tip_error_mm",
    "path_length_m",
    "jerk_rms",
    "distance_oscillations",
    "master_force_max_n",
    "master_force_rms_n",
    "step_time_median_us",
    "step_time_p99_us",
    "step_time_max_us",
    "episode_wall_s",
)
CSV_FIELDS = (
    "scenario",
    "controller",
    "n_episodes",
    "collision_episodes",
    "judge_collisions",
    "max_penetration_mm",
    "min_clearance_mm",
    "max_rcm_error_mm",
    "goals_reached",
    "time_to_goal_s_mean",
    "time_to_goal_s_common_mean",
    "common_episodes",
    "path_length_m_mean",
    "jerk_rms_median",
    "oscillations_mean",
    "master_force_max_n_mean",
    "master_force_rms_n_mean",
    "step_time_median_us",
    "step_time_p99_us",
    "step_time_p99_max_us",
)
#: Columns of results.csv / episodes.csv that measure the machine (differ between runs).
TIMING_FIELDS = (
    "step_time_median_us",
    "step_time_p99_us",
    "step_time_p99_max_us",
    "step_time_max_us",
    "episode_wall_s",
)


def trace(result: EpisodeResult) -> dict | None:
    """Worker-side extract for the overlays: the thinned tip path and the fixtures of
    the plotted seed (None for the other seeds)."""
    if result.seed != PLOT_SEED:
        return None
    return {
        "tip": result.log.tip[::TRACE_STRIDE].copy(),
        "fixtures": [f.vertices.copy() for f in result.fixtures],
    }


def make_jobs(scenarios: list[Path], seeds: tuple[int, ...]) -> list[EpisodeJob]:
    """(scenario, controller, seed) jobs, in that nested order."""
    return [
        EpisodeJob(str(path), controller, seed, tag=path.stem, post=trace)
        for path, controller, seed in itertools.product(scenarios, CONTROLLER_NAMES, seeds)
    ]


def _mm(x: float | None) -> float | None:
    return None if x is None else round(1e3 * x, 4)


def episode_row(o: EpisodeOutcome) -> dict:
    """One CSV row per episode."""
    m = o.metrics
    return {
        "scenario": o.scenario_name,
        "controller": o.job.controller,
        "seed": o.job.seed,
        "judge_collisions": m["judge_collisions"],
        "judge_collision_cycles": m["judge_collision_cycles"],
        "max_penetration_mm": _mm(m["max_fixture_penetration_m"]),
        "min_clearance_mm": _mm(m["min_clearance_m"]),
        "min_fixture_distance_mm": _mm(m["min_fixture_distance_m"]),
        "max_rcm_error_mm": _mm(m["max_rcm_error_m"]),
        "goal_reached": m["goal_reached"],
        "time_to_goal_s": m["time_to_goal_s"],
        "final_tip_error_mm": _mm(m["final_tip_error_m"]),
        "path_length_m": round(m["path_length_m"], 6),
        "jerk_rms": round(m["jerk_rms"], 6),
        "distance_oscillations": m["distance_oscillations"],
        "master_force_max_n": round(m["master_force_max_n"], 6),
        "master_force_rms_n": round(m["master_force_rms_n"], 6),
        "step_time_median_us": round(m["step_time_us"]["median"], 2),
        "step_time_p99_us": round(m["step_time_us"]["p99"], 2),
        "step_time_max_us": round(m["step_time_us"]["max"], 2),
        "episode_wall_s": round(o.wall_time_s, 3),
    }


def _mean(values) -> float | None:
    v = [x for x in values if x is not None]
    return float(np.mean(v)) if v else None


def _r(x: float | None, nd: int = 4) -> float | None:
    return None if x is None else round(x, nd)


def aggregate(group: list[dict], common: set[tuple[str, int]]) -> dict:
    """The aggregated numbers of some episodes (see the module docstring)."""
    reached = [e for e in group if e["goal_reached"]]
    in_common = [e for e in group if (e["scenario"], e["seed"]) in common]
    clearances = [e["min_clearance_mm"] for e in group if e["min_clearance_mm"] is not None]
    return {
        "n_episodes": len(group),
        "collision_episodes": sum(e["judge_collisions"] > 0 for e in group),
        "judge_collisions": sum(e["judge_collisions"] for e in group),
        "max_penetration_mm": max(e["max_penetration_mm"] for e in group),
        "min_clearance_mm": min(clearances) if clearances else None,
        "max_rcm_error_mm": max(e["max_rcm_error_mm"] for e in group),
        "goals_reached": len(reached),
        "time_to_goal_s_mean": _r(_mean(e["time_to_goal_s"] for e in reached)),
        "time_to_goal_s_common_mean": _r(_mean(e["time_to_goal_s"] for e in in_common)),
        "common_episodes": len(in_common),
        "path_length_m_mean": _r(_mean(e["path_length_m"] for e in group)),
        "jerk_rms_median": _r(float(np.median([e["jerk_rms"] for e in group])), 3),
        "oscillations_mean": _r(_mean(e["distance_oscillations"] for e in group), 3),
        "master_force_max_n_mean": _r(_mean(e["master_force_max_n"] for e in group)),
        "master_force_rms_n_mean": _r(_mean(e["master_force_rms_n"] for e in group)),
        "step_time_median_us": _r(float(np.median([e["step_time_median_us"] for e in group])), 2),
        "step_time_p99_us": _r(float(np.median([e["step_time_p99_us"] for e in group])), 2),
        "step_time_p99_max_us": max(e["step_time_p99_us"] for e in group),
    }


def summarise(episodes: list[dict]) -> list[dict]:
    """Rows per (scenario, controller), then ``all`` rows per controller."""
    controllers = sorted({e["controller"] for e in episodes})
    finished: dict[tuple[str, int], set[str]] = {}
    for e in episodes:
        if e["goal_reached"]:
            finished.setdefault((e["scenario"], e["seed"]), set()).add(e["controller"])
    common = {k for k, v in finished.items() if v == set(controllers)}
    groups: dict[tuple[str, str], list[dict]] = {}
    for e in episodes:
        groups.setdefault((e["scenario"], e["controller"]), []).append(e)
    rows = [
        {"scenario": s, "controller": c, **aggregate(g, common)}
        for (s, c), g in sorted(groups.items())
    ]
    for c in controllers:
        group = [e for e in episodes if e["controller"] == c]
        rows.append({"scenario": "all", "controller": c, **aggregate(group, common)})
    return rows


def write_csv(path: Path, rows: list[dict], fields: tuple[str, ...]) -> None:
    """Write ``rows`` with the columns ``fields`` (None as an empty cell)."""
    with path.open("w", newline="", encoding="utf-8") as fh:
        writer = csv.DictWriter(fh, fieldnames=fields, lineterminator="\n")
        writer.writeheader()
        writer.writerows([{k: ("" if r[k] is None else r[k]) for k in fields} for r in rows])


def check_determinism(outcomes: list[EpisodeOutcome], n_reruns: int) -> list[dict]:
    """Rerun ``n_reruns`` episodes (spread over the batch) in this process; per rerun,
    the non-timing metrics that differ from the pool's (empty: identical)."""
    picks = sorted({round(i * (len(outcomes) - 1) / max(n_reruns - 1, 1)) for i in range(n_reruns)})
    checks = []
    for i in picks:
        first = outcomes[i]
        again = run_job(first.job)
        a, b = non_timing(first.metrics), non_timing(again.metrics)
        diff = sorted(k for k in a if a[k] != b.get(k))
        checks.append(
            {
                "scenario": first.scenario_name,
                "controller": first.job.controller,
                "seed": first.job.seed,
                "differing": diff,
                "values": {k: (a[k], b.get(k)) for k in diff},
            }
        )
    return checks


# --- markdown ---------------------------------------------------------------------------


def _short(x) -> str:
    return f"{x:.12g}" if isinstance(x, float) else str(x)


def _max_relative_difference(checks: list[dict]) -> float:
    """Largest |a - b| / max(|a|, |b|) over the differing numeric metrics of ``checks``."""
    worst = 0.0
    for c in checks:
        for a, b in c["values"].values():
            if isinstance(a, float) and isinstance(b, float):
                worst = max(worst, abs(a - b) / max(abs(a), abs(b), 1e-300))
            else:
                worst = float("inf")  # a count, a flag or None changed
    return worst


def _f(x, fmt: str) -> str:
    return "-" if x is None else format(x, fmt)


def _cells(r: dict, headline: bool) -> list[str]:
    ttg = r["time_to_goal_s_common_mean"] if headline else r["time_to_goal_s_mean"]
    return [
        f"{r['judge_collisions']} ({r['collision_episodes']})",
        _f(r["max_penetration_mm"], ".2f"),
        _f(r["min_clearance_mm"], ".1f"),
        _f(r["max_rcm_error_mm"], ".3f"),
        f"{r['goals_reached']}/{r['n_episodes']}",
        _f(ttg, ".2f"),
        _f(r["path_length_m_mean"], ".3f"),
        _f(r["jerk_rms_median"], ".1f"),
        _f(r["oscillations_mean"], ".1f"),
        _f(r["master_force_max_n_mean"], ".2f"),
        _f(r["step_time_median_us"], ".0f"),
        _f(r["step_time_p99_us"], ".0f"),
    ]


HEAD = (
    "collisions (episodes)",
    "max penetration [mm]",
    "min clearance [mm]",
    "max RCM err [mm]",
    "goal reached",
    "time to goal [s]",
    "path [m]",
    "jerk RMS [m/s^3]",
    "oscillations",
    "master force max [N]",
    "step median [us]",
    "step p99 [us]",
)


def headline_table(rows: list[dict]) -> list[str]:
    """The controllers x key metrics table over every scenario and seed (markdown)."""
    lines = [
        "| controller | " + " | ".join(HEAD) + " |",
        "|---|" + "---|" * len(HEAD),
    ]
    for r in rows:
        if r["scenario"] == "all":
            lines.append(f"| {r['controller']} | " + " | ".join(_cells(r, True)) + " |")
    return lines


def write_markdown(
    path: Path, rows: list[dict], config: dict, checks: list[dict], reading: str, wall_s: float
) -> None:
    """results.md: set-up, the headline table, the per-scenario table, determinism."""
    all_rows = [r for r in rows if r["scenario"] == "all"]
    common = all_rows[0]["common_episodes"] if all_rows else 0
    n_seeds = len(config["seeds"])
    lines = [
        "# Controllers on every shipped scenario",
        "",
        "Written by `comparisons/controllers.py` (its docstring has the design). "
        f"{len(config['scenarios'])} scenarios x {len(CONTROLLER_NAMES)} controllers x "
        f"{n_seeds} seeds = {len(config['scenarios']) * len(CONTROLLER_NAMES) * n_seeds} "
        f"episodes in {wall_s:.0f} s on {PROCESSES} processes. Judged by MuJoCo; collisions: "
        "contact events with protected organs (whole arm), penetration: of the fixtures "
        "(whole arm), RCM error: lateral shaft-trocar distance.",
        "",
        "## Headline: every scenario and seed",
        "",
        f"Time to goal: mean over the {common} (scenario, seed) episodes every controller "
        "finished. Jerk: median over episodes; step time: median over episodes of the "
        "per-episode median and p99 (2 processes on 2 cores: timings vary between runs).",
        "",
        *headline_table(rows),
        "",
        "## Per scenario",
        "",
        f"Over {n_seeds} seeds: collisions summed (episodes with any), penetration and RCM "
        "error worst, clearance minimum, time to goal mean over the seeds that reached it.",
        "",
        "| scenario | controller | " + " | ".join(HEAD) + " |",
        "|---|---|" + "---|" * len(HEAD),
    ]
    for r in rows:
        if r["scenario"] != "all":
            lines.append(
                f"| {r['scenario']} | {r['controller']} | " + " | ".join(_cells(r, False)) + " |"
            )
    same = all(not c["differing"] for c in checks)
    lines += [
        "",
        "## Determinism",
        "",
        f"{len(checks)} episodes rerun in the parent process after the pool: "
        + (
            "every non-timing metric identical."
            if same
            else "DIFFERENCES (pool / rerun): "
            + "; ".join(
                f"{c['scenario']}/{c['controller']}/seed {c['seed']}: "
                + ", ".join(f"{k} {_short(v[0])} / {_short(v[1])}" for k, v in c["values"].items())
                for c in checks
                if c["differing"]
            )
        )
        + " ("
        + ", ".join(f"{c['scenario']}/{c['controller']}/seed {c['seed']}" for c in checks)
        + ")",
        "",
        "## Figures",
        "",
        "- `trajectory_<scenario>.png`: the tip of every controller, seed 0, over the "
        "fixture outlines (dashed) and organs (green protected, red not).",
        "- `distribution_time_to_goal.png`, `distribution_min_clearance.png`: box plots over "
        "seeds per scenario and controller; `step_time.png`: per-episode step time.",
        "",
        "## Reading",
        "",
        reading,
        "",
    ]
    path.write_text("\n".join(lines), encoding="utf-8")


def reading_of(rows: list[dict], checks: list[dict]) -> str:
    """One paragraph saying what the numbers show; every number is computed from them."""
    per = [r for r in rows if r["scenario"] != "all"]
    allr = {r["controller"]: r for r in rows if r["scenario"] == "all"}
    s = []
    unsafe = [r for r in per if r["collision_episodes"] > 0]
    safe = [c for c, r in allr.items() if r["collision_episodes"] == 0]
    if unsafe:
        s.append(
            "Judge collisions happened only for "
            + "; ".join(
                f"{r['controller']} on {r['scenario']} ({r['collision_episodes']}/"
                f"{r['n_episodes']} episodes, {r['judge_collisions']} contacts)"
                for r in unsafe
            )
            + f"; {', '.join(safe) or 'no controller'} never touched a protected organ."
        )
    else:
        s.append("No controller touched a protected organ in any episode.")
    pen = max(per, key=lambda r: r["max_penetration_mm"])
    s.append(
        f"The deepest fixture penetration was {pen['max_penetration_mm']:.2f} mm "
        f"({pen['controller']} on {pen['scenario']}); the worst RCM error "
        + ", ".join(f"{c} {r['max_rcm_error_mm']:.2f} mm" for c, r in allr.items())
        + "."
    )
    missed = [r for r in per if r["goals_reached"] < r["n_episodes"]]
    if missed:
        s.append(
            "Goals missed: "
            + "; ".join(
                f"{r['controller']} on {r['scenario']} ({r['n_episodes'] - r['goals_reached']}"
                f"/{r['n_episodes']})"
                for r in missed
            )
            + " (goal_inside_fixture is missed by design: its goal lies inside a fixture)."
        )
    timed = {c: r["time_to_goal_s_common_mean"] for c, r in allr.items()}
    if all(v is not None for v in timed.values()):
        order = sorted(timed, key=timed.get)
        s.append(
            "On the episodes every controller finished, time to goal ranges from "
            f"{timed[order[0]]:.2f} s ({order[0]}) to {timed[order[-1]]:.2f} s ({order[-1]})."
        )
    fast = sorted(allr, key=lambda c: allr[c]["step_time_median_us"])
    s.append(
        "Step time (median / p99 over episodes): "
        + ", ".join(
            f"{c} {allr[c]['step_time_median_us']:.0f} / {allr[c]['step_time_p99_us']:.0f} us"
            for c in fast
        )
        + "; all within a 1 kHz cycle at the median."
        if allr[fast[-1]]["step_time_median_us"] < 1000
        else "Step time exceeds 1 ms for " + fast[-1] + "."
    )
    smooth = sorted(allr, key=lambda c: allr[c]["jerk_rms_median"])
    s.append(
        f"Smoothest by median jerk: {smooth[0]} ({allr[smooth[0]]['jerk_rms_median']:.1f} "
        f"m/s^3), roughest {smooth[-1]} ({allr[smooth[-1]]['jerk_rms_median']:.1f})."
    )
    differ = [c for c in checks if c["differing"]]
    if not differ:
        s.append(f"Rerunning {len(checks)} episodes gave identical non-timing metrics.")
    else:
        qp_only = all(c["controller"].startswith("qp") for c in differ)
        rel = _max_relative_difference(differ)
        size = (
            f"in the last digits only (relative difference at most {rel:.0e})"
            if rel < 1e-6
            else f"by up to {rel:.1%}"
        )
        s.append(
            f"Rerunning {len(checks)} episodes in this process changed the metrics of "
            f"{len(differ)}, {size} (see Determinism)"
            + (
                ", all QP-filter episodes: the QP filter's output depends in the last bit on "
                "what the process allocated before (proxsuite's answer changes with the memory "
                "alignment of its input arrays), while the APF and placo episodes rerun "
                "bit-exact."
                if qp_only
                else "."
            )
        )
    return " ".join(s)


# --- plots ------------------------------------------------------------------------------


def _outline(points: np.ndarray) -> np.ndarray:
    from scipy.spatial import ConvexHull as Hull2D

    try:
        v = points[Hull2D(points).vertices]
    except Exception:  # a degenerate projection: nothing to draw
        return points[:0]
    return np.vstack([v, v[:1]])


def plot_trajectories(path: Path, scenario_path: Path, traces: dict[str, dict]) -> Path:
    """Tip paths of every controller on one scenario (seed 0), top (x-y) and side (y-z)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    scenario = load_scenario(scenario_path)
    rng = np.random.default_rng(0)
    organs = [(o.shape.sample_surface(600, rng), o.protected) for o in scenario.organs]
    fixtures = next(iter(traces.values()))["fixtures"]
    goal = 1e3 * scenario.operator.goals[-1].position_m
    fig, axes = plt.subplots(1, 2, figsize=(12, 6))
    for ax, (i, j) in zip(axes, ((0, 1), (1, 2)), strict=True):
        for pts, protected in organs:
            ol = 1e3 * _outline(pts[:, [i, j]])
            ax.fill(ol[:, 0], ol[:, 1], color="tab:green" if protected else "tab:red",
                    alpha=0.3, lw=0)  # fmt: skip
        for v in fixtures:
            ol = 1e3 * _outline(v[:, [i, j]])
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
        f"{scenario.name}: tip paths, seed {PLOT_SEED} (dashed: fixture outlines, "
        "green: protected organs, red: unprotected)"
    )
    return _save(fig, path, top=0.95)


def plot_distribution(
    path: Path, episodes: list[dict], scenarios: list[str], key: str, ylabel: str, title: str
) -> Path:
    """Box plots over seeds: one panel per scenario, one box per controller (reached
    episodes only for time to goal; the count is under each box)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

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
    return _save(fig, path)


def plot_step_time(path: Path, episodes: list[dict]) -> Path:
    """Per-episode median and p99 step time per controller, over every scenario."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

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
    from matplotlib.patches import Patch

    ax.legend(
        handles=[
            Patch(facecolor="0.8", label="per-episode median"),
            Patch(facecolor="0.8", hatch="//", label="per-episode p99"),
        ],
        fontsize=8,
        loc="upper left",
    )
    ax.set_title("Step time per episode, every scenario and seed (2 processes on 2 cores)")
    return _save(fig, path)


def _seeds(config: dict) -> str:
    n = len(config["seeds"])
    return f"{n} seed" if n == 1 else f"{n} seeds"


def _save(fig, path: Path, top: float = 1.0) -> Path:
    """Lay out (below ``top``, a fraction of the height, for a suptitle), save, close."""
    import matplotlib.pyplot as plt

    fig.tight_layout(rect=(0.0, 0.0, 1.0, top))
    fig.savefig(path, dpi=110, bbox_inches="tight")  # nothing clipped at the edges
    plt.close(fig)
    return path


# --- main -------------------------------------------------------------------------------


def main(out_dir: Path | None = None, quick: bool = False, seeds: int | None = None) -> dict:
    """Run every controller on every shipped scenario over seeds; write tables and plots.

    Args:
        out_dir: Output folder (default ``comparisons/results/controllers``).
        quick: One scenario (paper_manipulations), one seed.
        seeds: Number of seeds (0..seeds-1) instead of the default 10.

    Returns:
        ``{"rows": aggregated rows (results.csv), "episodes": per-episode rows
        (episodes.csv), "determinism": rerun checks, "paths": {name: Path},
        "config": the grid}``.
    """
    out = Path(out_dir) if out_dir is not None else DEFAULT_OUT
    out.mkdir(parents=True, exist_ok=True)
    paths_in = shipped_scenarios()
    config = {"scenarios": tuple(p.stem for p in paths_in), "seeds": SEEDS}
    if quick:
        config.update(QUICK)
    if seeds is not None:
        config["seeds"] = tuple(range(seeds))
    scenarios = [p for p in paths_in if p.stem in config["scenarios"]]
    jobs = make_jobs(scenarios, config["seeds"])
    start = time.perf_counter()
    outcomes = run_batch(jobs, processes=PROCESSES, desc="controllers x scenarios x seeds")
    wall = time.perf_counter() - start
    outcomes.sort(key=lambda o: (o.scenario_name, o.job.controller, o.job.seed))
    checks = check_determinism(outcomes, 1 if quick else 3)
    episodes = [episode_row(o) for o in outcomes]
    rows = summarise(episodes)
    reading = reading_of(rows, checks)
    paths = {
        "csv": out / "results.csv",
        "episodes_csv": out / "episodes.csv",
        "md": out / "results.md",
    }
    write_csv(paths["csv"], rows, CSV_FIELDS)
    write_csv(paths["episodes_csv"], episodes, EPISODE_FIELDS)
    write_markdown(paths["md"], rows, config, checks, reading, wall)
    names = sorted({o.scenario_name for o in outcomes})
    for scen_path in scenarios:
        traces = {
            o.job.controller: o.extra
            for o in outcomes
            if o.job.tag == scen_path.stem and o.extra is not None
        }
        if traces:
            paths[f"trajectory_{scen_path.stem}"] = plot_trajectories(
                out / f"trajectory_{scen_path.stem}.png", scen_path, traces
            )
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
    return {
        "rows": rows,
        "episodes": episodes,
        "determinism": checks,
        "paths": paths,
        "config": config,
    }


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=None, help=f"default: {DEFAULT_OUT}")
    parser.add_argument("--quick", action="store_true", help="one scenario, one seed")
    parser.add_argument("--seeds", type=int, default=None, help="number of seeds (default 10)")
    args = parser.parse_args()
    t0 = time.perf_counter()
    result = main(args.out, quick=args.quick, seeds=args.seeds)
    print(f"{len(result['episodes'])} episodes in {time.perf_counter() - t0:.1f} s")
    print("\n".join(headline_table(result["rows"])))
    for name, path in result["paths"].items():
        print(f"  {name}: {path}")
