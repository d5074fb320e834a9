r"""Live teleoperation: the episode's cycle at 1 kHz in a background thread, paced to
the wall clock, with the tip goal from a handle instead of the scripted surgeon.

The simulation is :class:`~vfix.sim.episode.EpisodeRunner`, the batch episode's own
state, and each cycle is its :meth:`~vfix.sim.episode.EpisodeRunner.cycle` (kinematics,
MuJoCo judges, the hand's command, ``Controller.step``, servo step). Only the simulation
thread touches the scene, the controller and the fixture set: every action (mark a point,
close a fixture, switch controller, reset, ...) is queued and run by it between two
cycles, and its result or typed error is handed back to the caller. An action that fails
leaves the simulation running; an exception from the cycle itself (which the controller
contract rules out) is caught, logged, shown in :attr:`LiveFrame.error` and pauses the
simulation instead of ending its thread.

Pacing: cycle :math:`k` is due at wall time :math:`t_0 + k\,dt`; the thread sleeps until
then. When the host falls behind by more than :data:`MAX_LAG_S`, it restarts the clock
from now (the lost time is not simulated later) and :attr:`LiveFrame.realtime_factor`
(simulated seconds per wall second over the last :data:`RATE_WINDOW_S`) drops below 1,
which the page shows instead of drifting silently.
"""

from __future__ import annotations

import queue
import threading
import time
from collections.abc import Callable
from concurrent.futures import Future
from pathlib import Path
from typing import Any

import numpy as np

from vfix._log import logger
from vfix._numbers import finite_vector
from vfix.control.registry import CONTROLLER_NAMES
from vfix.distance import DistanceEngine
from vfix.errors import (
    DuplicateFixtureError,
    InvalidInputError,
    UnknownBackendError,
    UnknownFixtureError,
)
from vfix.fixtures import Fixture
from vfix.robot import RobotModel
from vfix.scenarios.bounds import MAX_POSITION_M
from vfix.sim.episode import EpisodeRunner, episode_seed_of
from vfix.sim.results import STATUS_NAMES
from vfix.viewer.handle_hand import HandleHand
from vfix.viewer.live_frame import LiveFrame
from vfix.viewer.live_marks import fixture_from_marks

#: Behind the wall clock by more than this [s], the pacing clock restarts from now.
MAX_LAG_S = 0.05
#: Window of the real-time factor [s].
RATE_WINDOW_S = 1.0
#: Frames published per second for the page.
FRAME_RATE_HZ = 30.0
#: How long a caller waits for the simulation thread to run its action [s].
ACTION_TIMEOUT_S = 10.0


