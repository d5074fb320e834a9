"""Distance backends: query time against the number of faces, and their agreement.

The paper computes the instrument-to-fixture distance by brute force over every face
("the minimum distance from this line segment to all faces") and speeds it up by
tracking the closest feature from one control cycle to the next (its Figure 9). The
library has three backends: ``brute`` (every face, numba), ``tracker`` (the paper's
tracking, numba) and ``coal`` (GJK through ``pinocchio.computeDistances``). This
experiment runs the distance benchmark's trajectories (:mod:`vfix.bench.distance_bench`)
over more face counts:

- single pair: the instrument shaft (one capsule) against one hull of 20-1000 faces
  while its tip circles the hull 5-15 mm off its surface at 1 kHz (the closest feature
  keeps moving), as ``vfix bench distance``'s ``single_<n>`` cases;
- whole arm: 8 arm capsules against 5 organ hulls of 20, 100 or 500 faces each
  (40 pairs per query), as its ``whole_arm`` case (100 faces).

Each backend runs the whole trajectory in order, every query timed (first one, the
initial full search, excluded); ``coal_batch`` is coal's C++ call alone, without reading
the results back into arrays. Agreement: the largest difference to ``brute`` over every
step and pair.

Run ``python comparisons/distance_backends.py`` (about 30 s) or ``--quick`` (200 steps,
fewer sizes). Results go to ``comparisons/results/distance_backends/``: ``results.md``,
``results.csv`` (one row per case and backend), ``query_time_vs_faces.png``. Timing
columns (``median_us``, ``p99_us``) change from run to run; the rest is deterministic.
"""

from __future__ import annotations

import sys
from pathlib import Path

from tqdm import tqdm

from vfix.bench.distance_bench import BACKENDS, run_case, single_case, whole_arm_case

# _common sits next to this script (``vfix compare`` loads it by path).
sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import pyplot, run_as_script, save_figure, write_csv

DEFAULT_OUT = Path(__file__).resolve().parent / "results" / "distance_backends"
FACES_SINGLE = (20, 50, 100, 200, 500, 1000)
FACES_ARM = (20, 100, 500)
STEPS = 4000
QUICK = {"faces_single": (20, 100), "faces_arm": (100,), "steps": 200}
TIMED = (*BACKENDS, "coal_batch")
COLOURS = {"brute": "tab:red", "tracker": "tab:green", "coal": "tab:blue", "coal_batch": "tab:cyan"}
# The distance benchmark's targets (vfix.bench.distance_bench.run_distance_bench).
TARGET_SPEEDUP_100 = 4.0
TARGET_TRACKER_VS_COAL_BATCH = 1.5
TARGET_WHOLE_ARM_US = 25.0
TARGET_AGREEMENT_M = 1e-9

CSV_FIELDS = (
    "case",
    "kind",
    "faces_per_hull",
    "hulls",
    "capsules",
    "steps",
    "backend",
    "median_us",
    "p99_us",
    "max_abs_diff_m",
    "tracker_fallbacks",
    "min_distance_m",
)
#: Columns that measure the machine (differ between runs).
TIMING_FIELDS = ("median_us", "p99_us")


def run_cases(config: dict) -> list[dict]:
    """Time every backend on every case; one row per (case, backend)."""
    steps = config["steps"]
    cases = [
        (f"single_{n}", "single", lambda n=n: single_case(n, steps, seed=n))
        for n in config["faces_single"]
    ]
    cases += [
        (f"whole_arm_{n}", "whole_arm", lambda n=n: whole_arm_case(steps, seed=0, n_faces=n))
        for n in config["faces_arm"]
    ]
    rows = []
    for name, kind, make in tqdm(cases, desc="distance backends", unit="case"):
        fixtures, segs, radii = make()
        out: dict = {}
        run_case(name, fixtures, segs, radii, out)
        faces = {len(f.hull.triangles) for f in fixtures}
        for backend in TIMED:
            exact = backend if backend != "coal_batch" else "coal"
            rows.append(
                {
                    "case": name,
                    "kind": kind,
                    "faces_per_hull": max(faces),
                    "hulls": len(fixtures),
                    "capsules": segs.shape[1],
                    "steps": steps,
                    "backend": backend,
                    "median_us": round(out[f"{name}_{backend}_median_us"], 3),
                    "p99_us": round(out[f"{name}_{backend}_p99_us"], 3),
                    # coal_batch computes coal's distances without reading them back.
                    "max_abs_diff_m": None
                    if backend == "coal_batch"
                    else out[f"{name}_{exact}_max_abs_diff_m"],
                    "tracker_fallbacks": out[f"{name}_tracker_fallbacks"]
                    if backend == "tracker"
                    else None,
                    "min_distance_m": round(out[f"{name}_min_distance_m"], 9),
                }
            )
    return rows


