"""Where the QP filter's microseconds go: ``vfix bench controller --profile``.

The filter runs the bench's closed loop (:mod:`vfix.bench.controller_bench`: the same
scene, path and warm-up). At every cycle, after the real step, each part of a step is
called again on that cycle's state and timed on its own (``perf_counter_ns``, gc off):

- ``kinematics``: :meth:`RobotModel.update` (compiled FK and WORLD Jacobians);
- ``distances``: the damper's distance-engine query (every capsule x every fixture);
- ``assembly``: the whole build of the problem (kinematics and distances again, the RCM,
  the cost, the rows of every family, the joint box), so ``assembly - kinematics -
  distances`` is the rest of the build;
- ``solve``: the solver alone (daqp by default) on the built problem;
- ``check``: the feasibility check of its answer and the clip to the box (one compiled
  call);
- ``step``: the whole :meth:`Controller.step`; ``step - assembly - solve - check`` is the
  base class (input check, status, diagnostics, the families' state).

Calling a part again warms its caches, so the parts' medians add up to a little less than
the step's: the difference is shown, not hidden.
"""

from __future__ import annotations

import gc
import time

import numpy as np
from tqdm import tqdm

from vfix.control.qp_kernels import check_and_clip
from vfix.control.registry import make_controller
from vfix.robot import RobotModel

PARTS = ("kinematics", "distances", "assembly", "solve", "check", "step")


def profile_qp_step(robot: RobotModel, fixtures, n_steps: int, n_warm: int) -> dict:
    """Median and p99 [µs] of every part of :data:`PARTS` over ``n_steps`` cycles of the
    bench loop (after ``n_warm`` untimed ones), with the derived ``rest_of_assembly`` and
    ``base_class``.
    """
    from vfix.bench.closed_loop import DT_S, tip_path

    qp = make_controller("qp", robot, fixtures, robot.description.trocar_in_base)
    damper = qp.damper
    caps, radii = damper._caps, damper._radii
    times = {part: np.zeros(n_steps) for part in PARTS}

    def timed(call, *args):
        t0 = time.perf_counter_ns()
        value = call(*args)
        return (time.perf_counter_ns() - t0) / 1e3, value

    q = robot.home_q.copy()
    robot.update(q)
    p0 = robot.tip_position()
    was_enabled, _ = gc.isenabled(), gc.collect()
    gc.disable()
    try:
        for k in tqdm(range(-n_warm, n_steps), desc="qp step profile", leave=False):
            goal, v_goal = tip_path((k + n_warm) * DT_S, p0)
            robot.update(q)
            v_des = v_goal + 20.0 * (goal - robot.tip_position())
            step_us, out = timed(qp.step, q, v_des, DT_S)
            if k >= 0:
                segments = robot.capsule_segments()[caps]
                row = {"step": step_us}
                row["kinematics"] = timed(robot.update, q)[0]
                row["distances"] = timed(damper.engine.query, segments, radii)[0]
                row["assembly"], built = timed(qp._assemble, q, v_des, DT_S, 0.0)
                row["solve"], (x, _) = timed(qp.backend.solve, built)
                answer = (x, built.M, built.lo, built.hi, built.n_hard, np.inf)
                row["check"] = 0.0 if x is None else timed(check_and_clip, *answer)[0]
                for part, value in row.items():
                    times[part][k] = value
            q = q + out.qdot * DT_S
    finally:
        if was_enabled:
            gc.enable()
    med = {part: float(np.median(t)) for part, t in times.items()}
    out = {part: {"median_us": med[part], "p99_us": float(np.percentile(t, 99))}
           for part, t in times.items()}  # fmt: skip
    out["rest_of_assembly"] = {"median_us": med["assembly"] - med["kinematics"] - med["distances"]}
    out["base_class"] = {"median_us": med["step"] - med["assembly"] - med["solve"] - med["check"]}
    return out


def format_profile(profile: dict) -> str:
    """The profile as a Markdown table, the step's parts in the order they run."""
    order = ("kinematics", "distances", "rest_of_assembly", "solve", "check", "base_class")
    lines = ["| part | median µs |", "|---|---|"]
    lines += [f"| {part} | {profile[part]['median_us']:.1f} |" for part in order]
    lines.append(f"| **step** (whole) | **{profile['step']['median_us']:.1f}** |")
    return "\n".join(lines)
