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
import pinocchio as pin

from vfix._paths import shipped
from vfix.control.registry import CONTROLLER_NAMES, check_overrides
from vfix.errors import InvalidInputError, RobotModelError, ScenarioError, VfixError
from vfix.geometry import Shape, rotation_from_quaternion
from vfix.geometry.triangle_mesh import TriangleMesh
from vfix.robot import RobotDescription, RobotModel, panda_lap_description, solve_tip_ik
from vfix.robot.urdf_checks import coordinate_names
from vfix.scenarios.bounds import (
    COACD_THRESHOLD,
    MAX_DISTANCE_BAND_M,
    MAX_GOAL_TIME_S,
    MAX_INFLATION,
    MAX_LATENCY_S,
    MAX_OFFSET_M,
    MAX_PIECES,
    MAX_POINTS,
    MAX_POSITION_M,
    MAX_SIZE_M,
    MIN_SIZE_M,
)
from vfix.scenarios.operator_spec import Goal, OperatorParams
from vfix.scenarios.organ_motion import MOTION_KINDS, OrganMotionDef
from vfix.scenarios.schema import (
    FIXTURE_SOURCE_KEYS,
    FixtureDef,
    OperatorDef,
    OrganDef,
    Scenario,
    SimDef,
)
from vfix.scenarios.shape_keys import SHAPE_CLASSES, SHAPE_KEYS
from vfix.scenarios.toml_table import NUMBER, TomlTable

#: The folder of the shipped scenario files (the checkout's, or the installed wheel's).
SCENARIO_DIR = shipped("scenarios")

#: Fixture keys: type, default and range (sizes and offsets [m], counts).
_FIXTURE_KEYS = {
    "name": (str, None, None),
    "source": (str, "marking", None),
    "organ": (str, None, None),
    "merge_radius_m": (NUMBER, 0.008, (0.0, MAX_SIZE_M)),
    "inflation": (NUMBER, 1.15, (1.0, MAX_INFLATION)),
    "margin_m": (NUMBER, 0.0, (0.0, MAX_OFFSET_M)),
    "n_points": (int, 60, (1, MAX_POINTS)),
    "n_key_positions": (int, 8, (4, MAX_POINTS)),  # marking needs 4 for a hull
    "key_positions_m": (list, None, (-MAX_POSITION_M, MAX_POSITION_M)),
    "cluster_radius_m": (NUMBER, 0.002, (0.0, MAX_OFFSET_M)),
    "noise_m": (NUMBER, 0.0005, (0.0, MAX_OFFSET_M)),
    "min_coverage": (NUMBER, 0.9, (0.0, 1.0)),
    "points_m": (list, None, (-MAX_POSITION_M, MAX_POSITION_M)),
    "threshold": (NUMBER, 0.05, COACD_THRESHOLD),
    "max_pieces": (int, 32, (1, MAX_PIECES)),
    "decomposition_seed": (int, 0, (0, 2**63 - 1)),
    "split_radius_m": (NUMBER, None, (0.0, MAX_SIZE_M)),
}


def _mesh_shape(t: TomlTable, folder: Path, kwargs: dict[str, Any]) -> TriangleMesh:
    """``shape = "mesh"``: ``mesh_file`` (relative to the scenario) scaled by ``scale``."""
    path = folder / t.get("mesh_file", str, required=True)
    scale = t.positive("scale", 1.0)
    try:
        mesh = TriangleMesh.from_file(path, scale=scale, **kwargs)
    except VfixError as e:
        raise ScenarioError(f"{t.file}: {t.key_path('mesh_file')}: {e}") from e
    _check_extent(t, "scale", mesh.vertices, "the scaled mesh (a file in mm: scale = 0.001)")
    return mesh


def _check_extent(t: TomlTable, key: str, vertices: np.ndarray, what: str) -> None:
    """Refuse vertices (shape frame) farther than :data:`MAX_SIZE_M` from the shape's
    origin or spanning less than :data:`MIN_SIZE_M` (half their bounding box), as the
    analytic shapes' sizes are bounded.
    """
    reach = float(np.linalg.norm(vertices, axis=1).max())
    half = float(np.ptp(vertices, axis=0).max()) / 2
    if not (reach <= MAX_SIZE_M and half >= MIN_SIZE_M):
        raise t.error(
            key,
            f"{what} within {MAX_SIZE_M:g} m of the shape's origin and at least "
            f"{MIN_SIZE_M:g} m across (half size); it reaches {reach:g} m, half size {half:g} m",
        )


