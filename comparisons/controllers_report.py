"""results.md of ``controllers.py``: the headline table (every scenario and seed), the
per-scenario table, the determinism check, and a reading computed from the numbers.
"""

from __future__ import annotations

from pathlib import Path

from vfix.control import CONTROLLER_NAMES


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
        f"{r['goals_reached']}/{r['episodes']}",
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
    path: Path,
    rows: list[dict],
    config: dict,
    checks: list[dict],
    reading: str,
    wall_s: float,
    processes: int,
) -> None:
    """results.md: set-up, the headline table, the per-scenario table, determinism
    (``wall_s``: the batch's wall time on ``processes`` processes).
    """
    all_rows = [r for r in rows if r["scenario"] == "all"]
    common = all_rows[0]["common_episodes"] if all_rows else 0
    n_seeds = len(config["seeds"])
    lines = [
        "# Controllers on every shipped scenario",
        "",
        "Written by `comparisons/controllers.py` (its docstring has the design). "
        f"{len(config['scenarios'])} scenarios x {len(CONTROLLER_NAMES)} controllers x "
        f"{n_seeds} seeds = {len(config['scenarios']) * len(CONTROLLER_NAMES) * n_seeds} "
        f"episodes in {wall_s:.0f} s on {processes} processes. Judged by MuJoCo; collisions: "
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
                f"{r['episodes']} episodes, {r['judge_collisions']} contacts)"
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
    missed = [r for r in per if r["goals_reached"] < r["episodes"]]
    if missed:
        s.append(
            "Goals missed: "
            + "; ".join(
                f"{r['controller']} on {r['scenario']} ({r['episodes'] - r['goals_reached']}"
                f"/{r['episodes']})"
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
