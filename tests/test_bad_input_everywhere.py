"""Bad input everywhere: library, files and CLI answer with a VfixError or exit code 2.

Complements ``test_public_api_bad_input.py`` (the fixture layer) with the rest of the
public API: the distance engine, the controllers' constructors, params and ``step``, the
scenario loader and writer, the operator model, episodes, the judge and every ``vfix``
command. ``pytest.raises(VfixError)`` lets any other exception through, so a bare
``TypeError`` or numpy ``ValueError`` fails the test; a failed call must also leave the
objects it was given unchanged. Examples are derandomised so a run is reproducible.
"""

from __future__ import annotations

import contextlib
import dataclasses
import importlib
import math
import warnings
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from vfix.cli import main
from vfix.control import CONTROLLER_NAMES, ControlStatus, make_controller
from vfix.distance import DistanceEngine
from vfix.errors import InvalidInputError, ScenarioError, VfixError
from vfix.fixtures import Fixture, FixtureSet
from vfix.robot import RobotModel, panda_lap_description
from vfix.scenarios import loads_scenario
from vfix.scenarios.writer import scenario_to_toml
from vfix.sim import Goal, Operator, OperatorParams, run_episode

SETTINGS = settings(
    max_examples=25, deadline=None, derandomize=True, suppress_health_check=list(HealthCheck)
)
PACKAGES = ("vfix", "vfix.control", "vfix.distance", "vfix.fixtures", "vfix.geometry",
            "vfix.robot", "vfix.scenarios", "vfix.sim", "vfix.stress")  # fmt: skip
ROBOT = RobotModel(panda_lap_description())
TROCAR = ROBOT.description.trocar_in_base
_CORNERS = np.array([[x, y, z] for x in (0.4, 0.5) for y in (-0.05, 0.05) for z in (0.0, 0.1)])
BOX = Fixture.from_points(_CORNERS, merge_radius=1e-4, inflation=1.0, name="box")
BAD_NUMBERS = [math.nan, math.inf, -math.inf, -1e-3, -1.0, "1", None, [1.0], True]


def raises_vfix(fn, *args, **kwargs) -> VfixError:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        with pytest.raises(VfixError) as info:
            fn(*args, **kwargs)
    assert str(info.value).strip(), "errors must say what was wrong"
    return info.value


@pytest.mark.parametrize("package", PACKAGES)
def test_every_exported_name_exists_once(package) -> None:
    module = importlib.import_module(package)
    names = list(module.__all__)
    assert all(hasattr(module, n) for n in names), [n for n in names if not hasattr(module, n)]
    assert len(set(names)) == len(names)  # (the order is ruff's RUF022 isort-style sort)


# --- distance engine ------------------------------------------------------------------------
def bad_queries():
    finite = st.floats(-1.0, 1.0)
    good = hnp.arrays(np.float64, (2, 2, 3), elements=finite)
    radii = hnp.arrays(np.float64, (2,), elements=st.floats(0.0, 0.1))
    wrong_shape = hnp.arrays(np.float64, hnp.array_shapes(max_dims=4, max_side=4), elements=finite)
    poison = st.sampled_from([math.nan, math.inf, -math.inf])
    return st.one_of(
        st.tuples(wrong_shape.filter(lambda a: a.ndim != 3 or a.shape[1:] != (2, 3)), radii),
        st.tuples(good, hnp.arrays(np.float64, st.integers(0, 5).filter(lambda n: n != 2))),
        st.tuples(good, radii.map(lambda r: -r - 1e-6)),
        st.tuples(good.flatmap(lambda a: poison.map(lambda p: _poke(a, p))), radii),
        st.tuples(good, radii.flatmap(lambda r: poison.map(lambda p: _poke(r, p)))),
        st.tuples(st.sampled_from(["segments", None, 3, [[1, 2, 3]]]), radii),
        st.tuples(good.map(lambda a: a.astype(complex)), radii),
        st.tuples(good, radii.map(lambda r: r.astype(bool))),
    )


