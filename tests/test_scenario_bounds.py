"""Scenario values that cannot give a valid run are refused at load, naming the key.

Each case is a shipped scenario with one replacement (checked to apply): a finite but
absurd number (an organ at 1e300 m, 1e300 cycles, an unstable hand), a wrong joint count,
or a key that does not apply where it is written (it would be silently ignored). Before
these checks each loaded and then failed in the run with a raw numpy/scipy error, hung,
or ran with NaN in the log (the fuzzer's findings 3-13).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from vfix.errors import ScenarioError
from vfix.scenarios import SCENARIO_DIR, load_scenario
from vfix.scenarios.operator_spec import Goal, OperatorParams, hand_step_margin
from vfix.scenarios.writer import scenario_to_toml
from vfix.sim.operator import Operator

PM, RISES = "paper_manipulations", "organ_rises_into_instrument"
BREATH = (
    "[organs.motion]   # Lujan's profile: lingers at exhale, peaks every 2 s\n"
    'kind = "breathing"\ndirection = [0.0, 0.0, 1.0]\n'
)
PROFILE = BREATH + "amplitude_m = 0.05\nfrequency_hz = 0.5\n"  # the whole breathing table


def trajectory(z: str) -> str:
    """A trajectory table rising to ``z`` [m] at t = 1 s."""
    rows = f"[[0, 0, 0, 0, 1, 0, 0, 0], [1, 0, 0, {z}, 1, 0, 0, 0]]"
    return f'[organs.motion]\nkind = "trajectory"\nsamples = {rows}\n'


KIDNEY = 'mesh_file = "meshes/kidney.obj"'
BOX = 'shape = "box"\nhalf_extents_m = [0.035, 0.02, 0.03]'
CENTER = "center_m = [0.45, 0.0, 0.03]"
HOME_8 = "home_q_rad = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]"
FREQ = "frequency_hz = 0.5"
C = pytest.param

#: (shipped scenario, text replaced, replacement, what the message must name)
CASES = [
    # 3: a home configuration of the wrong length (raw broadcast error in Scene.set_q)
    C("arm_links", "[robot]\n", "[robot]\nhome_q_rad = [0.0]\n", "robot.home_q_rad", id="home_q_1"),
    C("arm_links", "[robot]\n", f"[robot]\n{HOME_8}\n", "robot.home_q_rad", id="home_q_8"),
    # 4: a non-finite breathing phase
    C(RISES, FREQ, FREQ + "\nphase_rad = inf", "phase_rad", id="phase_inf"),
    C(RISES, FREQ, FREQ + "\nphase_rad = nan", "phase_rad", id="phase_nan"),
    # 5: displacements that overflow the distances (NaN in the log)
    C(RISES, "amplitude_m = 0.05", "amplitude_m = 1e300", "amplitude_m", id="amplitude"),
    C(RISES, PROFILE, trajectory("1e300"), "samples", id="samples_far"),
    C(RISES, FREQ, FREQ + "\nnoise_m = 1e300", "noise_m", id="tracking_noise"),
    C(RISES, FREQ, FREQ + "\npivot_m = [1e300, 0, 0]", "pivot_m", id="pivot"),
    # 6, 7: zero task cycles, or too many to allocate
    C(PM, "duration_s = 6.0", "duration_s = 1e-4", "duration_s", id="duration_short"),
    C(PM, "duration_s = 6.0", "duration_s = 5e-324", "duration_s", id="duration_tiny"),
    C(PM, "duration_s = 6.0", "duration_s = 1e300", "duration_s", id="duration_huge"),
    C(PM, "duration_s = 6.0", "duration_s = 6.0\ndt_s = 1e-300", "dt_s", id="dt_tiny"),
    C(PM, "duration_s = 6.0", "duration_s = 6.0\ndt_s = 5e-324", "dt_s", id="dt_denormal"),
    # 8: the hand's explicit integration unstable at dt_s
    C(
        PM,
        "stiffness_n_per_m = 60.0",
        "stiffness_n_per_m = 1e7",
        "operator.stiffness_n_per_m",
        id="stiff_hand",
    ),
    C(PM, "mass_kg = 0.5", "mass_kg = 1e-9", "operator.mass_kg", id="light_hand"),
    C(
        PM,
        "damping_ns_per_m = 8.0",
        "damping_ns_per_m = 1e300",
        "operator.damping_ns_per_m",
        id="damped_hand",
    ),
    # 9: a marking phase that never ends
    C(
        "breathing_liver",
        "[robot]",
        "[sim]\nmarking_transit_s = 1e300\n\n[robot]",
        "sim.marking_transit_s",
        id="transit",
    ),
    C(
        "breathing_liver",
        "[robot]",
        "[sim]\nmarking_speed_m_s = 1e-300\n\n[robot]",
        "sim.marking_speed_m_s",
        id="speed",
    ),
    # 10: organ positions and sizes that overflow marking or sampling
    C(PM, CENTER, "center_m = [1e300, 0.0, 0.03]", "organs[0].center_m", id="center_far"),
    C(
        PM,
        CENTER,
        "center_m = [0.45, 9223372036854775807, 0.03]",
        "organs[0].center_m",
        id="center_int",
    ),
    C(
        PM,
        BOX,
        'shape = "box"\nhalf_extents_m = [1e300, 1e300, 1e300]',
        "organs[0].half_extents_m",
        id="box_huge",
    ),
    C(
        PM,
        BOX,
        'shape = "box"\nhalf_extents_m = [1e-300, 1e-300, 1e-300]',
        "organs[0].half_extents_m",
        id="box_tiny",
    ),
    C(PM, BOX, 'shape = "sphere"\nradius_m = 1e300', "organs[0].radius_m", id="sphere_huge"),
    C(
        PM,
        BOX,
        'shape = "ellipsoid"\nradii_m = [0.03, 1e-300, 0.03]',
        "organs[0].radii_m",
        id="ellipsoid_flat",
    ),
    C("nonconvex_kidney", KIDNEY, KIDNEY + "\nscale = 1000.0", "organs[0].scale", id="mesh_in_mm"),
    # 11, 12: fixture sizes and counts
    C(
        PM,
        "inflation = 1.15",
        "inflation = 1.15\nmargin_m = 1e300",
        "fixtures[0].margin_m",
        id="margin",
    ),
    C(PM, "n_points = 60", "n_points = 4611686018427387904", "fixtures[0].n_points", id="n_points"),
    C(
        "stomach",
        "n_key_positions = 24",
        "n_key_positions = 4294967296",
        "fixtures[0].n_key_positions",
        id="n_key_positions",
    ),
    C(PM, "n_points = 60", "n_points = 5", "n_points", id="marks_per_key"),
    # 13: keys that do not apply (silently ignored before)
    C(
        RISES,
        PROFILE,
        trajectory("0.01") + 'samples_file = "traj.csv"\n',
        "organs[0].motion.samples",
        id="samples_twice",
    ),
    C(
        RISES,
        FREQ,
        FREQ + "\nsamples = [[0, 0, 0, 0, 1, 0, 0, 0], [1, 0, 0, 0.01, 1, 0, 0, 0]]",
        "organs[0].motion.samples",
        id="samples_breathing",
    ),
    C(RISES, BREATH, trajectory("0.01"), "organs[0].motion.amplitude_m", id="amplitude_trajectory"),
    C(
        "pulsing_vessel",
        'kind = "pulse"',
        'kind = "pulse"\nprofile_power = 3',
        "profile_power",
        id="pulse_power",
    ),
    C(
        PM,
        "inflation = 1.15",
        "inflation = 1.15\npoints_m = [[0, 0, 0], [1, 0, 0], [0, 1, 0]]",
        "fixtures[0].points_m",
        id="points_marking",
    ),
    C(
        PM,
        "inflation = 1.15",
        "inflation = 1.15\nthreshold = 0.5",
        "fixtures[0].threshold",
        id="threshold_marking",
    ),
    C(
        PM,
        "inflation = 1.15",
        "inflation = 1.15\nmax_pieces = 3",
        "fixtures[0].max_pieces",
        id="pieces_marking",
    ),
    C(PM, CENTER, CENTER + "\njudge_threshold = 5.0", "organs[0].judge_threshold", id="judge_box"),
    C(
        PM,
        CENTER,
        CENTER + "\njudge_max_pieces = -3",
        "organs[0].judge_max_pieces",
        id="judge_pieces_box",
    ),
    C(
        "nonconvex_kidney",
        KIDNEY,
        KIDNEY + "\njudge_max_pieces = 0",
        "organs[0].judge_max_pieces",
        id="judge_pieces_mesh",
    ),
    C(
        "nonconvex_kidney",
        KIDNEY,
        KIDNEY + "\njudge_threshold = 5.0",
        "organs[0].judge_threshold",
        id="judge_threshold_mesh",
    ),
    # positions of the trocar and the goals
    C(
        PM,
        "[robot]\n",
        "[robot]\ntrocar_in_base_m = [1e300, 0, 0]\n",
        "robot.trocar_in_base_m",
        id="trocar",
    ),
    C(
        PM,
        "position_m = [0.45, -0.13, 0.06]",
        "position_m = [1e300, -0.13, 0.06]",
        "operator.goals[0].position_m",
        id="goal",
    ),
]


def _mutated(tmp_path, name: str, old: str, new: str):
    """The shipped scenario ``name`` with ``old`` replaced by ``new`` once, written with
    its meshes and a trajectory CSV beside it.
    """
    text = (SCENARIO_DIR / f"{name}.toml").read_text()
    assert old in text, f"test bug: {old!r} is not in {name}.toml"
    path = tmp_path / f"{name}.toml"
    path.write_text(text.replace(old, new, 1))
    (tmp_path / "meshes").symlink_to(SCENARIO_DIR / "meshes")
    (tmp_path / "traj.csv").write_text("0,0,0,0,1,0,0,0\n1,0,0,0.05,1,0,0,0\n")
    return path


@pytest.mark.parametrize(("name", "old", "new", "key"), CASES)
def test_a_value_that_cannot_run_is_refused_at_load_naming_the_key(tmp_path, name, old, new, key):
    path = _mutated(tmp_path, name, old, new)
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    message = str(info.value)
    assert key in message, message
    assert str(path) in message, message


@pytest.mark.parametrize(
    ("name", "old", "new"),
    [
        # the bounds themselves are accepted
        ("paper_manipulations", "duration_s = 6.0", "duration_s = 0.001"),
        ("paper_manipulations", "duration_s = 6.0", "duration_s = 0.1\ndt_s = 1e-5"),
        (RISES, "amplitude_m = 0.05", "amplitude_m = 1.0"),
        (RISES, "frequency_hz = 0.5", "frequency_hz = 0.5\nphase_rad = -6.283185307179586"),
        ("paper_manipulations", "inflation = 1.15", "inflation = 1.15\nmargin_m = 1.0"),
        ("paper_manipulations", "n_points = 60", "n_points = 8"),
        ("paper_manipulations", "stiffness_n_per_m = 60.0", "stiffness_n_per_m = 1.9e6"),
        # a key its source does not use, at its default: files of the old writer list them
        ("paper_manipulations", "inflation = 1.15", "inflation = 1.15\nthreshold = 0.05"),
        ("pulsing_vessel", 'kind = "pulse"', 'kind = "pulse"\nprofile_power = 1'),
    ],
)
def test_values_at_the_bounds_still_load(tmp_path, name, old, new):
    load_scenario(_mutated(tmp_path, name, old, new))


def test_the_writer_writes_only_the_keys_a_fixture_source_uses(tmp_path):
    scenario = load_scenario(SCENARIO_DIR / "paper_manipulations.toml")
    fixture = dataclasses.replace(scenario.fixtures[0], threshold=0.5, max_pieces=3)
    text = scenario_to_toml(dataclasses.replace(scenario, fixtures=(fixture,)))
    assert "threshold = " not in text.split("[[fixtures]]")[1].split("[operator]")[0]
    path = tmp_path / "written.toml"
    path.write_text(text)
    assert load_scenario(path).fixtures[0].n_points == fixture.n_points


@pytest.mark.parametrize(("a", "c"), [(4.0, 0.0), (2.0, 1.0), (0.2, 1.9)])
def test_the_stability_condition_is_the_hand_integrators(a, c):
    """Just inside :func:`hand_step_margin`'s region the real hand stays bounded, just
    outside it diverges (a = k dt^2 / m, c = b dt / m; boundary a + 2c = 4).
    """
    dt, mass = 1e-3, 0.5
    for scale, bounded in ((0.98, True), (1.03, False)):
        params = OperatorParams(
            mass_kg=mass,
            stiffness_n_per_m=scale * a * mass / dt**2,
            damping_ns_per_m=scale * c * mass / dt,
        )
        assert (hand_step_margin(params, dt) > 0) == bounded
        hand = Operator(params, (Goal(np.array([0.01, 0.0, 0.0]), 0.0),), np.zeros(3), seed=0)
        with np.errstate(all="ignore"):
            for i in range(3000):
                hand.step(i * dt, np.zeros(3), dt)
        size = float(np.max(np.abs(hand.x)))
        assert (size < 1.0) == bounded, (scale, size)
