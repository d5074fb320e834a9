"""Distance backends along smooth 1 kHz trajectories: time per query and agreement.

Cases (seeded, reproducible):

* ``single_20`` / ``single_100`` / ``single_500``: the instrument shaft (one capsule,
  radius 4 mm) pivoting about a trocar 12 cm above a hull of 20 / 100 / 500 faces while
  its tip circles the hull 5-15 mm from its surface (tip speed ~5 cm/s), so the closest
  feature keeps moving over the hull; the shaft length inside the body changes each step.
* ``whole_arm``: 8 capsules along an arm (radii 6 cm to 4 mm) swaying smoothly, the
  instrument tip 1-2 cm from 5 organ hulls of 100 faces each (S x M = 40 pairs).

Each backend runs the whole trajectory in order (the tracker relies on it); every query is
timed with ``time.perf_counter_ns`` with the garbage collector disabled, the first query
(initial full search) excluded. ``coal_batch`` is the C++ part of the coal backend alone
(placements + ``pinocchio.computeDistances``), without reading the results back.
"""

from __future__ import annotations

import gc
import json
import math
import os
import time
from collections.abc import Callable

import numpy as np
from tqdm import tqdm

from vfix.distance import DistanceEngine
from vfix.fixtures import Fixture, FixtureSet
from vfix.geometry.convex_hull import ConvexHull

BACKENDS = ("brute", "tracker", "coal")
DT_S = 1e-3  # 1 kHz control cycle


