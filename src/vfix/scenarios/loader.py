"""Read a scenario TOML file into a :class:`~vfix.scenarios.schema.Scenario`.

Every key is checked: an unknown key, a missing required key or a value of the wrong type
raises :class:`~vfix.errors.ScenarioError` naming the file, the key path (for example
``organs[2].radius_m``) and what was expected. The format is in ``scenarios/README.md``.
"""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Any

import numpy as np

from vfix._paths import shipped
from vfix.control.registry import CONTROLLER_NAMES, check_overrides
from vfix.errors import InvalidInputError, RobotModelError, ScenarioError, VfixError
from vfix.geometry import Shape, rotation_from_quaternion
from vfix.geometry.triangle_mesh import TriangleMesh
from vfix.robot import RobotDescription, RobotModel, panda_lap_description, solve_tip_ik
from vfix.scenarios.operator_spec import Goal, OperatorParams
from vfix.scenarios.organ_motion import OrganMotionDef
from vfix.scenarios.schema import FixtureDef, OperatorDef, OrganDef, Scenario, SimDef
from vfix.scenarios.shape_keys import SHAPE_CLASSES, SHAPE_KEYS
from vfix.scenarios.toml_table import NUMBER, TomlTable

#: The folder of the shipped scenario files (the checkout's, or the installed wheel's).
SCENARIO_DIR = shipped("scenarios")

_FIXTURE_KEYS = {
    "name": (str, None),
    "source": (str, "marking"),
    "organ": (str, None),
    "merge_radius_m": (NUMBER, 0.008),
    "inflation": (NUMBER, 1.15),
    "margin_m": (NUMBER, 0.0),
    "n_points": (int, 60),
    "n_key_positions": (int, 8),
    "key_positions_m": (list, None),
    "cluster_radius_m": (NUMBER, 0.002),
    "noise_m": (NUMBER, 0.0005),
    "min_coverage": (NUMBER, 0.9),
    "points_m": (list, None),
    "threshold": (NUMBER, 0.05),
    "max_pieces": (int, 32),
    "decomposition_seed": (int, 0),
}


def _mesh_shape(t: TomlTable, folder: Path, kwargs: dict[str, Any]) -> TriangleMesh:
    """``shape = "mesh"``: ``mesh_file`` (relative to the scenario) scaled by ``scale``."""
    path = folder / t.get("mesh_file", str, required=True)
    scale = t.positive("scale", 1.0)
    try:
        return TriangleMesh.from_file(path, scale=scale, **kwargs)
    except VfixError as e:
        raise ScenarioError(f"{t.file}: {t.key_path('mesh_file')}: {e}") from e


def _shape(t: TomlTable, folder: Path = Path()) -> Shape:
    kind = t.get("shape", str, required=True)
    if kind not in SHAPE_KEYS:
        raise t.error("shape", f"one of {sorted(SHAPE_KEYS)}", kind)
    kwargs: dict[str, Any] = {"center_in_base": t.array("center_m", (3,))}
    quat = t.array("quat_wxyz", (4,), default=np.array([1.0, 0, 0, 0]))
    if kind == "mesh":
        try:
            kwargs["R_base_shape"] = rotation_from_quaternion(quat)
        except InvalidInputError as e:
            raise ScenarioError(f"{t.file}: {t.where}: invalid mesh pose: {e}") from e
        return _mesh_shape(t, folder, kwargs)
    for key, arg in SHAPE_KEYS[kind].items():
        if key in ("radius_m", "half_length_m"):  # scalars; a capsule may be a sphere
            kwargs[arg] = t.positive(key, zero_ok=key == "half_length_m")
        else:
            kwargs[arg] = t.array(key, (None, 3) if kind == "convex_mesh" else (3,))
    try:
        kwargs["R_base_shape"] = rotation_from_quaternion(quat)
        return SHAPE_CLASSES[kind](**kwargs)
    except (InvalidInputError, ValueError) as e:
        raise ScenarioError(f"{t.file}: {t.where}: invalid {kind}: {e}") from e


def _organ(t: TomlTable, folder: Path) -> OrganDef:
    rgba = t.array("rgba", (4,), default=False)
    judge = {}
    if "judge_threshold" in t.data:
        judge["judge_threshold"] = t.positive("judge_threshold")
    if "judge_max_pieces" in t.data:
        judge["judge_max_pieces"] = t.get("judge_max_pieces", int)
    organ = OrganDef(
        name=t.get("name", str, required=True),
        shape=_shape(t, folder),
        protected=t.get("protected", bool, True),
        rgba=None if rgba is False else tuple(float(x) for x in rgba),
        motion=_motion(t.table("motion"), folder) if "motion" in t.data else None,
        **judge,
    )
    t.finish()
    return organ