def summary(rows: list[dict]) -> dict:
    """The benchmark's headline figures, where the run has their cases."""
    idx = {(r["case"], r["backend"]): r for r in rows}
    s: dict = {}
    if ("single_100", "brute") in idx:
        s["tracker_speedup_vs_brute_100"] = (
            idx[("single_100", "brute")]["median_us"] / idx[("single_100", "tracker")]["median_us"]
        )
    if ("whole_arm_100", "tracker") in idx:
        s["tracker_vs_coal_batch_arm_100"] = (
            idx[("whole_arm_100", "tracker")]["median_us"]
            / idx[("whole_arm_100", "coal_batch")]["median_us"]
        )
        s["whole_arm_100_fastest_exact_us"] = min(
            idx[("whole_arm_100", b)]["median_us"] for b in BACKENDS
        )
    s["agreement_max_abs_m"] = max(
        r["max_abs_diff_m"] for r in rows if r["max_abs_diff_m"] is not None
    )
    return s


def write_markdown(path: Path, rows: list[dict], config: dict, reading: str) -> None:
    """results.md: timing table, agreement table, the benchmark's targets, the reading."""
    cases = list(dict.fromkeys(r["case"] for r in rows))
    idx = {(r["case"], r["backend"]): r for r in rows}
    lines = [
        "# Distance backends: query time vs faces, and agreement",
        "",
        "Written by `comparisons/distance_backends.py` (its docstring has the cases). "
        f"{config['steps']} steps of a 1 kHz trajectory per case; every query timed, the "
        "first (initial full search) excluded. **Timings change from run to run** (this "
        "machine has 2 cores shared with whatever else runs); the agreement columns do not.",
        "",
        "## Query time [us], median / p99",
        "",
        "| case | faces per hull | pairs | " + " | ".join(TIMED) + " |",
        "|---|---|---|" + "---|" * len(TIMED),
    ]
    for c in cases:
        r0 = idx[(c, "brute")]
        cells = [f"{idx[(c, b)]['median_us']:.2f} / {idx[(c, b)]['p99_us']:.2f}" for b in TIMED]
        lines.append(
            f"| {c} | {r0['faces_per_hull']} | {r0['hulls'] * r0['capsules']} | "
            + " | ".join(cells)
            + " |"
        )
    lines += [
        "",
        "## Agreement with brute force",
        "",
        "Largest |d - d_brute| over every step and pair [m]; tracker fallbacks: queries "
        "where the tracked features did not certify the minimum and it searched again.",
        "",
        "| case | tracker [m] | coal [m] | tracker fallbacks | min distance [mm] |",
        "|---|---|---|---|---|",
    ]
    for c in cases:
        t, k = idx[(c, "tracker")], idx[(c, "coal")]
        lines.append(
            f"| {c} | {t['max_abs_diff_m']:.1e} | {k['max_abs_diff_m']:.1e} | "
            f"{t['tracker_fallbacks']} / {t['steps']} | {1e3 * t['min_distance_m']:.2f} |"
        )
    s = summary(rows)
    lines += [
        "",
        "## The distance benchmark's targets",
        "",
        "| figure | value | target | met |",
        "|---|---|---|---|",
    ]
    for key, label, target, ok in (
        ("tracker_speedup_vs_brute_100", "brute / tracker median, 1 capsule, 100 faces",
         f">= {TARGET_SPEEDUP_100:g}", lambda v: v >= TARGET_SPEEDUP_100),
        ("tracker_vs_coal_batch_arm_100", "tracker / coal_batch median, whole arm, 100 faces",
         f"<= {TARGET_TRACKER_VS_COAL_BATCH:g}", lambda v: v <= TARGET_TRACKER_VS_COAL_BATCH),
        ("whole_arm_100_fastest_exact_us", "fastest exact backend, whole arm, 100 faces [us]",
         f"<= {TARGET_WHOLE_ARM_US:g}", lambda v: v <= TARGET_WHOLE_ARM_US),
        ("agreement_max_abs_m", "largest disagreement with brute [m]",
         f"<= {TARGET_AGREEMENT_M:g}", lambda v: v <= TARGET_AGREEMENT_M),
    ):  # fmt: skip
        if key in s:
            v = s[key]
            lines.append(f"| {label} | {v:.3g} | {target} | {'yes' if ok(v) else 'no'} |")
    lines += ["", "## Reading", "", reading, ""]
    path.write_text("\n".join(lines), encoding="utf-8")