def _poke(a: np.ndarray, value: float) -> np.ndarray:
    a = a.copy()
    a.flat[len(a.flat) // 2] = value
    return a


@SETTINGS
@given(bad_queries())
def test_distance_query_rejects_bad_capsules_and_keeps_working(query) -> None:
    engine = DistanceEngine(FixtureSet([BOX]))
    segments = np.array([[[0.45, 0.0, 0.3], [0.45, 0.0, 0.2]]])
    before = engine.query(segments, [0.004]).distance.copy()
    raises_vfix(engine.query, *query)
    assert np.array_equal(engine.query(segments, [0.004]).distance, before)


@pytest.mark.parametrize("fixtures, backend", [(None, "brute"), ([BOX], "brute"), (FixtureSet(), 3),
                                               (FixtureSet(), "gjk"), ("box", "coal")])  # fmt: skip
def test_distance_engine_rejects_bad_construction(fixtures, backend) -> None:
    raises_vfix(DistanceEngine, fixtures, backend=backend)


# --- controllers: construction and params ---------------------------------------------------
def _bad_values(name: str, field: str, default) -> list:
    if field == "capsules":
        return [3, "shaft", (), ("shaft", 3), [None], ("wing",)]
    if isinstance(default, bool):
        return ["yes", 1, None]
    if isinstance(default, str):
        return ["", "EQUALITY", None, 3]
    if isinstance(default, int):
        return [0, -1, 2.5, "3", None, True]
    if isinstance(default, float):
        return BAD_NUMBERS
    return [None, 3, {}]  # nested params (tracking)


def _bad_overrides():
    cases = []
    for name in CONTROLLER_NAMES:
        params = make_controller(name, ROBOT, FixtureSet(), TROCAR).params
        for field, default in vars(params).items():
            cases += [(name, field, bad) for bad in _bad_values(name, field, default)]
        cases += [(name, "wings", 1), (name, "budget_s", -1.0), (name, "budget_s", "1ms"),
                  (name, "max_consecutive_overruns", 0), (name, "joint_limit_tolerance_rad",
                  math.nan), (name, "params", {"mode": "x"}), (name, "params", 3)]  # fmt: skip
    cases += [("qp", "solver", "gurobi"), ("qp", "solver", None), ("qp", "distance_backend", 3),
              ("apf", "distance_backend", "gjk")]  # fmt: skip
    return cases


@SETTINGS
@given(st.sampled_from(_bad_overrides()))
def test_controllers_reject_every_bad_option(case) -> None:
    name, field, value = case
    fixtures = FixtureSet([BOX])
    raises_vfix(make_controller, name, ROBOT, fixtures, TROCAR, **{field: value})
    assert fixtures.version == 0 and fixtures.names == ("box",)


@pytest.mark.parametrize("name", CONTROLLER_NAMES)
def test_controllers_reject_bad_robots_fixtures_trocars_and_names(name) -> None:
    fixtures = FixtureSet([BOX])
    for robot, fx, trocar in [
        (None, fixtures, TROCAR), ("panda", fixtures, TROCAR), (ROBOT, [BOX], TROCAR),
        (ROBOT, None, TROCAR), (ROBOT, fixtures, [0.4, 0.0]), (ROBOT, fixtures, [np.nan, 0, 0]),
        (ROBOT, fixtures, "trocar"),
    ]:  # fmt: skip
        raises_vfix(make_controller, name, robot, fx, trocar)
    for bad in (name.upper(), "", None, 3, [name]):
        raises_vfix(make_controller, bad, ROBOT, fixtures, TROCAR)


# --- controllers: step ----------------------------------------------------------------------
def _vector(n: int):
    return hnp.arrays(np.float64, n, elements=st.floats(allow_nan=True, allow_infinity=True))


ANYTHING = st.one_of(
    st.none(), st.text(max_size=3), st.integers(-3, 3), st.lists(st.floats(), max_size=8)
)
STEP_ARGS = st.tuples(
    st.one_of(_vector(7), hnp.arrays(np.float64, st.integers(0, 9)), ANYTHING),
    st.one_of(_vector(3), hnp.arrays(np.float64, st.integers(0, 5)), ANYTHING),
    st.one_of(st.floats(allow_nan=True), st.sampled_from([0.0, -1e-3, None, "1e-3"])),
    st.one_of(st.floats(allow_nan=True), st.just(None)),
)
CONTROLLERS = {}


@SETTINGS
@given(st.sampled_from(CONTROLLER_NAMES), STEP_ARGS)
def test_step_never_raises_never_returns_nan_and_a_rejected_step_changes_nothing(name, args):
    if name not in CONTROLLERS:
        CONTROLLERS[name] = make_controller(name, ROBOT, FixtureSet([BOX]), TROCAR)
    c, q0, v = CONTROLLERS[name], ROBOT.home_q, np.array([0.0, 0.0, -0.05])
    c.reset(q0)
    reference = [c.step(q0, v, 1e-3).qdot for _ in range(3)]
    c.reset(q0)
    out = c.step(*args)
    assert np.all(np.isfinite(out.qdot)) and np.all(np.isfinite(out.force))
    assert out.qdot.shape == (7,) and out.force.shape == (3,)
    if out.status is ControlStatus.INVALID_INPUT:
        assert not out.qdot.any() and out.diagnostics.message
        for expected in reference:  # as if the bad input never came
            assert np.allclose(c.step(q0, v, 1e-3).qdot, expected, rtol=0, atol=1e-12)


@pytest.mark.parametrize("name", CONTROLLER_NAMES)
def test_complex_inputs_and_a_boolean_period_are_refused_not_truncated(name) -> None:
    """numpy casts a complex array to float dropping its imaginary part with a mere
    warning, and ``True`` is an int: both were taken (as q, v_des, or a period of 1 s).
    """
    c = make_controller(name, ROBOT, FixtureSet([BOX]), TROCAR)
    v = np.array([0.0, 0.0, -0.05])
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no ComplexWarning either
        for args in ((ROBOT.home_q + 0.5j, v, 1e-3), (ROBOT.home_q, v + 1j, 1e-3),
                     (ROBOT.home_q, v, True)):  # fmt: skip
            out = c.step(*args)
            assert out.status is ControlStatus.INVALID_INPUT and not out.qdot.any()


@pytest.mark.parametrize("name", CONTROLLER_NAMES)
def test_every_command_stays_within_the_velocity_limits_and_the_rate_limit(name) -> None:
    """An adversarial command stream (speeds from 1 cm/s to 1e6 m/s, periods from 1 µs to
    0.1 s, bad cycles in between) against a fixture under the tip: every command within
    ``v_max``, and within the controller's rate limit over the period it was made for
    (a rejected cycle's stop: the last valid one). Before their commands were clipped to
    the limits, placo's went up to 3e-7 beyond them (its solver's tolerance) and the APF
    tracker's one ulp (a joint scaled onto its limit by ``x * (v_max / x)``).
    """
    rng = np.random.default_rng(11)
    ROBOT.update(ROBOT.home_q)
    marks = ROBOT.tip_position() + [0.0, 0.0, -0.03] + rng.normal(scale=0.01, size=(30, 3))
    organ = Fixture.from_points(marks, merge_radius=0.003, inflation=1.15, name="organ")
    c = make_controller(name, ROBOT, FixtureSet([organ]), TROCAR)
    q, previous, period = ROBOT.home_q.copy(), np.zeros(7), 1e-3
    for k in range(400):
        dt = 1e-3 if k % 5 else float(rng.choice([1e-6, 1e-2, 0.1, -1e-3, math.nan]))
        v = rng.normal(scale=10.0 ** rng.integers(-2, 7), size=3)
        if k % 7 == 0:
            v[k % 3] = math.nan
        out = c.step(q, v, dt)
        if out.status is not ControlStatus.INVALID_INPUT:
            period = dt
        assert np.all(np.abs(out.qdot) <= ROBOT.v_max), (k, out.status)
        if c.rate_limit_rad_s2 is not None:
            change = np.max(np.abs(out.qdot - previous))
            assert change <= c.rate_limit_rad_s2 * period * (1 + 1e-9) + 1e-15, (k, out.status)
        previous = out.qdot
        if out.status is not ControlStatus.INVALID_INPUT:
            q = np.clip(q + out.qdot * min(dt, 1e-2), ROBOT.q_lower, ROBOT.q_upper)


@pytest.mark.parametrize("name", CONTROLLER_NAMES)
def test_a_reset_from_beyond_the_velocity_limits_commands_within_them(name) -> None:
    """A measured velocity 20 % beyond ``v_max`` (a noisy estimate) given to ``reset``:
    the QP filters started their rate limit from it and commanded up to 1.19 ``v_max``
    for tens of cycles.
    """
    c = make_controller(name, ROBOT, FixtureSet(), TROCAR)
    c.reset(ROBOT.home_q, 1.2 * np.where(np.arange(7) % 2, 1.0, -1.0) * ROBOT.v_max)
    q = ROBOT.home_q.copy()
    for _ in range(60):
        out = c.step(q, np.zeros(3), 1e-3)
        assert np.all(np.abs(out.qdot) <= ROBOT.v_max), out.status
        q = q + out.qdot * 1e-3


@pytest.mark.parametrize(
    "qdot", [np.full(7, 0.1 + 0.1j), np.ones(7, dtype=bool), ["fast"] * 7], ids=str
)
def test_a_reset_refuses_a_velocity_that_is_no_real_number(qdot) -> None:
    """Complex rates lost their imaginary part (a warning only), True became 1 rad/s."""
    c = make_controller("qp", ROBOT, FixtureSet(), TROCAR)
    with pytest.raises(InvalidInputError, match="finite joint velocities"):
        c.reset(ROBOT.home_q, qdot)
    assert not c.qdot_prev.any()  # nothing half-changed


@pytest.mark.parametrize("half_range_rad", [0.03, 0.0])
@pytest.mark.parametrize("name", ["qp", "apf", "placo"])
def test_a_joint_narrower_than_two_limit_margins_stays_still_with_the_operator_at_rest(
    tmp_path, name, half_range_rad
) -> None:
    """Joint 4 limited to home +- 0.03 rad, or locked (lower = upper): with the operator
    at rest the arm does not move. The QP's joint box put such a joint beyond both of its
    0.05 rad margins and drove it toward one (2.6 mm of tip motion; the locked joint out
    of its limits, every step after that refused).
    """
    home = float(ROBOT.home_q[3])
    limits = 'lower="-3.0718" upper="-0.0698"'
    urdf = Path(ROBOT.description.urdf_path).read_text()
    assert limits in urdf
    edited = tmp_path / "narrow.urdf"
    edited.write_text(
        urdf.replace(limits, f'lower="{home - half_range_rad!r}" upper="{home + half_range_rad!r}"')
    )
    robot = RobotModel(dataclasses.replace(ROBOT.description, urdf_path=edited))
    c = make_controller(name, robot, FixtureSet(), robot.description.trocar_in_base)
    q = robot.home_q.copy()
    for _ in range(500):
        out = c.step(q, np.zeros(3), 1e-3)
        assert not out.status.is_fallback, out.diagnostics.message
        q = q + out.qdot * 1e-3
    assert np.max(np.abs(q - robot.home_q)) < 1e-9


# --- scenario files -------------------------------------------------------------------------
BASE = {
    "name": "base", "seed": 1, "duration_s": 1.0, "dt_s": 0.001,
    "controller": {"threshold_m": 0.02, "apf": {"repulsive_gain": 5e-7}},
    "organs": [{"name": "box", "shape": "box", "half_extents_m": [0.02, 0.02, 0.02],
                "center_m": [0.47, 0.07, 0.06]}],
    "fixtures": [{"name": "vf_box", "organ": "box", "n_points": 16, "inflation": 1.15}],
    "sim": {"marking_phase": False, "judge_band_m": 0.02, "judge_full_every": 50},
    "operator": {"max_speed_m_s": 0.1, "mass_kg": 0.5,
                 "goals": [{"position_m": [0.46, 0.0, 0.09], "t_s": 0.5}]},
}  # fmt: skip
REQUIRED = ["duration_s", "controller.threshold_m", "organs.0.name", "organs.0.shape",
            "organs.0.center_m", "organs.0.half_extents_m", "fixtures.0.name",
            "operator.goals", "operator.goals.0.position_m", "operator.goals.0.t_s"]  # fmt: skip


def _leaves(doc, prefix=""):
    for key, value in doc.items() if isinstance(doc, dict) else enumerate(doc):
        path = f"{prefix}{key}"
        if isinstance(value, dict) or (isinstance(value, list) and isinstance(value[0], dict)):
            yield from _leaves(value, path + ".")
        else:
            yield path, value


LEAVES = [(p, v) for p, v in _leaves(BASE) if p not in ("name", "sim.marking_phase")]


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float) and not math.isfinite(v):
        return "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf")
    if isinstance(v, str):
        return '"' + v + '"'
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    return repr(v)