def _motion(t: TomlTable, folder: Path) -> OrganMotionDef:
    """``[organs.motion]``: the keys of :class:`OrganMotionDef`; a trajectory's samples
    inline (``samples``) or in a CSV file (``samples_file``, relative to the scenario).
    """
    kwargs: dict[str, Any] = {"kind": t.get("kind", str, required=True)}
    for key in ("amplitude_m", "frequency_hz", "phase_rad", "angle_rad", "latency_s", "noise_m"):
        if key in t.data:
            kwargs[key] = t.get(key, NUMBER)
    for key in ("direction", "axis", "pivot_m"):
        if key in t.data:
            kwargs[key] = t.array(key, (3,))
    if "profile_power" in t.data:
        kwargs["profile_power"] = t.get("profile_power", int)
    if "samples" in t.data:
        kwargs["samples"] = t.array("samples", (None, 8))
    if "samples_file" in t.data:
        path = folder / t.get("samples_file", str)
        try:
            kwargs["samples"] = np.loadtxt(path, delimiter=",", ndmin=2, comments="#")
        except (OSError, ValueError) as e:
            raise t.error(
                "samples_file", "a readable CSV of t,x,y,z,qw,qx,qy,qz rows", str(path)
            ) from e
    t.finish()
    try:
        return OrganMotionDef(**kwargs)
    except ScenarioError as e:
        raise ScenarioError(f"{t.file}: {t.where}: {e}") from e


def _fixture(t: TomlTable, scheduled: bool) -> FixtureDef:
    kwargs: dict[str, Any] = {}
    for key, (kind, default) in _FIXTURE_KEYS.items():
        if kind is list:
            kwargs[key] = t.array(key, (None, 3), default=False)
            kwargs[key] = None if kwargs[key] is False else kwargs[key]
        elif kind is NUMBER:
            kwargs[key] = t.positive(key, default, zero_ok=key != "merge_radius_m")
        else:
            kwargs[key] = t.get(key, kind, default, required=key == "name")
    if kwargs["inflation"] < 1.0:
        raise t.error("inflation", "a factor >= 1 (paper: 1.1-1.2)", kwargs["inflation"])
    if kwargs["min_coverage"] > 1.0:
        raise t.error("min_coverage", "a fraction in [0, 1]", kwargs["min_coverage"])
    kwargs["t_s"] = t.positive("t_s", zero_ok=True) if scheduled else None
    if "split_radius_m" in t.data:
        kwargs["split_radius_m"] = t.positive("split_radius_m")
    if not 0.01 <= kwargs["threshold"] <= 1.0:
        raise t.error("threshold", "CoACD's concavity threshold in [0.01, 1]", kwargs["threshold"])
    if kwargs["max_pieces"] < 1 or kwargs["decomposition_seed"] < 0:
        raise t.error("max_pieces", "max_pieces >= 1 and decomposition_seed >= 0")
    t.finish()
    try:
        return FixtureDef(**kwargs)
    except ScenarioError as e:
        raise ScenarioError(f"{t.file}: {t.where}: {e}") from e


def _operator(t: TomlTable) -> OperatorDef:
    fields = OperatorParams.__dataclass_fields__
    kwargs = {k: t.get(k, str if k == "mode" else NUMBER) for k in fields if k in t.data}
    goals = []
    for g in t.tables("goals"):
        goals.append(Goal(g.array("position_m", (3,)), g.positive("t_s", zero_ok=True)))
        g.finish()
    if not goals:
        raise t.error("goals", "at least one [[operator.goals]] table")
    tolerance = t.positive("goal_tolerance_m", 0.005)
    t.finish()
    try:
        return OperatorDef(OperatorParams(**kwargs), tuple(goals), tolerance)
    except (InvalidInputError, ScenarioError) as e:
        raise ScenarioError(f"{t.file}: {t.where}: {e}") from e


def _sim(t: TomlTable) -> SimDef:
    kwargs: dict[str, Any] = {}
    for key, f in SimDef.__dataclass_fields__.items():
        if key in t.data:
            kind = {str: str, bool: bool, int: int}.get(type(f.default), NUMBER)
            kwargs[key] = t.get(key, kind)
    t.finish()
    try:
        return SimDef(**kwargs)
    except ScenarioError as e:
        raise ScenarioError(f"{t.file}: {e}") from e


