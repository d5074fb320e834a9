"""One episode: marking in the loop, then the task at 1 kHz, judged by MuJoCo.

Fixtures are built first (marked, sampled or given; see :mod:`vfix.sim.marking_phase`),
all pre-allocated in the scene; ``[[fixtures_added]]`` ones too, since simulated marking
is kinematic, so adding one mid-run costs the loop only the set change. The marking phase
drives the arm through the marks; then each task cycle runs ``mj_step1`` (kinematics) ->
judge -> read q and tip -> hand command -> ``Controller.step`` -> ``mj_step2`` -> hand
dynamics under the haptic force.
"""

from __future__ import annotations

import dataclasses
import gc
import re
import time
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from vfix._log import logger
from vfix.control.controller import Controller, ControlStatus
from vfix.control.registry import CONTROLLER_NAMES, make_controller
from vfix.errors import InvalidInputError, UnknownBackendError
from vfix.fixtures import FixtureSet
from vfix.fixtures.fixture_group import FixtureGroup
from vfix.robot import RobotModel
from vfix.sim.episode_scene import (
    attached_fixtures,
    build_scene,
    controller_options,
    fixture_pieces,
)
from vfix.sim.judge import CapsuleOdometer, PairJudge
from vfix.sim.marking_phase import run_marking_phase
from vfix.sim.operator import Hand, Operator
from vfix.sim.results import EpisodeLog, EpisodeResult, MarkingSummary
from vfix.sim.start_check import check_home_q, check_start, refuse_fixtures_around_the_trocar

if TYPE_CHECKING:
    from vfix.scenarios.schema import FixtureDef, Scenario

_STATUS_CODE = {s: i for i, s in enumerate(ControlStatus)}
_NUMBER = re.compile(r"[-+]?\d+(\.\d*)?(e[-+]?\d+)?")


def message_pattern(message: str) -> str:
    """``message`` with its numbers blanked (``#``): a fallback's message carries the
    distance or factor of its cycle, so messages equal but for those count together.
    """
    return _NUMBER.sub("#", message)


