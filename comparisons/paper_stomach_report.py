"""The markdown of ``paper_stomach.py``: set-up, tables and a verdict per claim.

Every number comes from the aggregated rows (``summarise``: ``<column>_mean``, ``_min``,
``_max`` over the seeds) and the per-episode rows; ``config`` carries the run's choices
(seeds, guiding gains, goal labels).
"""

from __future__ import annotations

from pathlib import Path

APFS = ("apf", "apf-guided")


def _c(r: dict, key: str, agg: str = "mean", fmt: str = ".1f") -> str:
    v = r.get(f"{key}_{agg}")
    return "-" if v is None else f"{v:{fmt}}"


def _mw(r: dict, key: str, fmt: str = ".2f") -> str:
    """Mean (worst = max) over the seeds."""
    return f"{_c(r, key, 'mean', fmt)} ({_c(r, key, 'max', fmt)})"


def _table(head: list[str], body: list[list[str]]) -> list[str]:
    lines = ["| " + " | ".join(head) + " |", "|---" * len(head) + "|"]
    return lines + ["| " + " | ".join(cells) + " |" for cells in body]


def tables(rows: list[dict], config: dict, fixtures: tuple, organs: tuple) -> list[str]:
    """The safety table, the force/task table and the gain sweep (markdown lines)."""
    main = [r for r in rows if r["case"] == "main"]
    near = [(i, g) for i, g in enumerate(config["goals"]) if g != "lesion"]
    lines = [
        "## Safety: closest distances over the seeds [mm], judge collisions",
        "",
        "Instrument: the shaft inside the body (the paper's segment QP) as a capsule of the "
        "shaft's radius (4 mm), to an organ by MuJoCo, to a fixture by vfix's engine "
        "(negative: inside). The paper treats the instrument as a line segment; these "
        "distances are to the shaft's surface, 4 mm less than the paper's from the segment, "
        "and the force law's d_th = 1 cm acts from 14 mm off the axis. Whole arm: MuJoCo's "
        "judge (every capsule), which also counts the collisions (contact events).",
        "",
    ]
    head = ["controller", "judge collisions", "whole arm-organs"]
    head += [f"instrument-{k}" for k in (*organs, *fixtures)] + ["whole arm-fixtures"]
    body = []
    for r in main:
        cells = [r["controller"], str(r["judge_collisions_sum"]), _c(r, "arm_clearance_mm", "min")]
        cells += [_c(r, f"inst_{k}_mm", "min") for k in (*organs, *fixtures)]
        body.append([*cells, _c(r, "arm_fixture_mm", "min")])
    lines += _table(head, body)
    lines += [
        "",
        "## Forces and the task: mean (worst seed)",
        "",
        "Raw: the force law's |sum F/k| at the tip before the master's saturation; master: "
        "the force rendered; saturated: cycles of an episode where the two differ. Deviation: "
        "largest distance from apf's tip at the same time, same seed. Oscillations: "
        "approach-retreat cycles below d_th (whole arm to fixtures). Closest to a goal: the "
        "tip's closest approach to a hand goal in or next to a fixture. Time to target: first "
        "arrival on the lesion (4 mm), before any fixture is near. Step: CPU time of the "
        "controller step, p99, worst episode.",
        "",
    ]
    head = ["controller", "raw peak [N]", "master peak [N]", "saturated cycles"]
    head += ["guiding peak [N]", "deviation [mm]", "oscillations", "tip path [m]"]
    head += ["time to target [s]"] + [f"closest to {g} goal [mm]" for _, g in near]
    body = []
    for r in main:
        cells = [r["controller"], _mw(r, "raw_peak_n"), _mw(r, "master_peak_n")]
        cells += [_mw(r, "saturated_cycles", ".0f"), _mw(r, "guiding_peak_n")]
        cells += [_mw(r, "dev_from_apf_mm", ".1f"), _mw(r, "oscillations", ".1f")]
        cells += [_c(r, "path_m", fmt=".3f"), _c(r, "time_to_target_s", fmt=".3f")]
        cells += [_mw(r, f"goal{i}_closest_mm", ".1f") for i, _ in near]
        body.append([*cells, _c(r, "step_cpu_p99_us", "max", ".0f")])
    lines += _table([*head, "step p99 [us]"], body)
    sweep = [r for r in rows if r["controller"] == "apf-guided"]
    if len(sweep) > 1:
        lines += ["", "## Guiding gain sweep (apf-guided): mean (worst seed)", ""]
        head = ["gamma [N m s]", "guiding peak [N]", "guiding / repulsive impulse"]
        head += ["deviation [mm]", "oscillations", "raw peak [N]", "master peak [N]"]
        head += ["closest to gallbladder goal [mm]", "instrument-vf_gallbladder [mm]"]
        body = []
        for r in sorted(sweep, key=lambda r: r["guiding_gain"]):
            cells = [f"{r['guiding_gain']:g}", _mw(r, "guiding_peak_n")]
            cells += [_c(r, "guiding_impulse_ratio", fmt=".3f"), _mw(r, "dev_from_apf_mm", ".1f")]
            cells += [_mw(r, "oscillations", ".1f"), _mw(r, "raw_peak_n"), _mw(r, "master_peak_n")]
            cells += [_mw(r, "goal1_closest_mm", ".1f"), _c(r, "inst_vf_gallbladder_mm", "min")]
            body.append(cells)
        lines += _table(head, body)
    return lines


