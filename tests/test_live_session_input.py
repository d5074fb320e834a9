"""The live session under inputs a page (or a script) can send, without a browser: the
simulation thread runs, the inputs arrive as the page's handlers pass them.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest

from vfix.cli import main
from vfix.errors import FixtureOnArmError, InvalidInputError
from vfix.viewer import LiveSession

SCENARIO = Path(__file__).parents[1] / "scenarios" / "fixture_in_path.toml"


def run_sim_for(session: LiveSession, seconds: float, wall_limit_s: float = 120.0) -> None:
    """Wait until the simulation has advanced ``seconds`` of simulated time."""
    end, deadline = session.frame.t_s + seconds, time.monotonic() + wall_limit_s
    while session.frame.t_s < end and time.monotonic() < deadline:
        time.sleep(0.05)
    assert session.frame.t_s >= end, "the simulation did not advance"


@pytest.fixture(scope="module")
def session():
    s = LiveSession(SCENARIO, "qp")
    s.start()
    yield s
    s.stop()


def test_a_handle_beyond_the_workspace_is_refused_not_overflowed(session) -> None:
    # 1e155 m overflowed the hand's speed to 0 (the hand stopped following, silently),
    # 1e307 m to NaN (every cycle a rejected input).
    for far in ([1e155, 0.0, 0.0], [0.0, -1e307, 0.0], [101.0, 0.0, 0.0]):
        with pytest.raises(InvalidInputError, match="within 100 m"):
            session.set_goal(far)
    goal = session.frame.tip_m + [0.0, 0.0, 0.01]
    session.set_goal(goal)  # a reachable goal is still taken
    run_sim_for(session, 0.5)
    assert np.linalg.norm(session.frame.tip_m - goal) < 0.005


def test_a_fixture_closed_around_the_arm_is_refused_and_the_marks_are_kept(session) -> None:
    tip = session.frame.tip_m
    for corner in tip + 0.02 * np.array([[1, 1, 1], [-1, 1, 0], [0, -1, 1], [1, -1, -1],
                                          [-1, -1, -1]]):  # fmt: skip
        session.call(lambda c=corner: session._marks.append(np.array(c)))
    before = session.runner.fixture_set.names
    with pytest.raises(FixtureOnArmError, match="mm inside"):
        session.close_fixture()
    assert session.call(lambda: len(session._marks)) == 5
    assert session.runner.fixture_set.names == before
    with pytest.raises(FixtureOnArmError):
        session.replace_fixture(before[0])
    assert session.runner.fixture_set.names == before
    session.clear_marks()


def test_the_page_shows_the_current_fallback_and_counts_them_since_the_reset(session) -> None:
    # It showed the most frequent message since the session began, after the fallback
    # had ended and after a reset.
    session.reset()
    run_sim_for(session, 0.1)
    assert session.frame.message == "" and session.frame.fallback_cycles == 0
    controller = session.controller
    step = controller.step
    bad = {"left": 50}

    def nan_input(q, v, dt, roll=0.0):  # fifty cycles of a broken operator input
        if bad["left"] > 0:
            bad["left"] -= 1
            return step(q, np.full(3, np.nan), dt, roll)
        return step(q, v, dt, roll)

    session.call(lambda: setattr(controller, "step", nan_input))
    run_sim_for(session, 0.3)
    assert session.frame.fallback_cycles == 50
    assert session.frame.message == ""  # the fallback is over: not shown any more
    session.call(lambda: setattr(controller, "step", step))
    session.reset()
    run_sim_for(session, 0.1)
    assert session.frame.fallback_cycles == 0 and session.frame.message == ""


def test_a_negative_seed_and_a_port_out_of_range_are_refused(capsys) -> None:
    with pytest.raises(InvalidInputError, match="seed"):
        LiveSession(SCENARIO, "qp", seed=-3)
    for port in ("-1", "99999"):  # the server thread died and the command waited forever
        with pytest.raises(SystemExit) as info:
            main(["view", str(SCENARIO), "--port", port])
        assert info.value.code == 2
    assert "65535" in capsys.readouterr().err


def test_a_controller_switch_goes_on_from_the_last_command() -> None:
    """placo -> qp: reset from the measured joint rate (the servo lags the command by
    0.07 rad/s), the first command of qp jumped 0.17 rad/s, 11x the rate limit, from
    placo's last one."""
    s = LiveSession(SCENARIO, "placo")
    s.start()
    try:
        s.set_goal(s.frame.tip_m + [0.05, -0.05, -0.03])
        run_sim_for(s, 0.25)
        s.set_paused(True)
        old = s.controller
        s.set_controller("qp")
        np.testing.assert_array_equal(
            s.controller.qdot_prev, np.clip(old.qdot_prev, -old.robot.v_max, old.robot.v_max)
        )
        assert np.any(old.qdot_prev)  # moving when switched
    finally:
        s.stop()


def test_a_reset_repeats_the_run_with_the_same_pose_tracker_noise(tmp_path) -> None:
    # The tracker's noise stream went on after a reset: the organ's seen pose, so the
    # fixture distance and the joints, differed from the first cycle on (0.8 mm, 2.8 mrad).
    src = (Path(__file__).parents[1] / "scenarios" / "breathing_liver.toml").read_text()
    noisy = src.replace(
        "pivot_m = [0.46, 0.065, 0.06]", "pivot_m = [0.46, 0.065, 0.06]\nnoise_m = 3e-4"
    )
    path = tmp_path / "noisy_liver.toml"
    path.write_text(noisy.replace("margin_m = 0.002", "margin_m = 0.004"))
    assert "noise_m = 3e-4" in path.read_text()

    def drive(s: LiveSession, n: int = 300) -> np.ndarray:
        r, rows = s.runner, []
        s.set_goal(r.scene.tip_position() + np.array([0.01, 0.03, -0.05]))
        for _ in range(n):  # the simulation thread's cycle, without the wall clock
            r.cycle(0, s._t, s.hand, s.controller, s._log)
            s._t += s.scenario.dt_s
            rows.append(np.concatenate([s._log["q"][0], s._log["fixture_distance"]]))
        return np.array(rows)

    session = LiveSession(path, "qp")
    first = drive(session)
    session.reset()
    assert np.array_equal(drive(session), first)
