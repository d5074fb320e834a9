"""Scenario inputs that loaded and then ran to a wrong or misleading result are refused at
load, naming the key (the fuzzer's findings in /tmp/s11/hC, 2026-12):

- an organ moving faster than the judge, which looks at cycle instants only, can see: a
  1 m, 50 Hz breath (each value within its own bound) passed through the shaft for 17 ms
  between cycles and the run reported 0 collisions;
- finite but absurd scalars (1e300 tremor, gains, thresholds, latency) ran and reported
  numbers;
- TOML booleans in number arrays read as 1.0/0.0;
- control characters in names (MuJoCo cuts a name at NUL: a bare KeyError later);
- a home configuration outside the joint limits (MuJoCo reset the state, printed NaN
  warnings, and the start check blamed another joint);
- a goal at t_s = 1e300 s.

Each case is a shipped scenario with one replacement (checked to apply).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from vfix.cli import main
from vfix.errors import InvalidInputError, ScenarioError
from vfix.geometry.triangle_mesh import TriangleMesh
from vfix.scenarios import SCENARIO_DIR, load_scenario, loads_scenario
from vfix.scenarios.operator_spec import Goal
from vfix.scenarios.organ_motion import OrganMotionDef

PM, RISES, VESSEL = "paper_manipulations", "organ_rises_into_instrument", "pulsing_vessel"
RISES_MOTION = (
    'kind = "breathing"\ndirection = [0.0, 0.0, 1.0]\namplitude_m = 0.05\nfrequency_hz = 0.5\n'
)


def _text(name: str, *edits: tuple[str, str]) -> str:
    text = (SCENARIO_DIR / f"{name}.toml").read_text()
    for old, new in edits:
        assert old in text, f"test bug: {old!r} is not in {name}.toml"
        text = text.replace(old, new, 1)
    return text


def _load(name: str, *edits: tuple[str, str]):
    return loads_scenario(_text(name, *edits), source=SCENARIO_DIR / f"{name}.toml")


def _refused(name: str, *edits: tuple[str, str]) -> str:
    with pytest.raises(ScenarioError) as info:
        _load(name, *edits)
    return str(info.value)


def _motion(body: str) -> tuple[str, str]:
    """Replace organ_rises_into_instrument's breathing table (its liver: a box of half
    extents 35 x 30 x 15 mm, smallest width 30 mm, centre (0.45, 0, 0.06))."""
    return (RISES_MOTION, body)


# --- 1: organ motion the judge could miss between two cycles --------------------------


def test_the_fuzzers_sweep_through_the_shaft_is_refused_naming_organ_keys_and_speeds():
    """The repro (sweep_tunnel.py): a 60 x 40 x 40 mm box breathing 1 m at 50 Hz, both
    within their bounds, moves ~0.2 m per 1 ms cycle (peak 204 m/s)."""
    message = _refused(
        RISES,
        ("half_extents_m = [0.035, 0.03, 0.015]", "half_extents_m = [0.03, 0.02, 0.02]"),
        _motion(
            'kind = "breathing"\ndirection = [0, -1, 0]\namplitude_m = 1.0\nfrequency_hz = 50.0\n'
        ),
    )
    for part in ("'liver'", "amplitude_m", "frequency_hz", "204 m/s", "40 mm", "3 m/s", "10 m/s"):
        assert part in message, (part, message)


def test_the_per_cycle_limit_scales_with_dt():
    """0.2 m at 1 Hz peaks at 0.82 m/s: 0.8 mm per 1 ms cycle (loads) but 8.2 mm per
    10 ms cycle, over a quarter of the liver's 30 mm (refused)."""
    fast = _motion(
        'kind = "breathing"\ndirection = [0, 0, 1]\namplitude_m = 0.2\nfrequency_hz = 1.0\n'
    )
    _load(RISES, fast)
    message = _refused(RISES, fast, ("duration_s = 8.0", "duration_s = 8.0\ndt_s = 0.01"))
    assert "0.816 m/s" in message and "dt_s = 0.01" in message and "0.75 m/s" in message, message


def test_a_rotation_counts_the_speed_of_the_organs_farthest_point():
    """No translation, 0.5 rad at 1 Hz: about the liver's centre its farthest point
    (~50 mm out) moves at ~0.1 m/s; about a pivot 0.5 m away at ~1.1 m/s, over the
    0.75 m/s a quarter of its width per 10 ms cycle allows."""
    dt = ("duration_s = 8.0", "duration_s = 8.0\ndt_s = 0.01")
    rock = 'kind = "breathing"\namplitude_m = 0.0\nfrequency_hz = 1.0\n'
    rock += "axis = [1, 0, 0]\nangle_rad = 0.5\n"
    _load(RISES, dt, _motion(rock + "pivot_m = [0.45, 0.0, 0.06]\n"))
    message = _refused(RISES, dt, _motion(rock + "pivot_m = [0.45, 0.5, 0.06]\n"))
    assert "angle_rad" in message and "pivot_m" in message, message