def reading_of(rows: list[dict]) -> str:
    """One paragraph saying what the numbers show; every number is computed from them."""
    idx = {(r["case"], r["backend"]): r for r in rows}
    single = sorted({r["faces_per_hull"] for r in rows if r["kind"] == "single"})
    arm = sorted({r["faces_per_hull"] for r in rows if r["kind"] == "whole_arm"})
    out = []
    lo, hi = single[0], single[-1]

    def med(case: str, b: str) -> float:
        return idx[(case, b)]["median_us"]

    out.append(
        f"One capsule against one hull: brute force grows with the faces "
        f"({med(f'single_{lo}', 'brute'):.1f} us at {lo} faces, "
        f"{med(f'single_{hi}', 'brute'):.1f} us at {hi}), the tracker does not "
        f"({med(f'single_{lo}', 'tracker'):.1f} and {med(f'single_{hi}', 'tracker'):.1f} us: "
        "it checks the tracked feature's neighbours only, the paper's Figure 9), and coal "
        f"costs about the same whatever the size ({med(f'single_{lo}', 'coal'):.1f} and "
        f"{med(f'single_{hi}', 'coal'):.1f} us, of which "
        f"{med(f'single_{hi}', 'coal_batch'):.1f} us is its C++ call: the rest is Python "
        "reading back normals and witness points)."
    )
    cross = next(
        (n for n in single if med(f"single_{n}", "tracker") < med(f"single_{n}", "brute")), None
    )
    if cross is not None:
        out.append(
            "The tracker is faster than brute force at every size run."
            if cross == single[0]
            else f"The tracker is faster than brute force from {cross} faces on."
        )
    if arm:
        a_lo, a_hi = arm[0], arm[-1]

        def span(b: str, fmt: str) -> str:
            a, z = med(f"whole_arm_{a_lo}", b), med(f"whole_arm_{a_hi}", b)
            return f"{a:{fmt}}" if a_lo == a_hi else f"{a:{fmt}}-{z:{fmt}}"

        sizes = f"{a_lo}" if a_lo == a_hi else f"{a_lo}-{a_hi}"
        out.append(
            f"The whole arm (40 pairs, {sizes} faces per hull): tracker {span('tracker', '.1f')}"
            f" us, coal's C++ batch {span('coal_batch', '.1f')} us but {span('coal', '.0f')} us "
            f"with its results read back pair by pair, brute {span('brute', '.0f')} us."
        )
    s = summary(rows)
    if "tracker_speedup_vs_brute_100" in s:
        v = s["tracker_speedup_vs_brute_100"]
        out.append(
            f"At 100 faces the tracker is {v:.1f}x faster than brute force"
            + (
                f", below the benchmark's target of {TARGET_SPEEDUP_100:g}x: numba's brute "
                "force is already fast at that size, the gain comes with more faces."
                if v < TARGET_SPEEDUP_100
                else "."
            )
        )
    tracked = [r for r in rows if r["backend"] == "tracker"]
    initial_only = all(r["tracker_fallbacks"] == r["hulls"] * r["capsules"] for r in tracked)
    out.append(
        f"Every backend agrees with brute force to {s['agreement_max_abs_m']:.1e} m at every "
        "step; "
        + (
            "the tracker searched all faces only for its first query of each pair."
            if initial_only
            else "tracker full searches per trajectory: "
            + ", ".join(f"{r['case']} {r['tracker_fallbacks']}" for r in tracked)
            + "."
        )
        + " The timings are one run on a shared 2-core machine and change when rerun; the "
        "agreement and fallback numbers do not."
    )
    return " ".join(out)