def _is_tables(v) -> bool:
    return isinstance(v, list) and bool(v) and isinstance(v[0], dict)


def to_toml(doc, prefix="") -> str:
    scalars = [f"{k} = {_toml_value(v)}" for k, v in doc.items() if not isinstance(v, dict)
               and not _is_tables(v)]  # fmt: skip
    out = "\n".join(scalars) + "\n"
    for k, v in doc.items():
        if isinstance(v, dict):
            out += f"[{prefix}{k}]\n" + to_toml(v, f"{prefix}{k}.")
        elif isinstance(v, list) and v and isinstance(v[0], dict):
            for item in v:
                out += f"[[{prefix}{k}]]\n" + to_toml(item, f"{prefix}{k}.")
    return out


def _edit(path: str, value=None, delete=False) -> dict:
    import copy

    doc = copy.deepcopy(BASE)
    *parents, last = path.split(".")
    node = doc
    for p in parents:
        node = node[int(p)] if isinstance(node, list) else node[p]
    last = int(last) if isinstance(node, list) else last
    if delete:
        del node[last]
    else:
        node[last] = value
    return doc


def _bad_leaf_value(value):
    if isinstance(value, str):
        return st.sampled_from([3, True, [1]])
    if isinstance(value, list):
        return st.sampled_from([[1.0, 2.0], "abc", [math.nan, 0.0, 0.0], [1, "x", 2], [-0.01] * 3])
    return st.sampled_from([math.nan, math.inf, -1.0, "abc", [1.0], True, 0.0 if value else -1])


