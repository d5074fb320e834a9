"""A robot description file: URDF, the instrument's frames, the collision capsules.

The TOML file (see ``robots/panda_lap/robot.toml``) is the one declaration of collision
geometry; the Pinocchio model and the MuJoCo scene are both built from it.
"""

from __future__ import annotations

import os
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from vfix._numbers import finite_vector
from vfix._paths import shipped
from vfix.errors import RobotModelError
from vfix.robot.capsule import SHAFT_CAPSULE_NAME, CapsuleSpec

REPO_ROBOTS_DIR = shipped("robots")
#: The keys of a robot.toml, and of each of its ``[[capsules]]`` tables: any other is
#: refused (a misspelt key was silently ignored, its default taken).
TOML_KEYS = (
    "name", "urdf", "tip_frame", "shaft_base_frame", "home_q_rad", "trocar_in_base_m",
    "capsules",
)  # fmt: skip
CAPSULE_KEYS = ("name", "frame", "from_m", "to_m", "radius_m")
#: Largest capsule radius [m] and distance of a capsule's end from its frame [m]: an arm's
#: link is centimetres thick and a metre long; beyond these a value is mistyped (mm for m,
#: a lost exponent) and would reach the start check as a 300-digit number.
MAX_CAPSULE_RADIUS_M, MAX_CAPSULE_END_M = 1.0, 10.0


@dataclass(frozen=True)
class RobotDescription:
    """Everything vfix needs to know about an arm carrying a straight instrument.

    Attributes:
        name: Robot name.
        urdf_path: Path of the URDF (kinematics, joint limits).
        tip_frame: Frame at the instrument tip (z along the shaft, pointing out).
        shaft_base_frame: Frame at the shaft's proximal end, z along the shaft.
        capsules: Collision capsules; one of them named ``"shaft"``.
        home_q: Home configuration [rad] with the instrument through the trocar, or None.
        trocar_in_base: Trocar (RCM) point for ``home_q`` in the base frame [m], or None.
    """

    name: str
    urdf_path: Path
    tip_frame: str
    shaft_base_frame: str
    capsules: tuple[CapsuleSpec, ...]
    home_q: np.ndarray | None = None
    trocar_in_base: np.ndarray | None = field(default=None)

    def __post_init__(self) -> None:
        for label in ("name", "tip_frame", "shaft_base_frame"):
            value = getattr(self, label)
            if not (isinstance(value, str) and value):
                kind = "the robot's name" if label == "name" else "a URDF link or frame"
                raise RobotModelError(
                    f"robot description: {label} must be a non-empty string ({kind}), got {value!r}"
                )
            _refuse_control_characters(value, label)
        where = f"robot description {self.name!r}"
        if not isinstance(self.urdf_path, str | os.PathLike):
            raise RobotModelError(
                f"{where}: urdf_path must be the path of a URDF file, got {self.urdf_path!r}"
            )
        if not Path(self.urdf_path).is_file():
            raise RobotModelError(f"URDF not found: {self.urdf_path}")
        caps = self.capsules
        if not (isinstance(caps, tuple | list) and all(isinstance(c, CapsuleSpec) for c in caps)):
            raise RobotModelError(
                f"{where}: capsules must be a tuple of CapsuleSpec, one named "
                f"{SHAFT_CAPSULE_NAME!r} (a single capsule too: (capsule,)), got {caps!r}"
            )
        for i, c in enumerate(caps):
            _check_capsule(c, f"capsules[{i}]")
        names = [c.name for c in caps]
        if len(set(names)) != len(names):
            raise RobotModelError(f"capsule names must be unique, got {names}")
        if SHAFT_CAPSULE_NAME not in names:
            raise RobotModelError(
                f"one capsule must be named {SHAFT_CAPSULE_NAME!r} (the instrument shaft); "
                f"got {names}"
            )
        # Checked, not stored: the caller's arrays are kept as given.
        if self.home_q is not None:
            joint_positions(self.home_q, f"{where}: home_q")
        if self.trocar_in_base is not None:
            finite_vector(self.trocar_in_base, f"{where}: trocar_in_base", error=RobotModelError)

    @classmethod
    def from_toml(cls, path: str | Path) -> RobotDescription:
        """Load a description file; relative paths are relative to the file.

        Raises:
            RobotModelError: The file is missing or unreadable, not TOML, or a key is
                missing, unknown (:data:`TOML_KEYS`, :data:`CAPSULE_KEYS`) or has a bad
                value (named with the file).
        """
        try:
            path = Path(path)
            raw = tomllib.loads(path.read_text())
        except FileNotFoundError as e:
            raise RobotModelError(f"robot description not found: {path}") from e
        except tomllib.TOMLDecodeError as e:
            raise RobotModelError(f"{path}: not valid TOML: {e}") from e
        except (OSError, TypeError, ValueError) as e:  # a directory, not UTF-8, None, NUL
            hint = ""
            if isinstance(path, Path) and (path / "robot.toml").is_file():
                hint = f" (did you mean {path / 'robot.toml'}?)"
            raise RobotModelError(
                f"cannot read robot description {path}: {e}; give the path of a robot.toml "
                f"file (UTF-8 TOML){hint}"
            ) from e
        _refuse_unknown_keys(raw, TOML_KEYS, f"{path}:")
        tables = raw.get("capsules", [])
        if not (isinstance(tables, list) and all(isinstance(c, dict) for c in tables)):
            raise RobotModelError(
                f"{path}: capsules must be an array of tables ([[capsules]] sections, each "
                f"with keys {list(CAPSULE_KEYS)}), got {tables!r}"
            )
        for i, c in enumerate(tables):
            _refuse_unknown_keys(c, CAPSULE_KEYS, f"{path}: capsules[{i}] ({c.get('name')!r}):")
        # str() would take any TOML value, `name = 3` included, as a name.
        texts = [(raw, k, k) for k in ("name", "urdf", "tip_frame", "shaft_base_frame")]
        texts += [
            (c, k, f"capsules[{i}].{k}") for i, c in enumerate(tables) for k in ("name", "frame")
        ]
        for table, key, label in texts:
            if key in table and not isinstance(table[key], str):
                raise RobotModelError(
                    f"{path}: {label} must be a string, got {table[key]!r}; quote it"
                )
        home, trocar = raw.get("home_q_rad"), raw.get("trocar_in_base_m")
        if home is not None:
            home = joint_positions(home, f"{path}: home_q_rad")
        if trocar is not None:
            trocar = finite_vector(trocar, f"{path}: trocar_in_base_m", error=RobotModelError)
        try:
            capsules = tuple(
                CapsuleSpec(
                    name=str(c["name"]),
                    frame=str(c["frame"]),
                    p_from_in_frame=np.asarray(c["from_m"], dtype=float),
                    p_to_in_frame=np.asarray(c["to_m"], dtype=float),
                    radius=float(c["radius_m"]),
                )
                for c in tables
            )
            return cls(
                name=str(raw.get("name", path.stem)),
                urdf_path=(path.parent / raw["urdf"]).resolve(),
                tip_frame=str(raw["tip_frame"]),
                shaft_base_frame=str(raw["shaft_base_frame"]),
                capsules=capsules,
                home_q=home,
                trocar_in_base=trocar,
            )
        except KeyError as e:
            raise RobotModelError(f"{path}: missing key {e.args[0]!r}") from e
        except RobotModelError as e:
            raise RobotModelError(f"{path}: {e}") from e
        except (TypeError, ValueError) as e:
            raise RobotModelError(f"{path}: bad value: {e}") from e