def _sphere_hull(rng: np.random.Generator, n_faces: int, center, radii) -> ConvexHull:
    """Hull of ``n_faces / 2 + 2`` random points on an ellipsoid (all on the hull)."""
    x = rng.normal(size=(n_faces // 2 + 2, 3))
    x /= np.linalg.norm(x, axis=1)[:, None]
    return ConvexHull.from_points(np.asarray(center) + x * np.asarray(radii))


def _fixture_set(hulls: list[ConvexHull]) -> FixtureSet:
    return FixtureSet([Fixture(f"organ{k}", h, h.vertices.copy()) for k, h in enumerate(hulls)])


def single_case(n_faces: int, steps: int, seed: int = 0):
    """Shaft vs one hull: (fixtures, segments (T, 1, 2, 3), radii (1,))."""
    rng = np.random.default_rng(seed)
    hull = _sphere_hull(rng, n_faces, (0.45, 0.0, 0.05), (0.03, 0.025, 0.02))
    trocar = np.array([0.45, 0.02, 0.17])
    t = np.arange(steps) * DT_S
    phase = 2 * np.pi * 0.25 * t
    gap = 0.045 + 0.005 * np.sin(2 * np.pi * 0.7 * t)
    tip = np.stack(
        [0.45 + gap * np.cos(phase), gap * np.sin(phase), 0.05 + 0.01 * np.sin(2 * phase)], 1
    )
    seg = np.stack([np.broadcast_to(trocar, tip.shape), tip], axis=1)[:, None]
    return _fixture_set([hull]), np.ascontiguousarray(seg), np.array([0.004])


def whole_arm_case(steps: int, seed: int = 0, n_faces: int = 100):
    """8 arm capsules vs 5 organ hulls of ``n_faces`` faces: (fixtures, segments, radii)."""
    rng = np.random.default_rng(seed)
    centers = [
        (0.45, 0.06, 0.0),
        (0.45, -0.06, 0.0),
        (0.52, 0.0, -0.04),
        (0.38, 0.0, -0.04),
        (0.50, 0.08, -0.07),
    ]
    hulls = [_sphere_hull(rng, n_faces, c, (0.035, 0.03, 0.025)) for c in centers]
    chain = np.array([[0, 0, 0], [0, 0, 0.33], [0.05, 0, 0.55], [0.2, 0, 0.62],
                      [0.35, 0, 0.55], [0.42, 0, 0.45], [0.45, 0, 0.35], [0.45, 0, 0.25],
                      [0.45, 0, 0.0]])  # fmt: skip
    weight = np.linspace(0.0, 1.0, len(chain))[:, None] ** 2
    segs = np.empty((steps, 8, 2, 3))
    for k in range(steps):
        t = k * DT_S
        a = 0.05 * math.sin(2 * np.pi * 0.3 * t)
        rot = np.array([[math.cos(a), -math.sin(a), 0], [math.sin(a), math.cos(a), 0], [0, 0, 1]])
        w = 2 * np.pi * t
        sway = [0.015 * math.sin(0.5 * w), 0.015 * math.cos(0.4 * w), 0.01 * math.sin(0.7 * w)]
        p = chain @ rot.T + weight * np.array(sway)
        segs[k, :, 0], segs[k, :, 1] = p[:-1], p[1:]
    radii = np.array([0.06, 0.06, 0.05, 0.05, 0.04, 0.04, 0.03, 0.004])
    return _fixture_set(hulls), segs, radii


def _time(fn: Callable[[np.ndarray], object], segs: np.ndarray) -> np.ndarray:
    """Per-step wall time [ns] of ``fn(segs[k])`` in trajectory order, first step excluded."""
    ts = np.empty(len(segs) - 1)
    fn(segs[0])
    gc.collect()
    gc.disable()
    try:
        for k in range(1, len(segs)):
            t0 = time.perf_counter_ns()
            fn(segs[k])
            ts[k - 1] = time.perf_counter_ns() - t0
    finally:
        gc.enable()
    return ts


def run_case(
    name: str, fixtures: FixtureSet, segs: np.ndarray, radii: np.ndarray, out: dict
) -> float:
    """Time every backend along ``segs`` (T, S, 2, 3) [m] and compare their distances.

    Writes into ``out``: ``{name}_{backend}_median_us`` / ``_p99_us`` [µs],
    ``{name}_coal_batch_*`` (coal's C++ part alone), ``{name}_tracker_fallbacks``,
    ``{name}_{backend}_max_abs_diff_m`` (largest distance difference to brute over every
    step and pair [m]) and ``{name}_min_distance_m``.

    Returns:
        The largest ``max_abs_diff_m`` over the backends [m].
    """
    dist = {}
    for backend in BACKENDS:
        eng = DistanceEngine(fixtures, backend, n_segments=segs.shape[1])
        ts = _time(lambda s, e=eng: e.query(s, radii), segs)
        out[f"{name}_{backend}_median_us"] = float(np.median(ts)) / 1e3
        out[f"{name}_{backend}_p99_us"] = float(np.percentile(ts, 99)) / 1e3
        if backend == "tracker":
            out[f"{name}_tracker_fallbacks"] = int(eng.fallback_count)
        if backend == "coal":
            ts = _time(lambda s, e=eng: e._impl.compute(s, radii), segs)
            out[f"{name}_coal_batch_median_us"] = float(np.median(ts)) / 1e3
            out[f"{name}_coal_batch_p99_us"] = float(np.percentile(ts, 99)) / 1e3
        eng = DistanceEngine(fixtures, backend, n_segments=segs.shape[1])
        dist[backend] = np.array([eng.query(s, radii).distance.copy() for s in segs])
    out[f"{name}_min_distance_m"] = float(dist["brute"].min())
    for b in BACKENDS:
        out[f"{name}_{b}_max_abs_diff_m"] = float(np.abs(dist[b] - dist["brute"]).max())
    return max(out[f"{name}_{b}_max_abs_diff_m"] for b in BACKENDS)


def run_distance_bench(json_path: str | None, *, quick: bool = False) -> dict:
    """Time brute, tracker and coal along smooth 1 kHz trajectories; print a table.

    Args:
        json_path: Where to write the results as JSON (directories are created), or None.
        quick: 200 steps per case instead of 4000 (a smoke run for tests).

    Returns:
        Medians and p99 [µs] per case and backend (``{case}_{backend}_median_us``,
        ``..._p99_us``, ``{case}_coal_batch_*``), tracker fallbacks, and the summary keys
        ``tracker_speedup_vs_brute_100`` (brute / tracker median, one capsule, 100 faces;
        target >= 4), ``tracker_vs_coal_batch`` (tracker / coal-batch median, whole arm;
        target <= 1.5), ``whole_arm_median_us`` (fastest exact backend; target <= 25) and
        ``agreement_max_abs_m`` (largest distance difference to brute over every step).
    """
    steps = 200 if quick else 4000
    cases = [(f"single_{n}", lambda n=n: single_case(n, steps, seed=n)) for n in (20, 100, 500)]
    cases.append(("whole_arm", lambda: whole_arm_case(steps)))
    out: dict = {"steps": steps, "quick": quick, "cpu_count": os.cpu_count()}
    agreement = 0.0
    for name, make in tqdm(cases, desc="distance bench", unit="case"):
        fixtures, segs, radii = make()
        out[f"{name}_faces"] = [len(f.hull.triangles) for f in fixtures]
        agreement = max(agreement, run_case(name, fixtures, segs, radii, out))
    out["agreement_max_abs_m"] = agreement
    out["tracker_speedup_vs_brute_100"] = (
        out["single_100_brute_median_us"] / out["single_100_tracker_median_us"]
    )
    out["tracker_vs_coal_batch"] = (
        out["whole_arm_tracker_median_us"] / out["whole_arm_coal_batch_median_us"]
    )
    out["whole_arm_median_us"] = min(out[f"whole_arm_{b}_median_us"] for b in BACKENDS)
    out["targets_met"] = {
        "tracker_speedup_vs_brute_100>=4": out["tracker_speedup_vs_brute_100"] >= 4.0,
        "tracker_vs_coal_batch<=1.5": out["tracker_vs_coal_batch"] <= 1.5,
        "whole_arm_median_us<=25": out["whole_arm_median_us"] <= 25.0,
        "agreement_max_abs_m<=1e-9": out["agreement_max_abs_m"] <= 1e-9,
    }
    _print_table(out, [name for name, _ in cases])
    if json_path:
        os.makedirs(os.path.dirname(os.path.abspath(json_path)), exist_ok=True)
        with open(json_path, "w", encoding="utf-8") as fh:
            json.dump(out, fh, indent=2, sort_keys=True)
    return out


def _print_table(out: dict, cases: list[str]) -> None:
    """The bench table on stdout (the CLI's output, hence print)."""
    cols = [*BACKENDS, "coal_batch"]
    print(f"{'case':<11} {'faces':>9} " + " ".join(f"{c + ' med/p99 µs':>22}" for c in cols))
    for name in cases:
        faces = out[f"{name}_faces"]
        cells = [
            f"{out[f'{name}_{c}_median_us']:9.2f} / {out[f'{name}_{c}_p99_us']:9.2f}" for c in cols
        ]
        print(f"{name:<11} {max(faces):>9} " + " ".join(f"{c:>22}" for c in cells))
    print(
        f"tracker speed-up vs brute (100 faces): {out['tracker_speedup_vs_brute_100']:.1f}x | "
        f"tracker / coal batch (whole arm): {out['tracker_vs_coal_batch']:.2f} | "
        f"whole arm median: {out['whole_arm_median_us']:.1f} µs | "
        f"max disagreement: {out['agreement_max_abs_m']:.1e} m"
    )