@SETTINGS
@given(
    st.sampled_from(LEAVES).flatmap(
        lambda leaf: st.tuples(st.just(leaf[0]), _bad_leaf_value(leaf[1]))
    )
)
def test_loader_rejects_a_bad_value_anywhere_naming_its_key(edit) -> None:
    path, value = edit
    if path.endswith("center_m") and value == [-0.01] * 3:
        value = [1.0, 2.0]  # a negative position is valid; a 2-vector is not
    error = raises_vfix(loads_scenario, to_toml(_edit(path, value)))
    assert isinstance(error, ScenarioError)
    # The key, or (for a value only the shape can judge) its table, e.g. "organs[0]".
    parts = path.split(".")
    key = next(p for p in reversed(parts) if not p.isdigit())
    table = ".".join(p if not p.isdigit() else f"[{p}]" for p in parts[:-1]).replace(".[", "[")
    assert key in str(error) or (table and table.split(".")[0] in str(error)), str(error)


@pytest.mark.parametrize("path", REQUIRED)
def test_loader_rejects_a_missing_required_key(path) -> None:
    assert isinstance(raises_vfix(loads_scenario, to_toml(_edit(path, delete=True))), ScenarioError)


@pytest.mark.parametrize("table", ["", "controller.", "organs.0.", "sim.", "operator."])
def test_loader_rejects_an_unknown_key(table) -> None:
    path = table + "wingspan_m"
    error = raises_vfix(loads_scenario, to_toml(_edit(path, 1.0)))
    assert "wingspan_m" in str(error)


