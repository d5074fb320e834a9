"""results.md of ``paper_manipulations.py``: the fixtures and their coverage, the claim's
tables, the parameters the paper does not give, and a reading computed from the numbers.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from paper_manipulations_gaps import parameters_section
from paper_manipulations_tables import FIXTURES, MODES, fixture_stats, offset_row

FIXTURE_LABELS = {
    "key4": "4 key positions (the paper)",
    "key8": "8 key positions (variant)",
}
FIXTURE_WHERE = {
    "key4": "the 4 corners of the top face (the face toward the trocar)",
    "key8": "the box's 8 corners",
}


def _span(row: dict, key: str, fmt: str) -> str:
    mean, lo, hi = row[f"{key}_mean"], row[f"{key}_min"], row[f"{key}_max"]
    if mean is None:
        return "-"
    return f"{mean:{fmt}} ({lo:{fmt}}-{hi:{fmt}})"


def _offset_label(mm: float) -> str:
    return "0 (the scenario)" if mm == 0 else f"{mm:+g} mm"


def _force(r: dict) -> str:
    """The mean peak master force, flagged where it is the master's saturation limit."""
    text = f"{r['master_force_max_n_mean']:.2f}"
    if r["saturated_episodes"]:
        text += f" (limit, {r['saturated_episodes']}/{r['n_seeds']} saturated)"
    return text


def fixture_section(episodes: list[dict], config: dict, hulls: dict) -> list[str]:
    """Where the key positions are, why, what the hull looks like and its coverage."""
    facts, fdef = config["facts"], config["fixture_def"]
    key8 = facts.get("key8") or {}
    hidden = [1e3 * d for d in key8.get("shaft_depth_m", []) if d > 0]
    lines = [
        "## The fixture: 4 key positions (the paper) and 8 (the variant)",
        "",
        'The paper: "We marked approximately 60 points in four key positions for each '
        'vulnerable organ (as shown in Figure 3(b))" and "We used four key points in the '
        'demonstration, as shown in Figure 3(c)"; the hull of the key points "should be '
        'able to cover the organ (the green box) completely" and is expanded "by a factor '
        'of 1.1 or 1.2". The text does not say where on the box the 4 are, and the copy of '
        "the paper used here has the caption of Fig. 3 but not the picture. They are put "
        "where the marking instrument can reach them: it enters through the trocar at "
        f"{np.round(config['trocar_m'], 3).tolist()} m, above the organ, and marks with its "
        "blunt tip while the shaft stays outside the organ, i.e. on the face toward the "
        "instrument. Of the box's 8 corners exactly 4, the corners of the top face, can be "
        "touched that way (`touchable_corners`: the straight line from the trocar to the "
        "corner stays outside the organ)"
        + (
            f"; the line to each bottom corner passes through the organ, up to "
            f"{max(hidden):.0f} mm below its surface, so the 8-key variant cannot mark the "
            "bottom corners themselves: its key points lie up to "
            f"{fixture_stats(episodes, 'key8')['key_points_off_surface_mm'][2]:.1f} mm off "
            "the organ's surface (vfix's marking moves an unreachable key position beside "
            "the organ, or skips its marks)."
            if hidden and any(e["fixture"] == "key8" for e in episodes)
            else "."
        ),
        "",
        f"Both: {fdef.n_points} marks shared among the key positions, scattered "
        f"{1e3 * fdef.cluster_radius_m:g} mm around each (+ {1e3 * fdef.noise_m:g} mm "
        f"noise), merge radius {1e3 * fdef.merge_radius_m:g} mm, hull inflated "
        f"x{fdef.inflation:g} about the mean of its vertices (margin "
        f"{1e3 * fdef.margin_m:g} mm). "
        "Coverage: the fraction of 2000 organ-surface samples plus the 8 corners inside "
        "the fixture (`vfix.fixtures.coverage`; exact for a box at 100 %).",
        "",
        "| fixture | key positions at | key points | hull size x, y, z [mm] | thinnest "
        "width [mm] | coverage of the organ | worst point outside [mm] |",
        "|---|---|---|---|---|---|---|",
    ]
    for fx in FIXTURES:
        if fx not in hulls:
            continue
        st, size = fixture_stats(episodes, fx), hulls[fx]["size_mm"]
        kp, th, cov, out = (
            st[k]
            for k in (
                "fixture_key_points", "fixture_thickness_mm", "coverage",
                "coverage_worst_outside_mm",
            )
        )  # fmt: skip
        lines.append(
            f"| {FIXTURE_LABELS[fx]} | {FIXTURE_WHERE[fx]} | {kp[0]}-{kp[2]} | "
            f"{size[0]:.1f}, {size[1]:.1f}, {size[2]:.1f} | {th[1]:.2f} ({th[0]:.2f}-"
            f"{th[2]:.2f}) | {100 * cov[1]:.1f} % ({100 * cov[0]:.1f}-{100 * cov[2]:.1f}) | "
            f"{out[1]:.1f} ({out[0]:.1f}-{out[2]:.1f}) |"
        )
    if "key4" in hulls:
        st, z = fixture_stats(episodes, "key4"), hulls["key4"]["z_mm"]
        lines += [
            "",
            "What the 4-key fixture is: the 4 key points lie in the plane of the top face, "
            "so the fixture is a lid "
            f"{st['fixture_thickness_mm'][1]:.2f} mm thick (the marking noise makes it a "
            f"tetrahedron, not a flat quad) at z = {z[0]:.1f}-{z[1]:.1f} mm, "
            f"x{fdef.inflation:g} the top face's length and width. The inflation scales the "
            f"key points' hull by x{fdef.inflation:g} in every direction, so it thickens the "
            "lid by the same factor (the width above is after it), "
            f"but the lid stays under 1 mm (at most {st['fixture_thickness_mm'][2]:.2f} mm "
            "over the seeds). It covers "
            f"{100 * st['coverage'][1]:.1f} % of the organ's surface (the paper's 'cover the "
            "organ completely' fails: no 4 points on a box's surface span a hull that "
            "contains the box). The organ's sides and bottom are not in the forbidden "
            "region; whether the arm touched the organ is the tables' collisions column "
            "(MuJoCo's judge). `fig_fixtures.png` shows both fixtures.",
        ]
    return lines