def _robot(t: TomlTable, base: Path) -> tuple[RobotDescription, np.ndarray, np.ndarray]:
    ref = t.get("description", str, "panda_lap")
    try:
        if ref == "panda_lap":
            desc = panda_lap_description()
        else:
            desc = RobotDescription.from_toml(base / ref)
    except RobotModelError as e:
        raise ScenarioError(f"{t.file}: robot.description: {e}") from e
    default_trocar = desc.trocar_in_base if desc.trocar_in_base is not None else None
    trocar = t.array("trocar_in_base_m", (3,), default=default_trocar)
    if trocar is None:
        raise t.error("trocar_in_base_m", "the trocar point (the robot file has none)")
    home = t.array("home_q_rad", (None,), default=False)
    t.finish()
    if home is False:
        if desc.home_q is None:
            raise t.error("home_q_rad", "a start configuration (the robot file has none)")
        home = desc.home_q
        if not np.allclose(trocar, desc.trocar_in_base):
            # A moved trocar: put the tip 0.18 m straight below it, shaft through it.
            robot = RobotModel(desc)
            ik = solve_tip_ik(robot, trocar - [0, 0, 0.18], trocar, home, tolerance_m=1e-8)
            if not ik.converged:
                raise t.error("trocar_in_base_m", "a trocar the arm can reach", trocar.tolist())
            home = ik.q
    return desc, np.asarray(home, dtype=float), np.asarray(trocar, dtype=float)


def _controller(t: TomlTable) -> tuple[float, dict[str, dict[str, Any]]]:
    threshold = t.positive("threshold_m")
    overrides = {}
    for key, value in t.data.items():
        if key == "threshold_m":
            continue
        if not isinstance(value, dict):
            raise t.error(key, "a [controller.<name>] table of overrides", value)
        if key not in CONTROLLER_NAMES:
            raise t.error(key, f"a controller name, one of {list(CONTROLLER_NAMES)}")
        try:  # now, not when the episode starts
            check_overrides(key, value)
        except InvalidInputError as e:
            raise ScenarioError(f"{t.file}: {t.key_path(key)}: {e}") from e
        overrides[key] = dict(value)
    return threshold, overrides


def load_scenario(path: str | Path) -> Scenario:
    """Load and validate a scenario file, or a shipped scenario by name (``"paper_box"``).

    Raises:
        ScenarioError: Unreadable file, invalid TOML, unknown/missing key, bad value.
    """
    try:
        path = Path(path)
        if not path.exists() and not path.suffix and (SCENARIO_DIR / f"{path}.toml").is_file():
            path = SCENARIO_DIR / f"{path}.toml"
        text = path.read_text()
    except (OSError, TypeError, ValueError) as e:  # missing, a directory, not UTF-8, NUL
        raise ScenarioError(f"cannot read scenario {path}: {e}") from e
    return loads_scenario(text, source=path)


def loads_scenario(text: str, *, source: str | Path = "<string>") -> Scenario:
    """:func:`load_scenario` of TOML text; ``source`` names it in errors, is the base of a
    relative ``robot.description`` and its stem the default ``name``.
    """
    path = Path(source)
    if not isinstance(text, str):
        raise ScenarioError(f"{path}: scenario text must be a str, got {type(text).__name__}")
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise ScenarioError(f"{path}: not valid TOML: {e}") from e
    top = TomlTable(raw, "", str(path))
    description, home, trocar = _robot(top.table("robot"), path.parent)
    threshold, overrides = _controller(top.table("controller"))
    fixtures = [_fixture(f, False) for f in top.tables("fixtures")]
    fixtures += [_fixture(f, True) for f in top.tables("fixtures_added")]
    metrics = top.table("metrics")
    hysteresis = metrics.positive("oscillation_hysteresis_m", 0.001)
    metrics.finish()
    scenario = Scenario(
        name=top.get("name", str, path.stem),
        description=top.get("description", str, ""),
        seed=top.get("seed", int, 0),
        duration_s=top.positive("duration_s"),
        dt_s=top.positive("dt_s", 1e-3),
        robot=description,
        home_q=home,
        trocar_in_base=trocar,
        organs=tuple(_organ(o, path.parent) for o in top.tables("organs")),
        fixtures=tuple(fixtures),
        operator=_operator(top.table("operator")),
        threshold_m=threshold,
        controller_overrides=overrides,
        sim=_sim(top.table("sim")),
        oscillation_hysteresis_m=hysteresis,
        source_path=path,
    )
    top.finish()
    return scenario