def test_a_pulse_is_bounded_too():
    message = _refused(
        VESSEL,
        ("amplitude_m = 0.002\nfrequency_hz = 1.2", "amplitude_m = 0.05\nfrequency_hz = 50.0"),
    )
    assert "'vessel'" in message and "pulse" in message and "7.85 m/s" in message, message


@pytest.mark.parametrize(
    ("rows", "what"),
    [
        # 50 mm in 1 ms: 50 m/s
        ("[[0, 0, 0, 0, 1, 0, 0, 0], [0.001, 0, 0, 0.05, 1, 0, 0, 0]]", "rows 0 and 1"),
        # still, then a jump of 80 mm in 1 ns (the fuzzer's mo_traj_jump)
        ("[[0, 0, 0, 0, 1, 0, 0, 0], [1, 0, 0, 0, 1, 0, 0, 0], "
         "[1.000000001, 0, -0.08, 0, 1, 0, 0, 0]]", "rows 1 and 2"),
        # 0.1 rad about z (the base origin) in 10 ms: the liver, ~0.5 m out, at ~5 m/s
        ("[[0, 0, 0, 0, 1, 0, 0, 0], [0.01, 0, 0, 0, 0.99875026, 0, 0, 0.04997917]]",
         "rows 0 and 1"),
    ],
)  # fmt: skip
def test_a_fast_trajectory_interval_is_refused_naming_its_rows(rows, what):
    message = _refused(RISES, _motion(f'kind = "trajectory"\nsamples = {rows}\n'))
    assert "samples" in message and what in message and "'liver'" in message, message


def test_the_same_check_holds_for_a_scenario_built_in_code():
    scenario = load_scenario(RISES)
    fast = OrganMotionDef("breathing", direction=(0, 0, 1), amplitude_m=1.0, frequency_hz=50.0)
    organ = dataclasses.replace(scenario.organs[0], motion=fast)
    with pytest.raises(ScenarioError, match=r"'liver'.*m/s"):
        dataclasses.replace(scenario, organs=(organ,))


def test_peak_speed_bounds_the_sampled_speed_of_every_motion_kind():
    """The bound (motion_speed's docstring) against the motion's own twist at 20 000
    instants of a period, at the organ's corners: never below, and tight (< 1 %) for
    a translation."""
    from vfix.scenarios.motion_speed import peak_speed

    liver = load_scenario(RISES).organs[0].shape
    corners = liver.to_base(
        np.array(np.meshgrid(*[[-1, 1]] * 3)).reshape(3, -1).T * liver.half_extents
    )
    q = [math.cos(0.1), 0.0, 0.0, math.sin(0.1)]
    for motion, tight in [
        (OrganMotionDef("breathing", direction=(0, 1, 1), amplitude_m=0.02, frequency_hz=0.3),
         True),
        (OrganMotionDef("breathing", amplitude_m=0.02, frequency_hz=0.3, profile_power=3), True),
        (OrganMotionDef("pulse", direction=(1, 0, 0), amplitude_m=0.003, frequency_hz=1.2), True),
        (OrganMotionDef("breathing", amplitude_m=0.01, frequency_hz=0.25, axis=(1, 0, 0),
                        angle_rad=0.3, pivot_m=(0.45, 0.1, 0.06)), False),
        (OrganMotionDef("trajectory", samples=np.array([[0, 0, 0, 0, 1, 0, 0, 0],
                                                        [2.0, 0.01, 0.0, 0.02, *q]])), False),
    ]:  # fmt: skip
        bound, _ = peak_speed(motion, liver)
        sampled = 0.0
        period = 2.0 if motion.kind == "trajectory" else 1.0 / motion.frequency_hz
        for t in np.linspace(1e-6, period - 1e-6, 20_000):
            m = motion.motion_at(float(t))
            arm = corners @ m.rotation.T  # from the frame point t to where the corners are now
            v = m.linear_velocity_mps + np.cross(m.angular_velocity_rad_s, arm)
            sampled = max(sampled, float(np.linalg.norm(v, axis=1).max()))
        assert sampled <= bound * (1 + 1e-9), (motion.kind, sampled, bound)
        if tight:
            assert sampled >= 0.99 * bound, (motion.kind, sampled, bound)


# --- 2: scalars without an upper bound -----------------------------------------------