class EpisodeRunner:
    """The state of one episode while it runs (scene, judges, live fixture set).

    :meth:`prepare` builds the fixtures (marking in the loop) and checks the start;
    :meth:`start_task` then :meth:`cycle` per control cycle run the task.
    """

    def __init__(self, scenario: Scenario, controller_name: str, seed: int) -> None:
        if controller_name not in CONTROLLER_NAMES:  # fail before marking, not after it
            raise UnknownBackendError(
                f"unknown controller {controller_name!r}; choose one of {list(CONTROLLER_NAMES)}"
            )
        self.scenario, self.seed = scenario, seed
        self.robot = RobotModel(scenario.robot)
        check_home_q(scenario, self.robot)  # a scenario built in code: before MuJoCo sees it
        self.scene, built = build_scene(scenario, self.robot, seed)
        self.fixtures = {name: b.fixture for name, b in built.items()}
        refuse_fixtures_around_the_trocar(scenario, self.fixtures)
        self.marks = {name: b.mark_qs for name, b in built.items()}
        self.skipped = {name: b.skipped for name, b in built.items() if b.skipped}
        sim = scenario.sim
        self.scene.set_q(scenario.home_q)
        self.odometer = CapsuleOdometer(self.scene)
        # Distances are exact below max(judge band, d_th), so the logged curves are exact
        # wherever the controller acts (and oscillations are counted there).
        band = dict(
            band_m=max(sim.judge_band_m, scenario.threshold_m), full_every=sim.judge_full_every
        )
        organs = {o.name: o for o in scenario.organs}
        self._organ_motions = {o.name: o.motion for o in scenario.organs}
        self.attached = attached_fixtures(scenario)
        self.organ_judge = PairJudge(
            self.scene, self.odometer, self.scene.protected_geom_ids, self.scene.protected_names,
            moving=[organs[n].motion is not None for n in self.scene.protected_names], **band,
        )  # fmt: skip
        owner = {p.name: n for n, f in self.fixtures.items() for p in fixture_pieces(f)}
        self._piece_index = {p: i for i, p in enumerate(owner)}  # the fixture judge's targets
        names = tuple(owner)
        ids = np.array([self.scene.fixture_geom_ids[n] for n in names], dtype=int)
        self.fixture_judge = PairJudge(
            self.scene, self.odometer, ids, names,
            moving=[owner[n] in self.attached for n in names], **band,
        )  # fmt: skip
        self._tracking = np.random.default_rng([seed, 0x7E57])  # the pose tracker's noise
        self._tracking_at_start: dict | None = None  # its state when the first task began
        self.fixture_judge.active[:] = False
        self.fixture_set = FixtureSet()
        self.controller_name = controller_name
        self.controller: Controller | None = None
        self._prepared: Controller | None = None  # built by prepare, for the first task
        self.messages: dict[str, int] = {}
        self._message_keys: dict[str, str] = {}  # message_pattern -> its key in messages

    def prepare(self) -> tuple[MarkingSummary, float]:
        """The marking phase in the loop, the fixtures present from the start, the
        controller (:meth:`make_controller`), and the start check (:meth:`check_start`).

        Returns:
            The marking summary (without skipped marks) and its wall time [s].
        """
        s, start = self.scenario, time.perf_counter()
        marking = run_marking_phase(
            s, self.robot, self.scene, self.odometer, self.organ_judge, self.marks,
            self.add_fixture,
        )  # fmt: skip
        for f in s.initial_fixtures:  # not marked in the loop: present from the start
            if f.name not in self.fixture_set and f.name not in self.fixture_set.group_names:
                self.add_fixture(f.name)
        marking_wall = time.perf_counter() - start
        # Built here, once: the start check reads its params (its safety distance), and
        # the first task takes it (:meth:`start_task`).
        self._prepared = self.make_controller()
        self.check_start()
        return marking, marking_wall

    def make_controller(self) -> Controller:
        """Build the controller on the live fixture set (after marking: the distance
        engine is built from the fixtures present).
        """
        s = self.scenario
        options = controller_options(s, self.controller_name)
        c = make_controller(
            self.controller_name, self.robot, self.fixture_set, s.trocar_in_base, **options
        )
        self.controller = c
        return c

    def track_organs(self, t: float) -> None:
        r"""Move the organs to time ``t`` [s] in the scene, and give the controller's
        fixtures the pose a tracking system would report: the organ's motion at
        :math:`t - \tau` (``latency_s``) with Gaussian position noise (``noise_m``). The
        margin this asks of a fixture: the organ's largest speed times :math:`\tau` plus
        three noise deviations (``scenarios/README.md``).
        """
        now = self.scene.move_organs(t)
        seen_by_name = {}
        for name, organ in self.attached.items():
            if name not in self.fixture_set and name not in self.fixture_set.group_names:
                continue
            motion = self._organ_motions[organ]
            seen = (
                now[organ]
                if motion.latency_s == 0.0
                else motion.motion_at(max(t - motion.latency_s, 0.0))
            )
            if motion.noise_m > 0.0:
                noise = self._tracking.normal(scale=motion.noise_m, size=3)
                seen = dataclasses.replace(seen, translation_m=seen.translation_m + noise)
            seen_by_name[name] = seen
        self.fixture_set.set_motions(seen_by_name)

    def add_fixture(self, name: str) -> None:
        """Add the scene's fixture ``name`` to the live set, show it, let MuJoCo judge it."""
        fixture = self.fixtures[name]
        if isinstance(fixture, FixtureGroup):
            self.fixture_set.add_group(fixture)
        else:
            self.fixture_set.add(fixture)
        for piece in fixture_pieces(fixture):
            self.scene.show_fixture(piece.name)
            self.fixture_judge.set_active(self._piece_index[piece.name])

    def pending_names(self) -> dict[str, FixtureDef]:
        """The names the schedule's pending adds will take (a fixture's, or a group's and
        its pieces') -> that scheduled fixture (after :meth:`start_task`).
        """
        pieces = {f.name: fixture_pieces(self.fixtures[f.name]) for f in self.pending}
        return {n: f for f in self.pending for n in (f.name, *(p.name for p in pieces[f.name]))}

    def check_start(self) -> None:
        """Raise InvalidStartError unless the task can start here, in the state its first
        cycle measures (:func:`vfix.sim.start_check.check_start`).
        """
        check_start(self)

    def new_log(self, n: int) -> dict[str, np.ndarray]:
        """Zeroed per-cycle arrays of ``n`` rows, the fields of :class:`EpisodeLog` but ``t``
        (:meth:`cycle` writes one row of them).
        """
        nq = self.scene.nq
        log = {k: np.zeros((n, 3)) for k in ("tip", "tip_reference", "v_des", "force")}
        for k in ("fixture_distance", "controller_distance", "clearance", "rcm_error"):
            log[k] = np.zeros(n)
        log.update(q=np.zeros((n, nq)), qdot=np.zeros((n, nq)))
        log.update(status=np.zeros(n, np.int8))
        log.update(step_time_us=np.zeros(n), step_cpu_us=np.zeros(n), cycle_time_us=np.zeros(n))
        return log

    def start_task(self) -> Controller:
        """Build the controller and reset the judges and the controller to the current
        state: the task's cycles can start.
        """
        controller = self.make_controller() if self._prepared is None else self._prepared
        scene = self.scene
        self._prepared = None  # a later task (a live reset) builds its own
        scene.begin_cycle()
        for reset in (self.odometer.reset, self.organ_judge.reset, self.fixture_judge.reset):
            reset()
        controller.reset(scene.data.qpos.copy(), scene.data.qvel.copy())
        # Each task from the same noise: a live session's reset repeats the run it reset.
        if self._tracking_at_start is None:
            self._tracking_at_start = self._tracking.bit_generator.state
        else:
            self._tracking.bit_generator.state = self._tracking_at_start
        self.pending = list(self.scenario.scheduled_fixtures)
        self.events: list[tuple[float, str]] = []
        return controller

    def run_task(self, progress: bool) -> tuple[EpisodeLog, tuple[tuple[float, str], ...], float]:
        """The task loop; returns the log, the fixture events and the loop's wall time [s]
        (the controller's messages are counted in ``self.messages``).
        """
        s, scene = self.scenario, self.scene
        n = round(s.duration_s / s.dt_s)
        log = self.new_log(n)
        controller = self.start_task()
        hand = Operator(s.operator.params, s.operator.goals, scene.tip_position(), seed=self.seed)
        steps = range(n)
        if progress:
            from tqdm import tqdm

            steps = tqdm(steps, desc=f"{s.name}/{controller.name}", unit="cycle", mininterval=0.5)
        # The loop makes no cyclic garbage: a collector pause would only add jitter. No
        # gc.collect() before it either: in a campaign's long-lived worker a full
        # collection took 0.1-0.5 s per episode, longer than a 2.5 s task's loop.
        gc_was_enabled = gc.isenabled()
        gc.disable()
        try:
            start, dt = time.perf_counter_ns(), s.dt_s
            for k in steps:
                self.cycle(k, k * dt, hand, controller, log)
            wall = (time.perf_counter_ns() - start) / 1e9
        finally:
            if gc_was_enabled:
                gc.enable()
        scene.begin_cycle()  # the final state's kinematics, for rendering
        return EpisodeLog(t=np.arange(n) * s.dt_s, **log), tuple(self.events), wall

    def cycle(
        self, k: int, t: float, hand: Hand, controller: Controller, log: dict[str, np.ndarray]
    ) -> None:
        """One task cycle at task time ``t`` [s]: the scheduled fixtures due, the organs'
        motion, kinematics, judges, the hand's command, ``Controller.step``, the servo
        step and the hand's dynamics; writes row ``k`` of ``log`` (:meth:`new_log`).

        The batch episode and the live viewer both run this, so they simulate alike.
        """
        scene, dt, data = self.scene, self.scenario.dt_s, self.scene.data
        clock, cpu_clock = time.perf_counter_ns, time.thread_time_ns
        t0 = clock()
        pending = self.pending
        while pending and pending[0].t_s <= t:
            name = pending.pop(0).name
            self.add_fixture(name)
            self.events.append((t, name))
        if scene.has_moving_organs:
            self.track_organs(t)
        scene.begin_cycle()  # mj_step1: qpos, xpos and geom poses now agree
        self.odometer.update()
        clearance = self.organ_judge.measure(t)
        fixture_d = self.fixture_judge.measure(t)
        q = data.qpos.copy()
        tip = data.xpos[scene.tip_body_id].copy()
        v_des = hand.command(t, tip)
        c1, t1 = cpu_clock(), clock()
        out = controller.step(q, v_des, dt)
        t2, c2 = clock(), cpu_clock()
        scene.end_cycle(out.qdot, dt)
        hand.step(t, out.force, dt)
        log["q"][k], log["tip"][k], log["v_des"][k], log["force"][k] = q, tip, v_des, out.force
        log["qdot"][k] = out.qdot
        log["tip_reference"][k] = hand.tip_reference(t)
        log["clearance"][k], log["fixture_distance"][k] = clearance, fixture_d
        log["controller_distance"][k] = out.diagnostics.min_distance_m
        log["rcm_error"][k] = scene.rcm_error()
        log["status"][k] = _STATUS_CODE[out.status]
        if out.diagnostics.message:  # what each fallback did, e.g. "RCM dropped"
            self.count_message(out.diagnostics.message)
        log["step_time_us"][k] = (t2 - t1) / 1e3
        log["step_cpu_us"][k] = (c2 - c1) / 1e3
        log["cycle_time_us"][k] = (clock() - t0) / 1e3

    def count_message(self, text: str) -> None:
        """Count ``text`` in :attr:`messages` under the first text of its
        :func:`message_pattern` (a readable example), not one key per distance.
        """
        messages, keys, pattern = self.messages, self._message_keys, message_pattern(text)
        key = keys.get(pattern)
        if key not in messages:  # new, or the messages were cleared (a live reset)
            key = keys[pattern] = text
        messages[key] = messages.get(key, 0) + 1


