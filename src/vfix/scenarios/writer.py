"""Write a :class:`~vfix.scenarios.Scenario` as a scenario TOML file.

The inverse of :func:`~vfix.scenarios.load_scenario` for scenarios built in code (the
stress campaign's random scenes), so any of them can be re-run with ``vfix run``. Floats
are written with Python's shortest round-trip ``repr`` and the home configuration is
written explicitly, so loading the text back gives the same numbers bit for bit; the
one exception is an organ's rotation, written as a quaternion (``quat_wxyz``) and turned
back into a matrix by the loader (~1e-16 apart). Load the text once and run the loaded
scenario when bit-identical replays matter (the stress campaign does).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from vfix.errors import InvalidInputError
from vfix.geometry import Shape, quaternion_from_rotation
from vfix.geometry.triangle_mesh import TriangleMesh
from vfix.scenarios.operator_spec import OperatorParams
from vfix.scenarios.organ_motion import OrganMotionDef
from vfix.scenarios.schema import FIXTURE_SOURCE_KEYS, FixtureDef, Scenario, SimDef
from vfix.scenarios.shape_keys import SHAPE_CLASSES, SHAPE_KEYS


def _value(x: Any) -> str:
    """One TOML value: bool, int, str, finite float, or a (nested) list of them."""
    if isinstance(x, bool | np.bool_):
        return "true" if x else "false"
    if isinstance(x, int | np.integer):
        return str(int(x))
    if isinstance(x, float | np.floating):
        if not math.isfinite(x):
            raise InvalidInputError(f"cannot write the non-finite number {x!r} to TOML")
        return repr(float(x))
    if isinstance(x, str):
        return '"' + x.replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n") + '"'
    if isinstance(x, np.ndarray | list | tuple):
        return "[" + ", ".join(_value(v) for v in (x.tolist() if hasattr(x, "tolist") else x)) + "]"
    raise InvalidInputError(f"cannot write a {type(x).__name__} to TOML: {x!r}")


def _table(header: str, items: dict[str, Any]) -> list[str]:
    lines = [header] if header else []
    lines += [f"{k} = {_value(v)}" for k, v in items.items() if v is not None]
    return lines + [""]


def _shape_keys(shape: Shape) -> dict[str, Any]:
    quat = quaternion_from_rotation(shape.R_base_shape)
    keys: dict[str, Any] = {"center_m": shape.center_in_base, "quat_wxyz": quat}
    for kind, cls in SHAPE_CLASSES.items():
        if isinstance(shape, cls):
            sizes = {key: getattr(shape, attr) for key, attr in SHAPE_KEYS[kind].items()}
            return {"shape": kind, **keys, **sizes}
    if isinstance(shape, TriangleMesh) and shape.source_file is not None:
        return {"shape": "mesh", **keys, "mesh_file": str(Path(shape.source_file).resolve()),
                "scale": shape.source_scale}  # fmt: skip
    raise InvalidInputError(f"cannot write a {type(shape).__name__} organ")


def _motion_keys(m: OrganMotionDef) -> dict[str, Any]:
    keys = {"kind": m.kind, "latency_s": m.latency_s, "noise_m": m.noise_m}
    if m.kind == "trajectory":
        return {**keys, "samples": m.samples}  # inline: the file need not travel along
    return {
        **keys, "direction": m.direction, "amplitude_m": m.amplitude_m,
        "frequency_hz": m.frequency_hz, "phase_rad": m.phase_rad,
        "profile_power": m.profile_power, "axis": m.axis, "angle_rad": m.angle_rad,
        "pivot_m": m.pivot_m,
    }  # fmt: skip


def _fixture_keys(f: FixtureDef) -> dict[str, Any]:
    """The fixture's keys: the common ones and those its source uses (the loader refuses
    another one that is not at its default).
    """
    keys = {"name": f.name, "source": f.source, "organ": f.organ}
    keys |= {k: getattr(f, k) for k in FIXTURE_SOURCE_KEYS[f.source]}
    return keys if f.t_s is None else {**keys, "t_s": f.t_s}


def scenario_to_toml(scenario: Scenario, *, robot_ref: str = "panda_lap") -> str:
    """The TOML text of ``scenario`` (format: ``scenarios/README.md``).

    Args:
        scenario: The scenario.
        robot_ref: What to write as ``robot.description``: ``"panda_lap"`` or the path of
            the scenario's ``robot.toml`` (relative to where the file will be written).

    Raises:
        InvalidInputError: A value TOML cannot hold (NaN, an unknown shape or type).
    """
    if not isinstance(scenario, Scenario):
        raise InvalidInputError(f"expected a Scenario, got {type(scenario).__name__}")
    s = scenario
    lines = [f"# Written by vfix.scenarios.writer from scenario {s.name!r}.", ""]
    lines += _table(
        "",
        {"name": s.name, "description": s.description, "seed": s.seed},
    )[:-1]
    lines += _table("", {"duration_s": s.duration_s, "dt_s": s.dt_s})
    lines += _table(
        "[robot]",
        {"description": robot_ref, "trocar_in_base_m": s.trocar_in_base, "home_q_rad": s.home_q},
    )
    lines += _table("[controller]", {"threshold_m": s.threshold_m})
    for name, overrides in sorted(s.controller_overrides.items()):
        lines += _table(f"[controller.{name}]", dict(sorted(overrides.items())))
    for organ in s.organs:
        keys = {"name": organ.name, **_shape_keys(organ.shape), "protected": organ.protected}
        if isinstance(organ.shape, TriangleMesh):
            keys |= {"judge_threshold": organ.judge_threshold,
                     "judge_max_pieces": organ.judge_max_pieces}  # fmt: skip
        lines += _table("[[organs]]", {**keys, "rgba": organ.rgba})
        if organ.motion is not None:
            lines += _table("[organs.motion]", _motion_keys(organ.motion))
    for f in s.fixtures:
        lines += _table("[[fixtures]]" if f.t_s is None else "[[fixtures_added]]", _fixture_keys(f))
    params = {k: getattr(s.operator.params, k) for k in OperatorParams.__dataclass_fields__}
    lines += _table("[operator]", {**params, "goal_tolerance_m": s.operator.goal_tolerance_m})
    for g in s.operator.goals:
        lines += _table("[[operator.goals]]", {"position_m": g.position_m, "t_s": g.t_s})
    lines += _table("[sim]", {k: getattr(s.sim, k) for k in SimDef.__dataclass_fields__})
    lines += _table("[metrics]", {"oscillation_hysteresis_m": s.oscillation_hysteresis_m})
    return "\n".join(lines)


def write_scenario(scenario: Scenario, path: str | Path, *, robot_ref: str = "panda_lap") -> Path:
    """Write :func:`scenario_to_toml` to ``path`` (folders created); returns the path.

    Raises:
        InvalidInputError: As :func:`scenario_to_toml`, or the file cannot be written.
    """
    text = scenario_to_toml(scenario, robot_ref=robot_ref)
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
    except OSError as e:
        raise InvalidInputError(f"cannot write the scenario to {path}: {e}") from e
    return path
