"""How fast closed-loop episodes run: the task phase of every shipped scenario with one
controller, as simulated time per wall-clock second (``vfix bench episode``).

The task loop is the whole 1 kHz cycle: MuJoCo's two half-steps, the judge (organs and
fixtures), the simulated hand, ``Controller.step`` and the log. The marking phase and the
scene's construction are left out (their wall time is in ``marking_wall_s``). One
episode per scenario after a warm-up episode, so compilation and caches are not counted.
"""

from __future__ import annotations

import dataclasses
import json
import statistics
from pathlib import Path

from tqdm import tqdm

from vfix.scenarios import load_scenario, shipped_scenarios
from vfix.sim import run_episode
from vfix.sim.marking_phase import MARKING_OUTCOMES


def _short(scenario):
    """The first 2.5 s of the task, without the marking phase."""
    sim = dataclasses.replace(scenario.sim, marking_phase=False)
    return dataclasses.replace(scenario, duration_s=min(scenario.duration_s, 2.5), sim=sim)


def run_episode_bench(
    json_path: str | None, *, quick: bool = False, controller: str = "qp"
) -> dict:
    """Run the task phase of every shipped scenario once with ``controller``.

    Args:
        json_path: Where to write the results as JSON, or None.
        quick: The first 2.5 s of each task, and no marking phase.
        controller: A name of :data:`vfix.control.CONTROLLER_NAMES`.

    Returns:
        ``realtime_factor_median`` (over scenarios) and per scenario its
        ``realtime_factor``, ``task_s`` (simulated), ``task_wall_s``, ``marking_wall_s``
        and the median controller step [µs].
    """
    paths = shipped_scenarios()
    scenarios = [load_scenario(p) for p in paths]
    if quick:
        scenarios = [_short(s) for s in scenarios]
    run_episode(scenarios[0], controller)  # warm-up: compiled kernels, caches
    MARKING_OUTCOMES.clear()  # every scenario's marking_wall_s is its own marking phase's
    per: dict[str, dict] = {}
    for s in tqdm(scenarios, desc=f"episodes ({controller})", unit="scenario"):
        result = run_episode(s, controller)
        per[s.name] = {
            "realtime_factor": round(result.realtime_factor, 2),
            "task_s": s.duration_s,
            "task_wall_s": round(result.wall_time_s, 3),
            "marking_wall_s": round(result.marking_wall_time_s, 3),
            "step_median_us": round(float(statistics.median(result.log.step_time_us)), 1),
        }
    factors = [v["realtime_factor"] for v in per.values()]
    out = {
        "controller": controller,
        "realtime_factor_median": round(statistics.median(factors), 2),
        "realtime_factor_min": min(factors),
        "scenarios": per,
    }
    print(f"task phase with {controller}, 1 kHz (simulated s per wall-clock s):")
    for name, v in per.items():
        print(f"  {name:22s} {v['realtime_factor']:6.1f}x   step {v['step_median_us']:6.1f} µs")
    print(
        f"  median {out['realtime_factor_median']:.1f}x, slowest {out['realtime_factor_min']:.1f}x"
    )
    if json_path is not None:
        Path(json_path).parent.mkdir(parents=True, exist_ok=True)
        Path(json_path).write_text(json.dumps(out, indent=2) + "\n")
    return out