SIM = "marking_phase = false"
#: key: (text in paper_manipulations.toml, its replacement with {} for the value, the
#: largest value allowed)
SCALARS = {
    "operator.tremor_amplitude_m": ("tremor_amplitude_m = 0.0003", "tremor_amplitude_m = {}", 0.01),
    "operator.noise_force_n": ("noise_force_n = 0.3", "noise_force_n = {}", 100.0),
    "operator.tracking_gain_per_s": ("tracking_gain_per_s = 10.0", "tracking_gain_per_s = {}", 1e3),
    "operator.motion_scale": ("mass_kg = 0.5", "mass_kg = 0.5\nmotion_scale = {}", 10.0),
    "sim.kp_nm_per_rad": (SIM, SIM + "\nkp_nm_per_rad = {}", 1e6),
    "sim.kv_nms_per_rad": (SIM, SIM + "\nkv_nms_per_rad = {}", 1e5),
    "sim.armature_kgm2": (SIM, SIM + "\narmature_kgm2 = {}", 100.0),
    "sim.judge_band_m": (SIM, SIM + "\njudge_band_m = {}", 1.0),
    "controller.threshold_m": ("threshold_m = 0.10", "threshold_m = {}", 1.0),
    "operator.max_speed_m_s": ("max_speed_m_s = 0.15", "max_speed_m_s = {}", 10.0),
    "operator.tremor_frequency_hz": ("tremor_frequency_hz = 9.0", "tremor_frequency_hz = {}", 1e2),
    "operator.goal_tolerance_m": ("goal_tolerance_m = 0.005", "goal_tolerance_m = {}", 0.1),
    "sim.marking_lift_m": (SIM, SIM + "\nmarking_lift_m = {}", 1.0),
}


@pytest.mark.parametrize("key", list(SCALARS))
def test_a_huge_scalar_is_refused_naming_the_key_and_its_bound_loads(key):
    old, new, bound = SCALARS[key]
    _load(PM, (old, new.format(bound)))
    for huge in (1e300, bound * 1.01):
        message = _refused(PM, (old, new.format(huge)))
        assert key in message, message


def test_a_huge_tracking_latency_is_refused_naming_the_key():
    base = ("amplitude_m = 0.05\n", "amplitude_m = 0.05\nlatency_s = {}\n")
    _load(RISES, (base[0], base[1].format("1.0")))
    message = _refused(RISES, (base[0], base[1].format("1e300")))
    assert "organs[0].motion.latency_s" in message and "[0, 1] [s]" in message, message


# --- 3: booleans in number arrays ----------------------------------------------------


@pytest.mark.parametrize(
    ("old", "new", "key"),
    [
        ("half_extents_m = [0.035, 0.02, 0.03]", "half_extents_m = [true, true, true]",
         "organs[0].half_extents_m"),
        ("center_m = [0.45, 0.0, 0.03]", "center_m = [0.45, false, 0.03]", "organs[0].center_m"),
        ("position_m = [0.45, 0.13, 0.06]", "position_m = [true, false, true]",
         "operator.goals[1].position_m"),
        ("inflation = 1.15 ", "inflation = 1.15\nkey_positions_m = [[0.45, 0, 0.06], "
         "[0.46, 0, 0.06], [0.45, 0.01, 0.06], [0.45, 0, true]]\n", "fixtures[0].key_positions_m"),
        ("[robot]\n", "[robot]\ntrocar_in_base_m = [true, false, true]\n",
         "robot.trocar_in_base_m"),
    ],
)  # fmt: skip
def test_a_boolean_in_a_number_array_is_refused_naming_the_key(old, new, key):
    message = _refused(PM, (old, new))
    assert key in message and "true/false" in message, message


# --- 4: control characters in names --------------------------------------------------


#: A second organ (no fixture refers to it) named with a {} in it.
ORGAN = '[[organs]]\nname = "fat{}pad"\nshape = "sphere"\nradius_m = 0.01\n'
ORGAN += "center_m = [0.3, 0.2, 0.0]\n\n"


@pytest.mark.parametrize("char", ["\\u0000", "\\u001f", "\\u007f", "\\n"])
@pytest.mark.parametrize(
    ("edits", "key"),
    [
        ([("[[fixtures]]", ORGAN + "[[fixtures]]")], "organs[1].name"),
        # both the organ and the fixture's reference (name_nul.toml): the fixtures are read first
        ([('name = "box"', 'name = "box{}one"'), ('organ = "box"', 'organ = "box{}one"')],
         "fixtures[0].organ"),
        ([('name = "vf_box"', 'name = "vf{}box"')], "fixtures[0].name"),
        ([('name = "paper_manipulations"', 'name = "paper{}manipulations"')], "name"),
    ],
)  # fmt: skip
def test_a_control_character_in_a_name_is_refused_naming_the_key(edits, key, char):
    message = _refused(PM, *[(old, new.format(char)) for old, new in edits])
    assert f": {key}: " in message and "control characters" in message, message