def _shape(t: TomlTable, folder: Path = Path()) -> Shape:
    kind = t.get("shape", str, required=True)
    if kind not in SHAPE_KEYS:
        raise t.error("shape", f"one of {sorted(SHAPE_KEYS)}", kind)
    center = t.array("center_m", (3,), lo=-MAX_POSITION_M, hi=MAX_POSITION_M)
    kwargs: dict[str, Any] = {"center_in_base": center}
    quat = t.array("quat_wxyz", (4,), default=np.array([1.0, 0, 0, 0]))
    if kind == "mesh":
        try:
            kwargs["R_base_shape"] = rotation_from_quaternion(quat)
        except InvalidInputError as e:
            raise ScenarioError(f"{t.file}: {t.where}: invalid mesh pose: {e}") from e
        return _mesh_shape(t, folder, kwargs)
    for key, arg in SHAPE_KEYS[kind].items():
        if key in ("radius_m", "half_length_m"):  # scalars; a capsule may be a sphere
            size = t.positive(key, zero_ok=key == "half_length_m")
            kwargs[arg] = t.bounded(key, size, 0.0 if size == 0 else MIN_SIZE_M, MAX_SIZE_M, "m")
        elif kind == "convex_mesh":
            kwargs[arg] = t.array(key, (None, 3), lo=-MAX_SIZE_M, hi=MAX_SIZE_M)
            _check_extent(t, key, kwargs[arg], "vertices")
        else:
            kwargs[arg] = t.array(key, (3,), lo=MIN_SIZE_M, hi=MAX_SIZE_M)
    try:
        kwargs["R_base_shape"] = rotation_from_quaternion(quat)
        return SHAPE_CLASSES[kind](**kwargs)
    except (InvalidInputError, ValueError) as e:
        raise ScenarioError(f"{t.file}: {t.where}: invalid {kind}: {e}") from e


def _organ(t: TomlTable, folder: Path) -> OrganDef:
    rgba = t.array("rgba", (4,), default=False)
    shape = _shape(t, folder)
    judge = {}
    for key, read in (
        ("judge_threshold", lambda k: t.number(k, *COACD_THRESHOLD)),
        ("judge_max_pieces", lambda k: t.integer(k, 1, MAX_PIECES)),
    ):
        if key not in t.data:
            continue
        if not isinstance(shape, TriangleMesh):  # the judge sees other shapes exactly
            raise t.not_applicable(key, 'the judge decomposes shape = "mesh" organs only')
        judge[key] = read(key)
    organ = OrganDef(
        name=t.name("name"),
        shape=shape,
        protected=t.get("protected", bool, True),
        rgba=None if rgba is False else tuple(float(x) for x in rgba),
        motion=_motion(t.table("motion"), folder) if "motion" in t.data else None,
        **judge,
    )
    t.finish()
    return organ


#: The keys of a breathing or pulse motion; a trajectory has ``samples`` or
#: ``samples_file`` instead.
_PROFILE_KEYS = ("direction", "amplitude_m", "frequency_hz", "phase_rad", "profile_power",
                 "axis", "angle_rad", "pivot_m")  # fmt: skip


def _motion(t: TomlTable, folder: Path) -> OrganMotionDef:
    """``[organs.motion]``: the keys of :class:`OrganMotionDef`; a trajectory's samples
    inline (``samples``) or in a CSV file (``samples_file``, relative to the scenario).
    A key of the other kinds is refused (it would be ignored).
    """
    kind = t.get("kind", str, required=True)
    kwargs: dict[str, Any] = {"kind": kind}
    trajectory = kind == "trajectory"
    for key in (*_PROFILE_KEYS, "samples", "samples_file"):
        if key in t.data and trajectory != key.startswith("samples") and kind in MOTION_KINDS:
            raise t.not_applicable(key, f"kind = {kind!r} does not use it")
    if "samples" in t.data and "samples_file" in t.data:
        raise t.not_applicable("samples", "give the samples inline or in samples_file, not both")
    for key in ("amplitude_m", "frequency_hz", "phase_rad", "angle_rad", "latency_s", "noise_m"):
        if key in t.data:
            kwargs[key] = t.get(key, NUMBER)
    if "latency_s" in kwargs:
        t.bounded("latency_s", kwargs["latency_s"], 0.0, MAX_LATENCY_S, "s")
    for key in ("direction", "axis", "pivot_m"):
        if key in t.data:
            kwargs[key] = t.array(key, (3,))
    if "profile_power" in t.data:
        kwargs["profile_power"] = t.get("profile_power", int)
        if kind == "pulse" and kwargs["profile_power"] != 1:
            raise t.not_applicable("profile_power", "a pulse's profile power is always 1")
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
    return t.build(OrganMotionDef, **kwargs)


