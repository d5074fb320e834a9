r"""The controller bench's closed loop, and peers timed in interleaved rounds.

Each case runs its own loop :math:`q \leftarrow q + \dot q\,dt` (dt = 1 ms) from
``home_q`` along :func:`tip_path`, a smooth figure-eight into the fixtures; each ``step``
is timed alone with ``perf_counter_ns``, the garbage collector off.

Why rounds: on a shared host (hypervisor steal, other jobs) a slow spell lasts seconds.
Timed one after the other, the same 31-piece case gave medians of 120 and 70 µs a few
seconds apart here, so two peers timed in turn could differ by 1.5x for no reason of
their own. :func:`time_in_rounds` therefore runs the timed steps in ``rounds`` chunks,
round-robin over the cases, each resuming its own loop where it stopped: every
trajectory is exactly that of one uninterrupted pass, and a slow spell costs every case
alike.
"""

from __future__ import annotations

import gc
import time
from collections.abc import Callable, Sequence

import numpy as np
from tqdm import tqdm

from vfix.distance import DistanceEngine
from vfix.fixtures import FixtureSet
from vfix.robot import RobotModel

DT_S = 1e-3
#: Gain pulling the commanded tip velocity back onto the path [1/s] (integration drift).
_DRIFT_GAIN_PER_S = 20.0


def tip_path(t: float, p0: np.ndarray, period_s: float = 4.0) -> tuple[np.ndarray, np.ndarray]:
    """Tip goal [m] and its velocity [m/s] at time ``t`` [s]: a figure-eight dipping
    down, starting at ``p0`` toward +x (into ``organ_a``).
    """
    w = 2 * np.pi / period_s
    a = np.array([0.04, 0.035, 0.03])
    p = p0 + a * np.array([np.sin(w * t), np.sin(2 * w * t) / 2, -(1 - np.cos(w * t)) / 2])
    v = a * w * np.array([np.cos(w * t), np.cos(2 * w * t), -np.sin(w * t) / 2])
    return p, v


class Judge:
    """Independent of every controller: exhaustive distances of all capsules (the
    ``"brute"`` backend) and the RCM error from vfix's kinematics, after each step.
    """

    def __init__(self, robot: RobotModel, fixtures: FixtureSet) -> None:
        self.robot, self.engine = robot, DistanceEngine(fixtures, backend="brute")
        self.trocar = robot.description.trocar_in_base
        self.reset()

    def reset(self) -> None:
        """Forget the pass's extremes."""
        self.min_distance_m, self.max_rcm_error_m = np.inf, 0.0

    def __call__(self) -> None:
        """Judge the configuration of the robot's last ``update``."""
        res = self.engine.query(self.robot.capsule_segments(), self.robot.capsule_radii)
        r = self.robot.rcm(self.trocar)[0]
        self.min_distance_m = min(self.min_distance_m, float(res.distance.min()))
        self.max_rcm_error_m = max(self.max_rcm_error_m, float(np.hypot(r[0], r[1])))


class ClosedLoop:
    """One case: its ``step(q, v_des) -> qdot``, its ``reset()`` (the controller's
    per-episode state, and ``counts``), its judge, and where its loop stands (resumable).

    Attributes:
        min_distance_m, max_rcm_error_m: The judge's verdict on the last judged run, or
            None before one.
    """

    def __init__(
        self,
        label: str,
        robot: RobotModel,
        step: Callable[[np.ndarray, np.ndarray], np.ndarray],
        reset: Callable[[], None],
        judge: Judge,
        counts: dict[str, int] | None = None,
    ) -> None:
        self.label, self.robot, self.step, self.reset, self.judge = label, robot, step, reset, judge
        self.counts = {} if counts is None else counts  # what ``step`` counts, for the table
        self.min_distance_m: float | None = None
        self.max_rcm_error_m: float | None = None
        self.restart()

    def restart(self) -> None:
        """Back to ``home_q`` at the path's start, the controller reset."""
        self.reset()
        self.q, self.k = self.robot.home_q.copy(), 0
        self.robot.update(self.q)
        self.p0 = self.robot.tip_position()

    def run(self, n_steps: int, judged: bool = False) -> np.ndarray:
        """``n_steps`` more steps; their times [ns]. A judged pass is for judging, not
        timing: its queries between the steps evict the controller's data from the caches.
        """
        robot, times = self.robot, np.zeros(n_steps, dtype=np.int64)
        self.judge.reset()
        for i in range(n_steps):
            goal, v_goal = tip_path(self.k * DT_S, self.p0)
            robot.update(self.q)
            v_des = v_goal + _DRIFT_GAIN_PER_S * (goal - robot.tip_position())
            t0 = time.perf_counter_ns()
            qdot = self.step(self.q, v_des)
            times[i] = time.perf_counter_ns() - t0
            self.q = self.q + qdot * DT_S
            self.k += 1
            if judged:
                robot.update(self.q)
                self.judge()
        if judged:
            self.min_distance_m = self.judge.min_distance_m
            self.max_rcm_error_m = self.judge.max_rcm_error_m
        return times


def time_in_rounds(
    loops: Sequence[ClosedLoop], n_steps: int, n_warm: int, rounds: int, judged: bool = True
) -> list[np.ndarray]:
    """Warm every case up, time ``n_steps`` of each in ``rounds`` round-robin chunks
    (module docstring), then (``judged``) judge each case's whole pass again; returns each
    case's step times [ns] in path order.
    """
    chunks = [len(c) for c in np.array_split(np.arange(n_steps), rounds) if len(c)]
    times: list[list[np.ndarray]] = [[] for _ in loops]
    was_enabled, _ = gc.isenabled(), gc.collect()
    gc.disable()
    try:
        for loop in tqdm(loops, desc="warm-up", leave=False):
            loop.restart()
            loop.run(n_warm)
            loop.restart()
        with tqdm(total=n_steps * len(loops), desc="timed rounds", leave=False) as bar:
            for size in chunks:
                for loop, own in zip(loops, times, strict=True):
                    bar.set_postfix_str(loop.label)
                    own.append(loop.run(size))
                    bar.update(size)
        for loop in tqdm(loops if judged else (), desc="judged passes", leave=False):
            loop.restart()
            loop.run(n_steps, judged=True)
    finally:
        if was_enabled:
            gc.enable()
    return [np.concatenate(own) for own in times]
