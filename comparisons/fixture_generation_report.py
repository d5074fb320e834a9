"""results.md of ``fixture_generation.py``: the marked points needed for full coverage,
the coverage table, and a reading computed from the numbers.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from vfix.geometry import Box, Shape


@dataclass(frozen=True)
class Needed:
    """Marked points needed for 100 % coverage in one (organ, inflation, noise) case.

    Attributes:
        first: Smallest n_points of the grid at which every seed covers 100 %, or None.
        lost_at: Larger n_points of the grid at which some seed does not.
    """

    first: int | None
    lost_at: tuple[int, ...]

    def text(self, grid_max: int) -> str:
        """``"60"``, ``"16 (not at 480)"`` or ``"> 480"``."""
        if self.first is None:
            return f"> {grid_max}"
        lost = ", ".join(map(str, self.lost_at))
        return f"{self.first} (not at {lost})" if lost else str(self.first)


def points_needed(rows: list[dict]) -> dict[tuple[str, float, float], Needed]:
    """(organ, inflation, noise_mm) -> the marked points needed for full coverage."""
    out: dict[tuple[str, float, float], Needed] = {}
    cases = sorted({(r["organ"], r["inflation"], r["noise_mm"]) for r in rows})
    for case in cases:
        series = sorted(
            (r["n_points"], r["seeds_full"] == r["n_seeds"])
            for r in rows
            if (r["organ"], r["inflation"], r["noise_mm"]) == case
        )
        full = [n for n, ok in series if ok]
        first = full[0] if full else None
        lost = tuple(n for n, ok in series if first is not None and n > first and not ok)
        out[case] = Needed(first, lost)
    return out


def write_markdown(
    path: Path,
    rows: list[dict],
    config: dict,
    reading: str,
    cluster_radius_m: float,
    coverage_samples: int,
) -> None:
    """results.md: set-up, points-needed table, coverage table, the reading
    (``cluster_radius_m``, ``coverage_samples``: the marking's scatter and the surface
    samples of the coverage, for the set-up).
    """
    organs, inflations, noises = config["organs"], config["inflations"], config["noises_m"]
    grid_max = max(config["n_points"])
    needed = points_needed(rows)
    noise_mm = [round(v * 1e3, 6) for v in noises]
    lines = [
        "# Fixture generation: coverage vs marked points, noise and inflation",
        "",
        "Written by `comparisons/fixture_generation.py` (its docstring has the design).",
        f"Organs (robot base frame, trocar at {config['trocar_mm']} mm): "
        + "; ".join(config["organ_descriptions"])
        + ".",
        f"Marks: n_points in {list(config['n_points'])}, at max(4, n_points // 4) key "
        "positions spread over the surface (box: its 8 corners), each mark within "
        f"{cluster_radius_m * 1e3:g} mm of its key position plus Gaussian noise; "
        f"{len(config['seeds'])} seeds; coverage from {coverage_samples} surface samples.",
        "",
        "## Marked points needed for 100 % coverage on every seed",
        "",
        "Smallest n_points of the grid at which every seed covers the whole organ surface; "
        f"`(not at N)`: a larger N loses it again; `> {grid_max}`: never in the grid.",
        "",
        "| organ | inflation | " + " | ".join(f"noise {v:g} mm" for v in noise_mm) + " |",
        "|---|---|" + "---|" * len(noise_mm),
    ]
    for organ, s in itertools.product(organs, inflations):
        cells = [needed[(organ, s, v)].text(grid_max) for v in noise_mm]
        lines.append(f"| {organ} | {s:g} | " + " | ".join(cells) + " |")
    lines += [
        "",
        "## Mean coverage [%] over seeds (seeds with 100 % in brackets)",
        "",
        "Key points: mean number after merging, at the smallest / largest noise.",
        "",
        "| organ | n_points | key positions | key points | "
        + " | ".join(f"{v:g} mm, x{s:g}" for v in noise_mm for s in inflations)
        + " |",
        "|---|---|---|---|" + "---|" * (len(noise_mm) * len(inflations)),
    ]
    index = {(r["organ"], r["n_points"], r["noise_mm"], r["inflation"]): r for r in rows}
    for organ, n in itertools.product(organs, config["n_points"]):
        cells = []
        for v, s in itertools.product(noise_mm, inflations):
            r = index[(organ, n, v, s)]
            cells.append(f"{100 * r['coverage_mean']:.1f} ({r['seeds_full']})")
        places = index[(organ, n, noise_mm[0], inflations[0])]["n_key_positions"]
        keys = "/".join(
            f"{index[(organ, n, v, inflations[0])]['key_points_mean']:g}"
            for v in (noise_mm[0], noise_mm[-1])
        )
        lines.append(f"| {organ} | {n} | {places} | {keys} | " + " | ".join(cells) + " |")
    lines += ["", "## Reading", "", reading, ""]
    path.write_text("\n".join(lines), encoding="utf-8")


def reading_of(
    rows: list[dict], config: dict, organs: dict[str, Shape], key_positions_60: int
) -> str:
    """One paragraph saying what the numbers show; every number is computed from them
    (``key_positions_60``: the places marked for 60 marks, the paper's number).
    """
    needed = points_needed(rows)
    inflations = config["inflations"]
    noise_mm = [round(v * 1e3, 6) for v in config["noises_m"]]
    grid_max = max(config["n_points"])
    ref = 0.5 if 0.5 in noise_mm else noise_mm[0]
    index = {(r["organ"], r["n_points"], r["noise_mm"], r["inflation"]): r for r in rows}
    sentences = []
    per_organ = "; ".join(
        f"{organ}: "
        + ", ".join(f"{needed[(organ, s, ref)].text(grid_max)} at x{s:g}" for s in inflations)
        for organ in organs
    )
    sentences.append(
        f"With {ref:g} mm marking noise, full coverage on every seed needs {per_organ} "
        "marked points."
    )
    curved = [o for o in organs if not isinstance(organs[o], Box)]
    if curved and 60 in config["n_points"]:
        at60 = ", ".join(
            f"{o} {100 * index[(o, 60, ref, max(inflations))]['coverage_mean']:.0f} %"
            for o in curved
        )
        sentences.append(
            f"Curved organs are the hard case: with 60 marks (the paper's number; here at "
            f"{key_positions_60} key positions) a x{max(inflations):g} fixture covers only "
            f"{at60} of the surface, because the hull of K surface points cuts under the "
            "surface between them, and scaling a face about the centre by s only brings it "
            "out to the surface where the face's key points lie within an angle theta of the "
            "surface point with cos(theta) >= 1/s (theta <= "
            f"{np.degrees(np.arccos(1 / max(inflations))):.0f} deg at x{max(inflations):g}, "
            f"{np.degrees(np.arccos(1 / min(inflations))):.0f} deg at x{min(inflations):g}): "
            "the key positions must be dense."
        )
        lo, hi = noise_mm[0], noise_mm[-1]
        o = curved[0]
        c_lo = 100 * index[(o, 60, lo, max(inflations))]["coverage_mean"]
        c_hi = 100 * index[(o, 60, hi, max(inflations))]["coverage_mean"]
        k_lo = index[(o, 60, lo, max(inflations))]["key_points_mean"]
        k_hi = index[(o, 60, hi, max(inflations))]["key_points_mean"]
        if c_hi > c_lo:
            sentences.append(
                f"Noise does not hurt them, it helps (the {o} at 60 marks, "
                f"x{max(inflations):g}: {c_lo:.0f} % at {lo:g} mm, {c_hi:.0f} % at {hi:g} mm): "
                "the merge radius (0.45 x the gap between key positions) becomes smaller than "
                f"a cluster of noisy marks, so clusters split ({k_lo:g} key points at {lo:g} mm, "
                f"{k_hi:g} at {hi:g} mm, for {key_positions_60} key positions) and the marks "
                "scattered outward become hull vertices that push the fixture out."
            )
        else:
            sentences.append(
                f"Noise lowers their coverage (the {o} at 60 marks, x{max(inflations):g}: "
                f"{c_lo:.0f} % at {lo:g} mm, {c_hi:.0f} % at {hi:g} mm)."
            )
    boxes = [o for o in organs if isinstance(organs[o], Box)]
    for o in boxes:
        h = float(organs[o].half_extents.min())
        sentences.append(
            f"The {o} is covered by its 8 corners with few marks at low noise; what limits "
            "it is noise, "
            "because scaling about the vertex mean gives the thinnest side the smallest clearance "
            f"((s - 1) x {1e3 * h:g} mm = {1e3 * h * (min(inflations) - 1):.1f} mm at "
            f"x{min(inflations):g}), so the marks must average the noise down below that."
        )
    merged = sorted(
        {
            (r["organ"], r["n_points"], r["noise_mm"])
            for r in rows
            if r["key_points_mean"] < r["n_key_positions"]
        }
    )
    if merged:
        cases = ", ".join(f"{o} {n} marks at {v:g} mm" for o, n, v in merged)
        sentences.append(
            "More marks are not always better: the merge rule chains points closer than the "
            "threshold, so with many noisy marks two clusters can bridge and two key "
            f"positions collapse into one key point (fewer key points than places in: {cases}), "
            "which uncovers a whole corner or cap."
        )
    lost = [(k, v) for k, v in needed.items() if v.lost_at]
    if lost:
        sentences.append(
            "Cases that lose full coverage again at a larger n_points: "
            + ", ".join(f"{o} x{s:g} {v:g} mm at {list(n.lost_at)}" for (o, s, v), n in lost)
            + "."
        )
    worst = max(rows, key=lambda r: r["worst_outside_mm"])
    sentences.append(
        f"The largest miss of the organ surface was {worst['worst_outside_mm']:.1f} mm "
        f"({worst['organ']}, {worst['n_points']} marks, {worst['noise_mm']:g} mm, "
        f"x{worst['inflation']:g}); IK missed a target by at most "
        f"{max(r['max_ik_error_um'] for r in rows):.2f} um, so the marks are where the "
        "surgeon aimed."
    )
    return " ".join(sentences)