def _main_table(rows: list[dict], n: int) -> list[str]:
    lines = [
        "| fixture | intent | mode | oscillations (instrument) | time to goal [s] | "
        "jerk RMS [m/s^3] | min distance instrument / arm [mm] | peak master force [N] | "
        "raw peak [N] | guiding peak [N] | guiding impulse | collisions |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    offsets = [r for r in rows if "/offset" in r["case"]]
    key = lambda r: (FIXTURES.index(r["fixture"]), r["intent_offset_mm"], MODES.index(r["mode"]))  # noqa: E731
    for r in sorted(offsets, key=key):
        reached = "" if r["goal_reached"] == r["n_seeds"] else f" [{r['goal_reached']}/{n}]"
        lines.append(
            f"| {r['fixture']} | {_offset_label(r['intent_offset_mm'])} | {r['mode']} | "
            f"{_span(r, 'oscillations', '.1f')} | {_span(r, 'time_to_goal_s', '.2f')}{reached} | "
            f"{_span(r, 'jerk_rms', '.1f')} | {r['min_instrument_distance_mm_min']:.1f} / "
            f"{r['min_fixture_distance_mm_min']:.1f} | {_force(r)} | "
            f"{r['master_force_raw_max_n_mean']:.2f} | {r['guiding_peak_n_mean']:.2f} | "
            f"{r['guiding_impulse_ratio_mean']:.2f} | {r['judge_collisions']} |"
        )
    return lines


def _paired_table(rows: list[dict]) -> list[str]:
    lines = [
        "| fixture | intent | fewer (equal) oscillations | earlier at goal | "
        "mean dt to goal [s] | lower jerk | mean d jerk [m/s^3] |",
        "|---|---|---|---|---|---|---|",
    ]
    guided = [r for r in rows if "/offset" in r["case"] and r["mode"] == "apf-guided"]
    for r in sorted(guided, key=lambda r: (FIXTURES.index(r["fixture"]), r["intent_offset_mm"])):
        dt = "-" if r["paired_dt_goal_s_mean"] is None else f"{r['paired_dt_goal_s_mean']:+.3f}"
        lines.append(
            f"| {r['fixture']} | {_offset_label(r['intent_offset_mm'])} | "
            f"{r['paired_fewer_oscillations']} ({r['paired_equal_oscillations']}) | "
            f"{r['paired_earlier']} | {dt} | {r['paired_lower_jerk']} | "
            f"{r['paired_djerk_mean']:+.2f} |"
        )
    return lines


def _gain_table(rows: list[dict], fx: str) -> list[str]:
    gains = sorted(
        [r for r in rows if r["fixture"] == fx and "/gain" in r["case"]]
        + [r for r in rows if r["fixture"] == fx and r["case"].endswith("/offset+0mm")],
        key=lambda r: (r["mode"] != "apf", r["guiding_gain"]),
    )
    lines = [
        "| mode | guiding gain [N m s] | oscillations | time to goal [s] | jerk RMS [m/s^3] | "
        "min instrument distance [mm] | peak master force [N] | guiding peak [N] | "
        "guiding impulse |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in gains:
        lines.append(
            f"| {r['mode']} | {r['guiding_gain']:g} | {_span(r, 'oscillations', '.1f')} | "
            f"{_span(r, 'time_to_goal_s', '.2f')} | {_span(r, 'jerk_rms', '.1f')} | "
            f"{r['min_instrument_distance_mm_min']:.1f} | {_force(r)} | "
            f"{r['guiding_peak_n_mean']:.2f} | {r['guiding_impulse_ratio_mean']:.2f} |"
        )
    return lines


def _verdict(g: dict, n: int) -> str:
    """How the paired numbers bear on 'smoother and more rapid'."""
    fewer, equal = g["paired_fewer_oscillations"], g["paired_equal_oscillations"]
    dt = g["paired_dt_goal_s_mean"]
    size = (
        f" (by {-dt:.2f} s and {-g['paired_djerk_mean']:.2f} m/s^3 on average)"
        if dt is not None
        else ""
    )
    if g["paired_earlier"] == n and g["paired_lower_jerk"] == n and fewer == n:
        return "confirmed on every seed (fewer oscillations, earlier, lower jerk)" + size
    more = n - fewer - equal
    return (
        f"earlier on {g['paired_earlier']}/{n} seeds, lower jerk on "
        f"{g['paired_lower_jerk']}/{n}{size}, fewer oscillations on {fewer}/{n} (equal on "
        f"{equal}" + (f", more on {more}" if more else "") + ")"
    )


def _claim_check(rows: list[dict], fx: str, n: int) -> str:
    """Per intent height, on how many seeds the guided pass was earlier, had a lower jerk
    and fewer oscillations than repulsion alone.
    """
    guided = sorted(
        (r for r in rows if r["fixture"] == fx and "/offset" in r["case"]
         and r["mode"] == "apf-guided" and r["paired_earlier"] is not None),
        key=lambda r: r["intent_offset_mm"],
    )  # fmt: skip
    if len(guided) < 2:
        return ""
    heights = "/".join(f"{r['intent_offset_mm']:+g}" for r in guided)

    def seeds(key: str) -> str:
        return "/".join(str(r[key]) for r in guided)

    def every(key: str) -> str:
        hit = [f"{r['intent_offset_mm']:+g}" for r in guided if r[key] == n]
        return "at no height" if not hit else "at " + "/".join(hit) + " mm"

    return (
        f"Claim check (seeds of {n} at intent {heights} mm): earlier "
        f"{seeds('paired_earlier')}, lower jerk {seeds('paired_lower_jerk')}, fewer "
        f"oscillations {seeds('paired_fewer_oscillations')}, equal "
        f"{seeds('paired_equal_oscillations')}; so on every seed the guided pass is more "
        f"rapid {every('paired_earlier')}, smoother by jerk {every('paired_lower_jerk')} "
        f"and has fewer oscillations {every('paired_fewer_oscillations')}."
    )


def _reading_fixture(rows: list[dict], config: dict, fx: str) -> list[str]:
    n = len(config["seeds"])
    a, g = offset_row(rows, fx, 0.0, "apf"), offset_row(rows, fx, 0.0, "apf-guided")
    if a is None or g is None:
        return []
    s = [
        f"**{FIXTURE_LABELS[fx]}.** Along the organ's top (intent 0), repulsion alone gave "
        f"{a['oscillations_mean']:.1f} oscillations of the instrument's distance, "
        f"{a['time_to_goal_s_mean']:.2f} s to the goal and a jerk RMS of "
        f"{a['jerk_rms_mean']:.1f} m/s^3; with the guiding force {g['oscillations_mean']:.1f}, "
        f"{g['time_to_goal_s_mean']:.2f} s and {g['jerk_rms_mean']:.1f} m/s^3 (means of {n} "
        f"seeds): 'smoother and more rapid' is {_verdict(g, n)}. The guiding force peaks "
        f"at {g['guiding_peak_n_mean']:.1f} N at the tip, its impulse "
        f"{g['guiding_impulse_ratio_mean']:.2f} of the repulsive one; the instrument came "
        f"within {g['min_instrument_distance_mm_min']:.1f} mm of the fixture with it and "
        f"{a['min_instrument_distance_mm_min']:.1f} mm without."
    ]
    for dz in sorted(config["offsets_m"]):
        if dz == 0:
            continue
        al, gl = offset_row(rows, fx, 1e3 * dz, "apf"), offset_row(rows, fx, 1e3 * dz, "apf-guided")
        if al is None or gl is None:
            continue
        s.append(
            f"Intent {1e3 * dz:+g} mm: jerk {al['jerk_rms_mean']:.1f} -> "
            f"{gl['jerk_rms_mean']:.1f} m/s^3, time to goal {al['time_to_goal_s_mean']:.2f} -> "
            f"{gl['time_to_goal_s_mean']:.2f} s, oscillations {al['oscillations_mean']:.1f} -> "
            f"{gl['oscillations_mean']:.1f}, peak master force {_force(al)} -> {_force(gl)} N "
            f"(raw {al['master_force_raw_max_n_mean']:.1f} -> "
            f"{gl['master_force_raw_max_n_mean']:.1f} N)."
        )
    s.append(_claim_check(rows, fx, n))
    same = all(
        abs(r["min_instrument_distance_mm_min"] - r["min_fixture_distance_mm_min"]) < 0.05
        for r in rows
        if r["fixture"] == fx
    )
    if same:
        s.append(
            "The whole arm's closest distance equals the instrument's in every case "
            "(to 0.05 mm): the part of the arm nearest the fixture is always the instrument."
        )
    hits = [r for r in rows if r["fixture"] == fx and r["judge_collisions"]]
    s.append(
        "The arm never touched the organ."
        if not hits
        else "The judge saw contact with the organ in "
        + ", ".join(f"{r['case']} {r['mode']} ({r['judge_collisions']})" for r in hits)
        + "."
    )
    return [" ".join(s), ""]


def reading_of(rows: list[dict], config: dict) -> list[str]:
    """What the numbers show, one paragraph per fixture; every number is computed."""
    out = []
    for fx in config["fixtures"]:
        out += _reading_fixture(rows, config, fx)
    sweep = sorted(
        (r for r in rows if r["mode"] == "apf-guided" and r["intent_offset_mm"] == 0
         and r["fixture"] == config["fixtures"][0]),
        key=lambda r: r["guiding_gain"],
    )  # fmt: skip
    if len(sweep) > 1:
        out += [
            "The gain (primary fixture, intent 0): "
            + ", ".join(
                f"{r['guiding_gain']:g} N m s: {r['time_to_goal_s_mean']:.2f} s, jerk "
                f"{r['jerk_rms_mean']:.1f}, guiding peak {r['guiding_peak_n_mean']:.2f} N"
                for r in sweep
            )
            + "; the paper gives no gain, so the size of the effect is this choice's.",
            "",
        ]
    smooth = min(r["oscillations_min"] for r in rows if "/offset" in r["case"])
    out += [
        "Where this differs from the paper: "
        + (
            f"the oscillation count never drops below {smooth:g} (no pass is free of "
            "distance reversals above 1 mm at the fixture's edges), so it separates the "
            "modes by about one cycle at most; the shaking the paper describes shows "
            "better in the jerk, the zoom and deviation panels of fig12, the tip's speed "
            "and the master force peaks (fig13). "
            if smooth > 0
            else ""
        )
        + "The hand is a simulated mass-spring-damper driven along a fixed "
        "line, not a surgeon who adapts, so the numbers say what the two force laws do to "
        "one reproducible hand.",
        "",
    ]
    return out


FIGURES = [
    "## Figures",
    "",
    "- `fig12_trajectory.png` (cf. Fig. 12; 4 key positions): top, the tip in the plane of "
    "the manipulation, every seed, seed 0 bold with the hand's reference dotted (the "
    "paper's picture; at this scale the modes look alike); middle, the same to scale "
    "zoomed where the tip runs into the fixture's repulsion; bottom, the tip's height "
    "above the hand's straight line against the position along it, and the tip's "
    "speed, both modes overlaid. `fig12_trajectory_key8.png`: the same with 8 key "
    "positions.",
    "- `fig13_force.png` (cf. Fig. 13): force at the tip against time, seed 0: the "
    "repulsive and guiding parts and the master force (`_key8`: the variant).",
    "- `fig14_distance.png` (cf. Fig. 14): the instrument's (shaft inside the body) and the "
    "whole arm's minimum distance to the fixture against time, axes from 0 (`_key8`: the "
    "variant). Not quite the paper's quantity: the paper measures from the instrument as "
    "a line segment, vfix to the shaft capsule's surface, 4 mm (the shaft's radius) less.",
    "- `fig_fixtures.png`: the organ and the two fixtures; `trajectories_by_intent.png`: "
    "seed 0 at every intent height; `claim_metrics.png`: the claim's numbers against "
    "intent height (both fixtures) and guiding gain.",
    "",
]


def write_markdown(path: Path, rows: list[dict], episodes: list[dict], config: dict) -> None:
    """results.md: set-up, the fixtures, the claim tables, the parameters, the reading."""
    n = len(config["seeds"])
    lines = [
        "# The paper's manipulations: repulsive only vs repulsive + guiding",
        "",
        "Written by `comparisons/paper_manipulations.py` (its docstring has the design).",
        f"Scene `scenarios/paper_manipulations.toml`: {config['scene']} "
        f"{n} seeds ({config['seeds'][0]}-{config['seeds'][-1]}: hand force noise "
        f"{config['noise_n']:g} N, tremor {1e3 * config['tremor_m']:g} mm, marking noise); "
        "every number is the mean over seeds with (min-max). Oscillations: approach-retreat "
        "cycles of the instrument's distance to the fixture below d_th, reversals > 1 mm "
        "(the instrument is the shaft inside the body, the paper's segment PQ; the whole "
        "arm's count "
        "is `arm_oscillations_mean` in results.csv); jerk: RMS of the tip's third "
        "derivative at 10 ms [m/s^3]; guiding impulse: the integral of |F_g| over that of "
        "|F_r| at the tip (replayed). Distances: vfix queries the shaft as a capsule of its "
        "radius (4 mm), so every instrument distance here (the force law's d, the tables' "
        "min distance, Fig. 14) is to the shaft's surface, 4 mm less than the paper's "
        "distance from the instrument as a line segment; d_th thus acts from d_th + 4 mm "
        "off the shaft's axis.",
        "",
        *fixture_section(episodes, config, config["hulls"]),
        "",
        "## Repulsive only vs repulsive + guiding, by fixture and intent height",
        "",
        "Intent height: the hand's straight line from start to goal, relative to the "
        "organ's top (0: along the top; -10 mm: through the organ; +10 mm: above it). Min "
        "distance: the closest any seed came, instrument (replayed) / whole arm (judge), to "
        "the capsules' surfaces.",
        "",
        *_main_table(rows, n),
        "",
        "## Paired by seed: repulsive + guiding against repulsive only",
        "",
        f"Seeds (of {n}) where the guided manipulation had fewer (equal) oscillations, "
        "reached the goal earlier, had a lower jerk; mean differences guided - repulsive.",
        "",
        *_paired_table(rows),
        "",
        f"## Guiding gain ({FIXTURE_LABELS[config['fixtures'][0]]}, intent 0)",
        "",
        f"The scenario uses {config['gain']:g} N m s; 2e-3 is paper_box.toml's value.",
        "",
        *_gain_table(rows, config["fixtures"][0]),
        "",
        *parameters_section(config),
        "",
        *FIGURES,
        "## Reading",
        "",
        *reading_of(rows, config),
    ]
    path.write_text("\n".join(lines), encoding="utf-8")