@SETTINGS
@given(st.one_of(st.text(max_size=200), st.integers(0, len(to_toml(BASE)))))
def test_loader_answers_any_text_with_a_scenario_or_a_scenario_error(text_or_cut) -> None:
    text = text_or_cut if isinstance(text_or_cut, str) else to_toml(BASE)[:text_or_cut]
    with contextlib.suppress(ScenarioError):  # anything else fails the test
        loads_scenario(text)


def test_loader_and_writer_reject_non_text_and_non_scenarios(tmp_path) -> None:
    from vfix.scenarios import load_scenario

    for bad in (None, 3, tmp_path, tmp_path / "missing.toml"):
        raises_vfix(load_scenario, bad)
    raises_vfix(loads_scenario, b"name = 'x'")
    for bad in (None, BASE, "scenario"):
        raises_vfix(scenario_to_toml, bad)


# --- operator model, episodes ---------------------------------------------------------------
@SETTINGS
@given(st.sampled_from(list(OperatorParams.__dataclass_fields__)).filter(lambda f: f != "mode"),
       st.sampled_from(BAD_NUMBERS))  # fmt: skip
def test_operator_params_reject_bad_numbers(field, value) -> None:
    if (
        field in ("damping_ns_per_m", "force_gain", "tremor_amplitude_m", "noise_force_n")
        and value == 0
    ):
        return
    raises_vfix(OperatorParams, **{field: value})