def _fixture(t: TomlTable, scheduled: bool) -> FixtureDef:
    kwargs: dict[str, Any] = {}
    for key, (kind, default, bounds) in _FIXTURE_KEYS.items():
        if key in ("name", "organ"):
            kwargs[key] = t.name(key) if key == "name" or key in t.data else t.get(key, str)
        elif key not in t.data and default is None:
            kwargs[key] = t.get(key, kind)
        elif kind is list:
            kwargs[key] = t.array(key, (None, 3), lo=bounds[0], hi=bounds[1])
        elif kind is NUMBER:
            zero_ok = key not in ("merge_radius_m", "split_radius_m")
            value = t.positive(key, default, zero_ok=zero_ok)
            kwargs[key] = t.bounded(key, value, *bounds, "m" if key.endswith("_m") else "")
        elif kind is int:
            kwargs[key] = t.integer(key, *bounds, default=default)
        else:
            kwargs[key] = t.get(key, kind, default)
    kwargs["t_s"] = t.positive("t_s", zero_ok=True) if scheduled else None
    uses = FIXTURE_SOURCE_KEYS.get(kwargs["source"], tuple(_FIXTURE_KEYS))
    for key, (_, default, bounds) in _FIXTURE_KEYS.items():
        # Files written by older versions list every key: one at its default is harmless.
        if bounds and key not in uses and key in t.data and not _same(kwargs[key], default):
            users = [s for s, keys in FIXTURE_SOURCE_KEYS.items() if key in keys]
            raise t.not_applicable(
                key, f"source = {kwargs['source']!r} does not use it (only source {users})"
            )
    return t.build(FixtureDef, **kwargs)


def _same(value: Any, default: Any) -> bool:
    """``value`` equals the key's ``default`` (None: the key has no default)."""
    return default is not None and value is not None and bool(np.all(value == default))


def _operator(t: TomlTable) -> OperatorDef:
    fields = OperatorParams.__dataclass_fields__
    kwargs = {k: t.get(k, str if k == "mode" else NUMBER) for k in fields if k in t.data}
    goals = []
    for g in t.tables("goals"):
        position = g.array("position_m", (3,), lo=-MAX_POSITION_M, hi=MAX_POSITION_M)
        t_s = g.bounded("t_s", g.positive("t_s", zero_ok=True), 0.0, MAX_GOAL_TIME_S, "s")
        goals.append(Goal(position, t_s))
        g.finish()
    if not goals:
        raise t.error("goals", "at least one [[operator.goals]] table")
    tolerance = t.positive("goal_tolerance_m", 0.005)
    params = t.build(OperatorParams, **kwargs)
    return t.build(OperatorDef, params=params, goals=tuple(goals), goal_tolerance_m=tolerance)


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
    bound = {"lo": -MAX_POSITION_M, "hi": MAX_POSITION_M}
    trocar = t.array("trocar_in_base_m", (3,), default=default_trocar, **bound)
    if trocar is None:
        raise t.error("trocar_in_base_m", "the trocar point (the robot file has none)")
    home = t.array("home_q_rad", (None,), default=False)
    t.finish()
    if home is not False:
        _check_home(t, desc, home)
    if home is False:
        if desc.home_q is None:
            raise t.error("home_q_rad", "a start configuration (the robot file has none)")
        home = desc.home_q
        if desc.trocar_in_base is None or not np.allclose(trocar, desc.trocar_in_base):
            # A moved trocar (or one the robot file's home_q is not for): put the tip
            # 0.18 m straight below it, shaft through it.
            try:
                robot = RobotModel(desc)  # the URDF's joints are checked here
            except RobotModelError as e:
                raise ScenarioError(f"{t.file}: robot.description: {e}") from e
            ik = solve_tip_ik(robot, trocar - [0, 0, 0.18], trocar, home, tolerance_m=1e-8)
            if not ik.converged:
                raise t.error("trocar_in_base_m", "a trocar the arm can reach", trocar.tolist())
            home = ik.q
    return desc, np.asarray(home, dtype=float), np.asarray(trocar, dtype=float)


def _check_home(t: TomlTable, desc: RobotDescription, home: np.ndarray) -> None:
    """``home_q_rad``: one position per joint of ``desc``'s URDF, each within the URDF's
    limits (as :func:`vfix.robot.urdf_checks.check_home` checks a robot file's home),
    read without building a :class:`RobotModel` (that costs ~1 s the first time in a
    process; Pinocchio's parse alone ~1 ms). Outside them MuJoCo resets the state and the
    start check blames another joint.
    """
    try:
        model = pin.buildModelFromUrdf(str(desc.urdf_path))
    except Exception as e:  # pinocchio raises plain RuntimeError / ValueError
        raise ScenarioError(f"{t.file}: robot.description: cannot load its URDF: {e}") from e
    if home.size != model.nq:
        expected = f"{model.nq} joint angles [rad], one per joint of the robot"
        raise t.error("home_q_rad", expected, home.tolist())
    lower, upper = model.lowerPositionLimit, model.upperPositionLimit
    for i, name in enumerate(coordinate_names(model)):
        if not lower[i] <= home[i] <= upper[i]:
            raise t.error(
                "home_q_rad",
                f"joint positions within the URDF's limits ({desc.urdf_path}); joint "
                f"{i + 1} ({name!r}) is at {home[i]:g}, outside [{lower[i]:g}, {upper[i]:g}]",
            )


def _controller(t: TomlTable) -> tuple[float, dict[str, dict[str, Any]]]:
    threshold = t.positive("threshold_m")
    if threshold > MAX_DISTANCE_BAND_M:
        raise t.error("threshold_m", f"a number in (0, {MAX_DISTANCE_BAND_M:g}] [m]", threshold)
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
        name=top.name("name", path.stem),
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