def _grade(ok: bool, partly: bool) -> str:
    return "holds" if ok else "partly holds" if partly else "does not hold"


def verdicts(rows, episodes, config: dict, fixtures: tuple, organs: tuple) -> list[str]:
    """One verdict per claim of the paper for this experiment, from the numbers."""
    by = {r["controller"]: r for r in rows if r["case"] == "main"}
    apf, gui, qp = by["apf"], by["apf-guided"], by["qp"]
    n = len(config["seeds"])
    cov = {f: apf[f"coverage_{f}_min"] for f in fixtures}
    coll = [by[c]["judge_collisions_sum"] for c in APFS]
    clear = [min(by[c][f"inst_{o}_mm_min"] for o in organs) for c in (*APFS, "qp")]
    fix = [min(by[c][f"inst_{f}_mm_min"] for f in fixtures) for c in (*APFS, "qp")]
    ep = {(e["controller"], e["seed"]): e for e in episodes if e["case"] == "main"}
    pairs = [(ep[("apf", s)], ep[("apf-guided", s)]) for s in config["seeds"]]
    fewer = sum(b["oscillations"] < a["oscillations"] for a, b in pairs)
    closer = sum(b["goal1_closest_mm"] < a["goal1_closest_mm"] - 1.0 for a, b in pairs)
    acts = gui["dev_from_apf_mm_mean"] > 1.0
    earlier = [r for r in rows if r["guiding_gain"] == config["earlier_gain"]]
    p99 = max(by[c]["step_cpu_p99_us_max"] for c in APFS)
    clipped = [by[c]["saturated_cycles_max"] for c in APFS]
    gb = min(by[c]["inst_vf_gallbladder_mm_min"] for c in APFS)
    gc = min(by[c]["inst_gallbladder_mm_min"] for c in APFS)
    v3 = _grade(acts and fewer == closer == n, acts)
    same = gui["oscillations_mean"] == apf["oscillations_mean"]
    same_osc = ": it bounces off the fixtures as often" if same else ""
    claim3 = (
        f"3. *... and guide the instrument around the fixture (Fig. 17)*: **{v3}**: at gamma = "
        f"{config['gain']:g} N m s the guiding force {'acts' if acts else 'barely acts'} (peak "
        f"{_mw(gui, 'guiding_peak_n')} N, mean (worst seed); "
        f"{_c(gui, 'guiding_impulse_ratio', fmt='.2f')} of the repulsive impulse; the tip runs "
        f"up to {_mw(gui, 'dev_from_apf_mm', '.1f')} mm off apf's path), "
        + ("and" if v3 == "holds" else "but it does not take the tip around the fixture:")
        + f" fewer oscillations than apf on {fewer}/{n} seeds ({_c(gui, 'oscillations')} vs "
        f"{_c(apf, 'oscillations')}{same_osc}), > 1 mm closer to the gallbladder goal on "
        f"{closer}/{n} ({_c(gui, 'goal1_closest_mm')} vs {_c(apf, 'goal1_closest_mm')} mm; qp, "
        f"which slides along the fixture, {_c(qp, 'goal1_closest_mm')} mm)."
    )
    # The paper gives no force range: the 20 N cap is vfix's (APFParams.max_force_n), so
    # clipping does not count against the paper's claim; only the cycle time does.
    claim4 = (
        "4. *The master device gives real-time feedback*: "
        f"**{_grade(p99 < 1000, False)}**: the force is computed "
        f"in every 1 ms cycle (controller step CPU p99 <= {p99:.0f} us). The law's raw force "
        f"peaks at {_c(apf, 'raw_peak_n', 'max', '.0f')} / {_c(gui, 'raw_peak_n', 'max', '.0f')} "
        f"N (apf / apf-guided, worst seed); the master renders at most "
        f"{_c(apf, 'master_peak_n', 'max', '.0f')} / {_c(gui, 'master_peak_n', 'max', '.0f')} N"
        + (
            f", clipped (direction kept) in up to {clipped[0]:.0f} / {clipped[1]:.0f} cycles "
            "of an episode by vfix's own 20 N cap (`APFParams.max_force_n`, this project's "
            "choice: the paper gives no force range)."
            if max(clipped)
            else ", never clipped by vfix's 20 N cap (`APFParams.max_force_n`)."
        )
    )
    for r in earlier:
        claim3 += (
            f" At the scene's earlier gamma = {r['guiding_gain']:g} the guiding force peaks at "
            f"{_c(r, 'guiding_peak_n', fmt='.2f')} N and moves the tip "
            f"{_c(r, 'dev_from_apf_mm')} mm."
        )
    text = [
        "1. *A fixture is generated by marking points near the organ and attached to it "
        "(Fig. 16); the fixtures 'completely cover' the organs (conclusion)*: "
        f"**{_grade(min(cov.values()) == 1.0, min(cov.values()) >= 0.95)}**: the marked hulls "
        "cover " + ", ".join(f"{f} {100 * c:.1f} %" for f, c in cov.items()) + " of their "
        f"organ's surface (worst of {n} seeds, 2000 samples): the marking skips the marks the "
        "instrument cannot reach through the trocar without its shaft touching an organ "
        "(the far sides as seen from the trocar), and x1.2 + 3 mm does not make up for them.",
        "2. *The forces prevent the instrument from touching the organ (d_th = 1 cm)*: "
        f"**{_grade(sum(coll) == 0 and min(clear[:2]) > 0, False)}** here: {coll[0]} / "
        f"{coll[1]} judge collisions (apf / apf-guided, {n} seeds, whole arm); the instrument "
        f"stays {clear[0]:.1f} / {clear[1]:.1f} mm clear of the protected organs and "
        f"{fix[0]:.1f} / {fix[1]:.1f} mm outside the fixtures. qp: "
        f"{qp['judge_collisions_sum']} collisions, {clear[2]:.1f} mm, {fix[2]:.1f} mm.",
        claim3,
        claim4,
        "5. *Fixtures can be added during the surgery (conclusion; the scene adds "
        f"vf_gallbladder at t = 2 s)*: **{_grade(gb < 10.0 and gc > 0, False)}**: the "
        f"instrument comes within {gb:.1f} mm of it (inside d_th: its force acts) and stays "
        f"{gc:.1f} mm clear of the gallbladder.",
    ]
    return text


