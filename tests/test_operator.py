"""The simulated surgeon's hand: goals, haptic force, scaling, tremor, determinism."""

from __future__ import annotations

import numpy as np
import pytest

from vfix.errors import InvalidInputError
from vfix.sim import Goal, Operator, OperatorParams

DT = 1e-3
START = np.array([0.45, 0.0, 0.12])


def _run(op: Operator, seconds: float, force=None, tip=None):
    """Close the loop with an ideal slave (tip follows v_des); returns tips and v_des."""
    p = START.copy() if tip is None else tip
    tips, commands = [], []
    for k in range(round(seconds / DT)):
        t = k * DT
        v = op.command(t, p)
        op.step(t, np.zeros(3) if force is None else force(t, p), DT)
        p = p + v * DT
        tips.append(p.copy())
        commands.append(v)
    return np.array(tips), np.array(commands)


def test_hand_brings_the_tip_to_its_goals_in_order():
    goals = [Goal(START + [0.0, 0.05, 0.0], 1.0), Goal(START + [0.02, 0.05, -0.04], 2.0)]
    op = Operator(OperatorParams(), goals, START, seed=0)
    tips, _ = _run(op, 4.0)
    assert np.linalg.norm(tips[1500] - goals[0].position_m) < 0.01  # near goal 1 before 2
    np.testing.assert_allclose(tips[-1], goals[1].position_m, atol=1e-4)


def test_set_point_is_minimum_jerk_and_arrives_on_time():
    goal = Goal(START + [0.0, 0.0, -0.06], 1.5)
    op = Operator(OperatorParams(motion_scale=2.0), [goal], START, seed=0)
    # Hand coordinates: the tip moves 2x the hand, so the hand's set point moves 3 cm.
    np.testing.assert_allclose(op.set_point(0.0), 0.0)
    np.testing.assert_allclose(op.set_point(0.75), [0, 0, -0.015], atol=1e-12)  # half way
    np.testing.assert_allclose(op.set_point(1.5), [0, 0, -0.03], atol=1e-12)
    np.testing.assert_allclose(op.set_point(9.0), [0, 0, -0.03], atol=1e-12)


def test_haptic_force_pushes_the_hand_back_by_force_over_stiffness():
    params = OperatorParams(stiffness_n_per_m=50.0)
    op = Operator(params, [Goal(START, 0.0)], START, seed=0)
    force = np.array([0.0, 1.0, 0.0])  # a steady 1 N repulsion
    tips, _ = _run(op, 5.0, force=lambda t, p: force)
    np.testing.assert_allclose(tips[-1] - START, force / 50.0, atol=1e-4)


def test_repulsion_that_fades_with_distance_makes_the_hand_bounce():
    # A wall at y = 0.03 with a 1/d^2-like repulsion inside 2 cm; the goal is beyond it.
    wall, d_th = 0.03, 0.02

    def repulsion(t, p):
        d = max(wall - p[1], 1e-3)
        return np.array([0.0, -0.02 * (1 / d - 1 / d_th) / d**2 if d < d_th else 0.0, 0.0])

    params = OperatorParams(damping_ns_per_m=1.0)  # a light, lively hand
    op = Operator(params, [Goal(START + [0, 0.06, 0], 0.5)], START, seed=0)
    tips, _ = _run(op, 4.0, force=repulsion)
    y = tips[:, 1]
    assert y.max() < wall  # repelled before the wall
    reversals = np.count_nonzero(np.diff(np.sign(np.diff(y[y > wall - d_th]))) != 0)
    assert reversals >= 4  # the inertia makes it oscillate (the paper's shaky motion)


def test_speed_is_clamped_and_velocity_mode_scales_the_hand_velocity():
    op = Operator(OperatorParams(max_speed_m_s=0.05), [Goal(START + [0.1, 0, 0], 0.1)], START,
                  seed=0)  # fmt: skip
    _, v = _run(op, 1.0)
    assert np.linalg.norm(v, axis=1).max() <= 0.05 + 1e-12
    op = Operator(OperatorParams(mode="velocity", motion_scale=0.5), [Goal(START, 0.0)], START,
                  seed=0)  # fmt: skip
    op.v[:] = [0.1, 0.0, 0.0]
    np.testing.assert_allclose(op.command(0.0, START), [0.05, 0.0, 0.0])


def test_tremor_has_its_frequency_and_amplitude():
    params = OperatorParams(tremor_amplitude_m=2e-4, tremor_frequency_hz=9.0)
    op = Operator(params, [Goal(START, 0.0)], START, seed=4)
    t = np.arange(4000) * DT
    offsets = np.array([op.tip_reference(tk) - START for tk in t])
    assert np.linalg.norm(offsets, axis=1).max() == pytest.approx(2e-4, rel=1e-3)
    spectrum = np.abs(np.fft.rfft(offsets[:, np.argmax(np.abs(offsets).max(0))]))
    assert np.fft.rfftfreq(t.size, DT)[np.argmax(spectrum)] == pytest.approx(9.0, abs=0.25)


def test_deterministic_for_a_seed_and_different_across_seeds():
    params = OperatorParams(noise_force_n=0.2, tremor_amplitude_m=1e-4)
    goals = [Goal(START + [0.0, 0.03, -0.02], 1.0)]
    a = _run(Operator(params, goals, START, seed=7), 1.5)[0]
    b = _run(Operator(params, goals, START, seed=7), 1.5)[0]
    c = _run(Operator(params, goals, START, seed=8), 1.5)[0]
    np.testing.assert_array_equal(a, b)
    assert np.abs(a - c).max() > 1e-5


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"mass_kg": 0.0}, "mass_kg"),
        ({"damping_ns_per_m": -1.0}, "damping_ns_per_m"),
        ({"max_speed_m_s": float("nan")}, "max_speed_m_s"),
        ({"mode": "telepathy"}, "mode"),
    ],
)
def test_bad_params_are_rejected(kwargs, match):
    with pytest.raises(InvalidInputError, match=match):
        OperatorParams(**kwargs)


def test_bad_goals_are_rejected():
    with pytest.raises(InvalidInputError, match="position_m"):
        Goal([0.0, 1.0], 1.0)
    with pytest.raises(InvalidInputError, match="t_s"):
        Goal(START, -1.0)
    with pytest.raises(InvalidInputError, match="non-decreasing"):
        Operator(OperatorParams(), [Goal(START, 2.0), Goal(START, 1.0)], START, seed=0)
    with pytest.raises(InvalidInputError, match="at least one goal"):
        Operator(OperatorParams(), [], START, seed=0)