class LiveSession:
    """A scenario simulated live with a handle for the tip goal.

    Args:
        scenario: A :class:`~vfix.scenarios.Scenario` or the path of a scenario file.
        controller_name: A name of :data:`vfix.control.CONTROLLER_NAMES`.
        seed: Seed of marking; None: the scenario's.
        merge_radius_m: Merge radius of live-marked points [m].
        inflation: Inflation of live-marked fixtures (>= 1).

    Raises:
        ScenarioError, UnknownBackendError, MarkingError, InvalidStartError: As
            :func:`~vfix.sim.run_episode` (the scenario's marking phase runs here).
    """

    def __init__(
        self,
        scenario: Any,
        controller_name: str = "qp",
        *,
        seed: int | None = None,
        merge_radius_m: float = 0.008,
        inflation: float = 1.15,
    ) -> None:
        if isinstance(scenario, str | Path):
            from vfix.scenarios import load_scenario

            scenario = load_scenario(scenario)
        self.scenario = scenario
        self.runner = EpisodeRunner(scenario, controller_name, episode_seed_of(scenario, seed))
        self.runner.prepare()
        self.merge_radius_m, self.inflation = float(merge_radius_m), float(inflation)
        self._fk = RobotModel(scenario.robot)  # marking's forward kinematics (its own data)
        self._engine = DistanceEngine(self.runner.fixture_set, "coal")
        self._marks: list[np.ndarray] = []
        self._changed: set[str] = set()  # scene fixtures replaced live: MuJoCo's geom is stale
        self._actions: queue.Queue = queue.Queue()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.paused = False
        self._error = ""
        self._reset()
        self.frame = self._make_frame(1.0)

    # --- the simulation thread ------------------------------------------------------
    def _reset(self) -> None:
        r, s = self.runner, self.scenario
        r.scene.set_q(s.home_q)
        self.controller = r.start_task()
        # Fixtures present (a group: by its group name) stay; the schedule adds the others.
        fs = r.fixture_set
        r.pending = [f for f in r.pending if f.name not in fs and f.name not in fs.group_names]
        p = s.operator.params
        self.hand = HandleHand(r.scene.tip_position(), p.tracking_gain_per_s, p.max_speed_m_s)
        self._log = r.new_log(1)
        self._t, self._cycles = 0.0, getattr(self, "_cycles", 0)
        r.messages.clear()  # the page counts fallbacks since the reset
        self._seen_messages: dict[str, int] = {}

    def _run(self) -> None:
        dt = self.scenario.dt_s
        start, k = time.perf_counter(), 0
        rate_t, rate_sim = start, 0.0
        next_frame, rate = start, 1.0
        while not self._stop.is_set():
            if self._drain_actions():  # the page sees an action's effect at once
                self._publish(rate)
            now = time.perf_counter()
            if self.paused:
                self._publish(rate)
                self._stop.wait(0.02)
                start, k, rate_t, rate_sim = time.perf_counter(), 0, time.perf_counter(), 0.0
                continue
            try:
                self.runner.cycle(0, self._t, self.hand, self.controller, self._log)
            except Exception as e:  # the contract says never; keep the thread alive anyway
                logger.exception("simulation cycle failed; paused")
                self._error, self.paused = f"{type(e).__name__}: {e}", True
                continue
            self._t += dt
            self._cycles += 1
            k += 1
            rate_sim += dt
            if now - rate_t >= RATE_WINDOW_S:
                rate, rate_t, rate_sim = rate_sim / (now - rate_t), now, 0.0
            if now >= next_frame:
                self._publish(rate)
                next_frame = now + 1.0 / FRAME_RATE_HZ
            wait = start + k * dt - time.perf_counter()
            if wait > 0.0:
                time.sleep(wait)
            elif wait < -MAX_LAG_S:  # cannot keep up: restart the clock, the page says so
                start, k = time.perf_counter(), 0

    def _drain_actions(self) -> bool:
        """Run the queued actions; whether there were any."""
        ran = False
        while True:
            try:
                fn, future = self._actions.get_nowait()
            except queue.Empty:
                return ran
            self._run_action(fn, future)
            ran = True

    @staticmethod
    def _run_action(fn: Callable[[], Any], future: Future) -> None:
        try:
            future.set_result(fn())
        except Exception as e:  # handed back to the caller; the simulation goes on
            future.set_exception(e)

    def _publish(self, rate: float) -> None:
        self.frame = self._make_frame(rate)

    def _make_frame(self, rate: float) -> LiveFrame:
        r, log, d = self.runner, self._log, self.runner.scene.data
        version, fixtures = r.fixture_set.snapshot()
        names = tuple(f.name for f in fixtures)
        active: tuple[str, ...] = ()
        if fixtures:
            self._fk.update(d.qpos)
            pairs = self._engine.query(self._fk.capsule_segments(), self._fk.capsule_radii)
            near = pairs.distance.min(axis=0) < self.scenario.threshold_m
            active = tuple(n for n, a in zip(pairs.fixture_names, near, strict=True) if a)
        judged = tuple(n for n in names if n in r.scene.fixture_geom_ids and n not in self._changed)
        # The message most cycles carried since the last frame: the most frequent one since
        # the reset stayed on the page long after its fallback had ended.
        seen, counts = self._seen_messages, r.messages
        recent = {m: n - seen.get(m, 0) for m, n in counts.items() if n > seen.get(m, 0)}
        self._seen_messages = dict(counts)
        return LiveFrame(
            t_s=self._t, cycles=self._cycles,
            geom_xpos=d.geom_xpos.copy(), geom_xmat=d.geom_xmat.copy(),
            tip_m=d.xpos[r.scene.tip_body_id].copy(), goal_m=self.hand.goal_m.copy(),
            force_n=log["force"][0].copy(), min_distance_m=float(log["controller_distance"][0]),
            fixture_distance_m=float(log["fixture_distance"][0]),
            clearance_m=float(log["clearance"][0]), rcm_error_m=float(log["rcm_error"][0]),
            status=STATUS_NAMES[log["status"][0]],
            message=max(recent, key=recent.get, default=""),
            fallback_cycles=sum(counts.values()),
            controller=r.controller_name, paused=self.paused, realtime_factor=rate,
            fixture_collisions=r.fixture_judge.collisions,
            organ_collisions=r.organ_judge.collisions,
            fixtures=names, active=active, judged=judged, fixture_version=version,
            marks=len(self._marks), error=self._error,
        )  # fmt: skip

    # --- lifecycle ------------------------------------------------------------------
    def start(self) -> None:
        """Start the simulation thread (once)."""
        if self._thread is None:
            self._thread = threading.Thread(target=self._run, name="vfix-live-sim", daemon=True)
            self._thread.start()

    def stop(self, timeout_s: float = 5.0) -> None:
        """Stop the simulation thread and wait for it to end."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout_s)
        self._drain_actions()  # callers still waiting get their answer

    @property
    def running(self) -> bool:
        """Whether the simulation thread is alive."""
        return self._thread is not None and self._thread.is_alive()

    def call(self, fn: Callable[[], Any]) -> Any:
        """Run ``fn`` on the simulation thread between two cycles; its result or its
        exception comes back here (before :meth:`start`, it runs on this thread).
        """
        future: Future = Future()
        if not self.running:
            self._run_action(fn, future)
        else:
            self._actions.put((fn, future))
        return future.result(ACTION_TIMEOUT_S)

    # --- actions --------------------------------------------------------------------
    def set_goal(self, goal_m: Any) -> None:
        """Move the handle (the tip goal) to ``goal_m`` [m] (3,), base frame.

        Raises:
            InvalidInputError: Not 3 finite numbers.
        """
        # One assignment: the cycle reads either the old goal or the new one.
        goal = finite_vector(goal_m, "the handle position")
        if np.abs(goal).max() > MAX_POSITION_M:  # 1e155 m overflowed the hand's speed
            raise InvalidInputError(
                f"the handle position must lie within {MAX_POSITION_M:g} m of the base "
                f"frame's origin, got {goal.tolist()} m"
            )
        self.hand.goal_m = goal

    def set_paused(self, paused: bool) -> None:
        """Pause or resume the simulation."""
        self.call(lambda: setattr(self, "paused", bool(paused)))

    def reset(self) -> None:
        """The arm back to ``home_q``, judges, controller and organ pose noise reset (the
        run repeats), handle on the tip (fixtures stay); clears a cycle error and resumes.
        """

        def act() -> None:
            self._reset()
            self._error, self.paused = "", False

        self.call(act)

    def set_controller(self, name: str) -> None:
        """Switch to the controller ``name``, reset to the joints and the last command.

        Raises:
            UnknownBackendError: Unknown controller name.
        """
        if name not in CONTROLLER_NAMES:
            raise UnknownBackendError(
                f"unknown controller {name!r}; choose one of {list(CONTROLLER_NAMES)}"
            )

        def act() -> None:
            r, old = self.runner, self.runner.controller_name
            r.controller_name = name
            try:
                c = r.make_controller()
                # Not the measured rate: it lags the command, the first one jumped 11x the limit.
                c.reset(r.scene.data.qpos.copy(), self.controller.qdot_prev.copy())
            except Exception:
                r.controller_name = old
                r.controller = self.controller
                raise
            self.controller = c

        self.call(act)

    def mark_point(self) -> np.ndarray:
        """Record the tip's current position (forward kinematics of the measured joints)
        as a marked point of the next fixture.

        Returns:
            The point [m] (3,).
        """

        def act() -> np.ndarray:
            self._fk.update(self.runner.scene.data.qpos)
            p = self._fk.tip_position()
            self._marks.append(p)
            return p

        return self.call(act)

    def clear_marks(self) -> None:
        """Forget the points marked so far."""
        self.call(self._marks.clear)

    def _fixture_from_marks(self, name: str) -> Fixture:
        return fixture_from_marks(
            self._marks, name, merge_radius_m=self.merge_radius_m, inflation=self.inflation,
            fk=self._fk, q=self.runner.scene.data.qpos,
        )  # fmt: skip

    def close_fixture(self, name: str | None = None) -> Fixture:
        """Merge the marked points into key points, hull and inflate them, and add the
        fixture to the running set (the controller follows it from its next cycle).

        Args:
            name: The new fixture's name; None: ``marked_<n>``.

        Raises:
            DegenerateHullError: Fewer than 4 key points, or coplanar ones (the marks are
                kept: mark more and close again).
            FixtureOnArmError: The arm is inside it (the marks are kept).
            DuplicateFixtureError: ``name`` is taken, by a fixture of the set or by one the
                scenario schedules for later (the marks are kept).
        """

        def act() -> Fixture:
            fs, scheduled = self.runner.fixture_set, self.runner.pending_names()
            taken = {*fs.names, *fs.group_names, *scheduled}
            n = name or next(f"marked_{i}" for i in range(1, 10**6) if f"marked_{i}" not in taken)
            if n in scheduled:  # else the schedule's add would raise inside the cycle
                f = scheduled[n]
                raise DuplicateFixtureError(
                    f"fixture name {n!r} is taken by the scenario's fixture {f.name!r}, added "
                    f"at t = {f.t_s:g} s; pick another name"
                )
            fixture = self._fixture_from_marks(n)
            fs.add(fixture)
            self._marks.clear()
            return fixture

        return self.call(act)

    def replace_fixture(self, name: str) -> Fixture:
        """Replace the fixture ``name`` by one built from the marked points.

        Raises:
            UnknownFixtureError: No such fixture.
            DegenerateHullError, FixtureOnArmError: The marks do not span a hull, or the
                arm is inside it (nothing changes).
        """

        def act() -> Fixture:
            fs = self.runner.fixture_set
            if name not in fs:
                raise UnknownFixtureError(f"no fixture named {name!r}; valid: {list(fs.names)}")
            fixture = self._fixture_from_marks(name)
            fs.replace(fixture)
            self._marks.clear()
            self._unjudge(name)
            return fixture

        return self.call(act)

    def remove_fixture(self, name: str) -> Fixture:
        """Remove the fixture ``name`` from the running set.

        Raises:
            UnknownFixtureError: No such fixture.
        """

        def act() -> Fixture:
            removed = self.runner.fixture_set.remove(name)
            self._unjudge(name)
            self._changed.discard(name)
            return removed

        return self.call(act)

    def _unjudge(self, name: str) -> None:
        """Stop MuJoCo judging the scene fixture ``name`` (its geom is no longer it)."""
        r = self.runner
        if name in r.scene.fixture_geom_ids:
            r.scene.show_fixture(name, False)
            r.fixture_judge.set_active(r.fixture_judge.target_names.index(name), False)
            self._changed.add(name)


__all__ = ["HandleHand", "LiveFrame", "LiveSession"]