def test_a_control_character_in_a_name_built_in_code_is_refused():
    scenario = load_scenario(PM)
    organ = dataclasses.replace(scenario.organs[0], name="box\x00one")
    fixture = dataclasses.replace(scenario.fixtures[0], organ="box\x00one")
    with pytest.raises(ScenarioError, match=r"organ name 'box\\x00one'.*control characters"):
        dataclasses.replace(scenario, organs=(organ,), fixtures=(fixture,))


def test_names_with_other_unicode_still_load():
    _load(PM, ('name = "box"', 'name = "Leber ü/1 (rechts)"'),
          ('organ = "box"', 'organ = "Leber ü/1 (rechts)"'))  # fmt: skip
    with pytest.raises(ScenarioError, match="control characters"):
        _load(
            PM,
            ('name = "box"', 'name = "Leber\\u0000"'),
            ('organ = "box"', 'organ = "Leber\\u0000"'),
        )


# --- 5: a home configuration outside the joint limits --------------------------------

HOME = "home_q_rad = [0.0581275125, -0.2538778479, 0.1940400385, -2.2703508163, -0.4525551916, 1.8623846194, 0.3748104485]"  # noqa: E501


@pytest.mark.parametrize(
    ("home", "joint", "value"),
    [
        ("[1e300, 0, 0, -1, 0, 1, 0]", "joint 1 ('panda_joint1') is at 1e+300", "-2.8973, 2.8973"),
        ("[0, 0, 0, -0.05, 0, 1, 0]", "joint 4 ('panda_joint4') is at -0.05", "-3.0718, -0.0698"),
    ],
)
def test_a_home_outside_the_joint_limits_is_refused_naming_joint_value_and_limits(
    home, joint, value
):
    message = _refused(PM, (HOME, f"home_q_rad = {home}"))
    assert "robot.home_q_rad" in message and joint in message and value in message, message


# --- 6: a goal beyond any task's end ------------------------------------------------


def test_a_goal_later_than_any_task_is_refused_and_one_after_this_tasks_end_loads():
    """A goal after ``duration_s`` is kept (a shortened run, as the benches and quick
    comparisons make, is the first part of the task); one after the longest task there
    can be (1e7 cycles of 10 ms) is refused."""
    assert _load(PM, ("t_s = 3.8", "t_s = 100.0")).operator.goals[1].t_s == 100.0
    _load(PM, ("t_s = 3.8", "t_s = 1e5"))
    for late in ("1.0001e5", "1e300"):
        message = _refused(PM, ("t_s = 3.8", f"t_s = {late}"))
        assert "operator.goals[1].t_s" in message and "[0, 100000] [s]" in message, message
    with pytest.raises(InvalidInputError, match="goal t_s"):
        Goal(np.zeros(3), 1e300)


@pytest.mark.parametrize("scale", [-1.0, 0.0, float("nan"), float("inf"), True])
def test_a_mesh_scale_that_is_not_a_positive_number_is_refused(scale):
    # -1 mirrored the organ (a left kidney became a right one) and ran.
    with pytest.raises(InvalidInputError, match=r"mesh scale must be a finite number > 0"):
        TriangleMesh.from_file(SCENARIO_DIR / "meshes" / "kidney.obj", scale=scale)


def test_vfix_mark_refuses_a_negative_mesh_scale(tmp_path, capsys):
    code = main(["mark", "--mesh", str(SCENARIO_DIR / "meshes" / "kidney.obj"), "--scale", "-1",
                 "--out", str(tmp_path / "m.png")])  # fmt: skip
    assert code == 2
    assert "mesh scale must be a finite number > 0" in capsys.readouterr().err
    assert not (tmp_path / "m.png").exists()


@pytest.mark.parametrize(
    ("old", "new", "key"),
    [
        ('name = "paper_manipulations"', 'name = ""', "name"),
        ('name = "vf_box"', 'name = "  "', "fixtures[0].name"),
    ],
)
def test_an_empty_name_is_refused_naming_the_key(old, new, key):
    # "" was accepted: `vfix run` then wrote its outputs into the output folder itself.
    message = _refused(PM, (old, new))
    assert f": {key}: " in message and "non-empty name" in message, message


def test_an_empty_fixture_name_built_in_code_is_refused():
    scenario = load_scenario(PM)
    fixture = dataclasses.replace(scenario.fixtures[0], name="")
    with pytest.raises(ScenarioError, match=r"fixture name ''.*non-empty string"):
        dataclasses.replace(scenario, fixtures=(fixture,))