def episode_seed_of(scenario: Scenario, seed: int | None) -> int:
    """``seed``, or the scenario's for None.

    Raises:
        InvalidInputError: ``seed`` is not None or an int >= 0.
    """
    if seed is None:
        return scenario.seed
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise InvalidInputError(f"seed must be None or an int >= 0, got {seed!r}")
    return int(seed)


def run_episode(
    scenario: Scenario | str | Path,
    controller_name: str,
    *,
    seed: int | None = None,
    progress: bool = False,
) -> EpisodeResult:
    """Run one scenario with one controller.

    Args:
        scenario: A :class:`~vfix.scenarios.Scenario` or the path of a scenario file.
        controller_name: A name of :data:`vfix.control.CONTROLLER_NAMES`.
        seed: Seed of marking and of the hand's noise; None: the scenario's seed.
        progress: Show a tqdm progress bar over the task cycles.

    Returns:
        The time series, the judge's reports and the final scene.

    Raises:
        ScenarioError: The scenario cannot be loaded or its fixtures cannot be built.
        UnknownBackendError: Unknown controller name.
        InvalidInputError: A controller override is not an option of that controller, or
            ``seed`` is not an int >= 0.
        SimulationError: MuJoCo cannot compile the scene.
        MarkingError: Marking left too few marks for a hull, or marks that do not cover
            their organ (before the scene is built).
        InvalidStartError: The task would start from an invalid state (after marking,
            before the first task cycle).
    """
    if not hasattr(scenario, "organs"):
        from vfix.scenarios import load_scenario

        scenario = load_scenario(scenario)  # a ScenarioError for anything but a path
    runner = EpisodeRunner(scenario, controller_name, episode_seed_of(scenario, seed))
    seed = runner.seed
    marking, marking_wall = runner.prepare()
    log, events, wall = runner.run_task(progress)
    result = EpisodeResult(
        scenario=scenario,
        controller_name=controller_name,
        seed=seed,
        log=log,
        judge=runner.organ_judge.report(),
        fixture_judge=runner.fixture_judge.report(),
        marking=dataclasses.replace(marking, skipped_marks=runner.skipped),
        fixtures=tuple(runner.fixture_set),
        fixture_events=events,
        wall_time_s=wall,
        marking_wall_time_s=marking_wall,
        scene=runner.scene,
        messages=dict(runner.messages),
        rate_limit_rad_s2=runner.controller.rate_limit_rad_s2,
    )
    logger.info(
        "%s/%s: %.1fx real time, %d judge collisions, min clearance %.4f m",
        scenario.name, controller_name, result.realtime_factor, result.judge.collisions,
        result.judge.min_distance_m,
    )  # fmt: skip
    return result