def write_markdown(path: Path, rows, episodes, config, scenario, fixtures, organs) -> None:
    """results.md: set-up, the tables, the verdicts, the figures."""
    lines = [
        "# The paper's stomach scene (Figs. 15-17): apf, apf-guided, qp",
        "",
        "Written by `comparisons/paper_stomach.py` (its docstring has the design). Scene "
        f"`scenarios/stomach.toml`: {scenario.description} Task {scenario.duration_s:g} s "
        f"after the marking phase, {len(config['seeds'])} seeds (marking noise, hand force "
        "noise, tremor). Protected: liver, spleen, pancreas, gallbladder (marked fixtures "
        "x1.2 + 3 mm; vf_gallbladder joins at t = 2 s); the stomach and the lesion are not.",
        "",
        "The paper gives no lambda, gamma or merge radius. This project's choices: lambda = "
        "6.25e-8 N m^3 (3 N at d_th / 4, as in every shipped scene); gamma = "
        f"{config['gain']:g} N m s, so that the guiding force per m/s of tangential speed at "
        "d_th / 4 (12 N s/m) exceeds the hand's damping (8 N s/m), the rule of "
        "paper_manipulations.py scaled with d_th^2 (the scene's earlier "
        f"{config['earlier_gain']:g} gives 2.4 N s/m and barely acts: see the sweep); merge "
        "radius 8 mm (the loader's default); master saturation 20 N (the APF default; the "
        "paper gives no force range). The "
        "guiding force follows the text ('guide ... towards its original goal'): the printed "
        "formula's leading minus would brake the tangential motion "
        "(`vfix.control.apf_forces`). qp is this project's whole-arm QP filter: it renders "
        "no force, it limits the motion. Coverage is measured (claim 1); the scene's "
        "`min_coverage` gates are set below the worst of seeds 0-9.",
        "",
        *tables(rows, config, fixtures, organs),
        "",
        "## Verdicts on the paper's claims for this experiment",
        "",
        *verdicts(rows, episodes, config, fixtures, organs),
        "",
        "## Figures",
        "",
        "The paper's Figs. 15-17 are screenshots; it plots no force or distance for this scene.",
        "",
        "- `renders.png`: MuJoCo renders in place of Figs. 15-17 (seed 0, apf-guided).",
        "- `trajectory.png`: tip paths of seed 0 over the organs and fixtures, per controller.",
        "- `force.png` (layout of Fig. 13): force at the tip, raw and saturated, seed 0 and "
        "the seed with the largest raw peak.",
        "- `distance.png` (layout of Fig. 14): seed 0, the instrument to each fixture and to "
        "each organ, the whole arm to the organs.",
        "",
    ]
    path.write_text("\n".join(lines), encoding="utf-8")