def plot_times(path: Path, rows: list[dict]) -> Path:
    """Median query time (solid, markers) and p99 (dashed) against faces per hull."""
    plt = pyplot()
    import matplotlib.ticker

    fig, axes = plt.subplots(1, 2, figsize=(12, 4.8))
    for ax, kind, title in zip(
        axes,
        ("single", "whole_arm"),
        ("one capsule vs one hull", "whole arm: 8 capsules vs 5 hulls (40 pairs)"),
        strict=True,
    ):
        for b in TIMED:
            sel = sorted(
                (r for r in rows if r["kind"] == kind and r["backend"] == b),
                key=lambda r: r["faces_per_hull"],
            )
            if not sel:
                continue
            x = [r["faces_per_hull"] for r in sel]
            ax.plot(x, [r["median_us"] for r in sel], "o-", color=COLOURS[b], label=f"{b} median")
            ax.plot(x, [r["p99_us"] for r in sel], "--", color=COLOURS[b], lw=0.9, alpha=0.8,
                    label=f"{b} p99")  # fmt: skip
        ax.set_xscale("log")
        ax.set_yscale("log")
        # Ticks at the sizes run, in plain numbers (log minor labels overlap).
        sizes = sorted({r["faces_per_hull"] for r in rows if r["kind"] == kind})
        ax.set_xticks(sizes)
        ax.set_xticklabels([str(n) for n in sizes])
        ax.xaxis.set_minor_locator(matplotlib.ticker.NullLocator())
        ax.set_xlabel("faces per hull")
        ax.set_ylabel("query time [us]")
        ax.set_title(title)
        ax.grid(alpha=0.3, which="both")
    axes[0].legend(fontsize=7, ncol=2)
    fig.suptitle("Distance query time per control cycle (one run; timings vary between runs)")
    return save_figure(fig, path)


def main(out_dir: Path | None = None, quick: bool = False) -> dict:
    """Time the backends over face counts and write results.md, results.csv, the plot.

    Args:
        out_dir: Output folder (default ``comparisons/results/distance_backends``).
        quick: 200 steps, 20 and 100 faces single, 100 faces whole arm.

    Returns:
        ``{"rows": one row per (case, backend) (results.csv), "summary": the benchmark's
        headline figures, "paths": {name: Path}, "config": the grid}``.
    """
    out = Path(out_dir) if out_dir is not None else DEFAULT_OUT
    out.mkdir(parents=True, exist_ok=True)
    config = {"faces_single": FACES_SINGLE, "faces_arm": FACES_ARM, "steps": STEPS}
    if quick:
        config.update(QUICK)
    rows = run_cases(config)
    paths = {
        "csv": out / "results.csv",
        "md": out / "results.md",
        "png": out / "query_time_vs_faces.png",
    }
    write_csv(paths["csv"], rows, CSV_FIELDS)
    write_markdown(paths["md"], rows, config, reading_of(rows))
    plot_times(paths["png"], rows)
    return {"rows": rows, "summary": summary(rows), "paths": paths, "config": config}


def _summary_lines(result: dict) -> list[str]:
    """The benchmark's headline figures as text (printed by the script)."""
    return [f"  {key}: {value:.4g}" for key, value in result["summary"].items()]


if __name__ == "__main__":
    run_as_script(
        main,
        __doc__,
        DEFAULT_OUT,
        "200 steps, fewer sizes",
        count="rows",
        before_paths=_summary_lines,
    )