@pytest.mark.parametrize(
    "position, t_s",
    [([0, 0], 0.0), ([math.nan, 0, 0], 0.0), ("abc", 0.0), (None, 0.0), ([0, 0, 0], -1.0),
     ([0, 0, 0], math.nan), ([0, 0, 0], "1"), ([0, 0, 0], None)],
)  # fmt: skip
def test_goals_reject_bad_values(position, t_s) -> None:
    raises_vfix(Goal, position, t_s)


def test_the_operator_rejects_bad_construction() -> None:
    ok = (OperatorParams(), [Goal([0, 0, 0], 1.0)], np.zeros(3))
    for params, goals, p0, seed in [
        (None, ok[1], ok[2], 0), (ok[0], [], ok[2], 0), (ok[0], [1, 2], ok[2], 0),
        (ok[0], [Goal([0, 0, 0], 2.0), Goal([0, 0, 0], 1.0)], ok[2], 0),
        (ok[0], ok[1], [math.nan] * 3, 0), (ok[0], ok[1], "tip", 0), (ok[0], ok[1], ok[2], -1),
        (ok[0], ok[1], ok[2], "seed"), (ok[0], ok[1], ok[2], 1.5),
    ]:  # fmt: skip
        raises_vfix(Operator, params, goals, p0, seed=seed)


@pytest.mark.parametrize(
    "scenario, controller, seed",
    [("missing.toml", "apf", None), (3, "apf", None), (None, "apf", None),
     ("SCENARIO", "teleport", None), ("SCENARIO", None, None), ("SCENARIO", "apf", -1),
     ("SCENARIO", "apf", "seven"), ("SCENARIO", "apf", 2.5)],
)  # fmt: skip
def test_run_episode_rejects_bad_arguments_before_running(tmp_path, scenario, controller, seed):
    if scenario == "SCENARIO":
        scenario = tmp_path / "base.toml"
        scenario.write_text(to_toml(BASE))
    raises_vfix(run_episode, scenario, controller, seed=seed)


# --- the CLI --------------------------------------------------------------------------------
def _cli_cases():
    return [
        ["run", "MISSING"], ["run", "DIR"], ["run", "GARBAGE"], ["run", "ABSURD"],
        ["run", "BASE", "--controller", "teleport"], ["run", "BASE", "--seed", "-1"],
        ["run", "BASE", "--seed", "abc"], ["run"],
        ["check", "BASE", "--golden", "MISSING"], ["check", "BASE", "--golden", "GARBAGE"],
        ["check", "BASE"], ["list", "robots"], ["list"], ["bench", "gpu"], ["bench"],
        ["mark", "--points", "-5"], ["mark", "--points", "3"], ["mark", "--noise", "nan"],
        ["mark", "--noise", "-1"], ["mark", "--merge-radius", "0"], ["mark", "--inflation", "0.5"],
        ["mark", "--inflation", "inf"], ["mark", "--seed", "-3"], ["mark", "--points", "many"],
        ["stress", "--episodes", "-1"], ["stress", "--workers", "0", "--json", "OUT"],
        ["view", "MISSING"], ["view", "DIR"], ["view", "GARBAGE"],
        ["view", "BASE", "--controller", "teleport"], ["view", "BASE", "--port", "x"],
        ["frobnicate"], [],
    ]  # fmt: skip


@pytest.mark.parametrize("argv", _cli_cases(), ids=lambda a: " ".join(a) or "<none>")
def test_every_command_answers_bad_arguments_with_exit_2_and_a_message(argv, tmp_path, capsys):
    files = {"MISSING": tmp_path / "missing.toml", "DIR": tmp_path, "OUT": tmp_path / "o.json"}
    files["GARBAGE"] = tmp_path / "garbage.toml"
    files["GARBAGE"].write_text("this is = not [valid")
    files["BASE"] = tmp_path / "base.toml"
    files["BASE"].write_text(to_toml(BASE))
    files["ABSURD"] = tmp_path / "absurd.toml"
    files["ABSURD"].write_text(to_toml(_edit("dt_s", -0.001)))
    argv = [str(files.get(a, a)) for a in argv]
    if argv[:1] == ["mark"]:
        argv += ["--out", str(tmp_path / "mark.png")]
    try:
        code = main(argv)
    except SystemExit as e:  # argparse: usage errors
        code = e.code
    err = capsys.readouterr().err
    assert code == 2
    assert "error" in err and "Traceback" not in err
    assert not (tmp_path / "mark.png").exists()