def _refuse_control_characters(text: str, what: str) -> None:
    """RobotModelError naming ``what`` when ``text`` has a control character: MuJoCo's names
    end at a NUL, and the scene then failed to find the capsule with a bare KeyError.
    """
    if any(ch < " " or ch == "\x7f" for ch in text):
        raise RobotModelError(f"{what} {text!r} has a control character; use printable characters")


def _check_capsule(capsule: CapsuleSpec, where: str) -> None:
    """Refuse a capsule ``where`` (``capsules[i]``) with a control character in its name or
    frame, a radius beyond :data:`MAX_CAPSULE_RADIUS_M` or an end farther than
    :data:`MAX_CAPSULE_END_M` from its frame.
    """
    _refuse_control_characters(capsule.name, f"{where}.name")
    _refuse_control_characters(capsule.frame, f"{where}.frame")
    what = f"{where} ({capsule.name!r})"
    if capsule.radius > MAX_CAPSULE_RADIUS_M:
        raise RobotModelError(
            f"{what}: radius_m = {capsule.radius:.6g} is beyond {MAX_CAPSULE_RADIUS_M:g} m; "
            "robot.toml lengths are metres"
        )
    for key, end in (("from_m", capsule.p_from_in_frame), ("to_m", capsule.p_to_in_frame)):
        scale = float(np.abs(end).max())  # scaled: the norm of 1e300 overflows
        far = scale * float(np.linalg.norm(end / scale)) if scale > 0.0 else 0.0
        if far > MAX_CAPSULE_END_M:
            raise RobotModelError(
                f"{what}: {key} is {far:.6g} m from its frame, beyond {MAX_CAPSULE_END_M:g} "
                "m; robot.toml lengths are metres"
            )


def _refuse_unknown_keys(table: dict, allowed: tuple[str, ...], where: str) -> None:
    """RobotModelError naming ``where``, the first key of ``table`` not in ``allowed``
    and the allowed ones.
    """
    unknown = sorted(set(table) - set(allowed))
    if unknown:
        raise RobotModelError(
            f"{where} unknown key {unknown[0]!r}; the keys here are {list(allowed)} "
            "(see robots/panda_lap/robot.toml)"
        )


def joint_positions(value: object, what: str) -> np.ndarray:
    """``value`` as a new float array of finite joint positions, or RobotModelError naming
    ``what`` and the value. Its length is the URDF's business (:class:`RobotModel`).
    """
    try:
        q = np.array(value, dtype=float)
    except (TypeError, ValueError):
        q = np.empty(0)
    if q.ndim != 1 or q.size == 0 or not np.all(np.isfinite(q)):
        raise RobotModelError(
            f"{what} must be a list of finite joint positions, one per joint [rad] "
            f"([m] for a prismatic joint), got {value!r}"
        )
    return q


def panda_lap_description() -> RobotDescription:
    """The shipped 7-DOF Panda with a 0.40 m laparoscopic instrument."""
    return RobotDescription.from_toml(REPO_ROBOTS_DIR / "panda_lap" / "robot.toml")
