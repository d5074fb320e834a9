"""A robot description file: URDF, the instrument's frames, the collision capsules.

The TOML file (see ``robots/panda_lap/robot.toml``) is the one declaration of collision
geometry; the Pinocchio model and the MuJoCo scene are both built from it.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from vfix._paths import shipped
from vfix.errors import RobotModelError
from vfix.robot.capsule import SHAFT_CAPSULE_NAME, CapsuleSpec

REPO_ROBOTS_DIR = shipped("robots")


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
        if not Path(self.urdf_path).is_file():
            raise RobotModelError(f"URDF not found: {self.urdf_path}")
        names = [c.name for c in self.capsules]
        if len(set(names)) != len(names):
            raise RobotModelError(f"capsule names must be unique, got {names}")
        if SHAFT_CAPSULE_NAME not in names:
            raise RobotModelError(
                f"one capsule must be named {SHAFT_CAPSULE_NAME!r} (the instrument shaft); "
                f"got {names}"
            )

    @classmethod
    def from_toml(cls, path: str | Path) -> RobotDescription:
        """Load a description file; relative paths are relative to the file."""
        path = Path(path)
        try:
            raw = tomllib.loads(path.read_text())
        except FileNotFoundError as e:
            raise RobotModelError(f"robot description not found: {path}") from e
        except tomllib.TOMLDecodeError as e:
            raise RobotModelError(f"{path}: not valid TOML: {e}") from e
        try:
            capsules = tuple(
                CapsuleSpec(
                    name=str(c["name"]),
                    frame=str(c["frame"]),
                    p_from_in_frame=np.asarray(c["from_m"], dtype=float),
                    p_to_in_frame=np.asarray(c["to_m"], dtype=float),
                    radius=float(c["radius_m"]),
                )
                for c in raw.get("capsules", [])
            )
            home = raw.get("home_q_rad")
            trocar = raw.get("trocar_in_base_m")
            return cls(
                name=str(raw.get("name", path.stem)),
                urdf_path=(path.parent / raw["urdf"]).resolve(),
                tip_frame=str(raw["tip_frame"]),
                shaft_base_frame=str(raw["shaft_base_frame"]),
                capsules=capsules,
                home_q=None if home is None else np.asarray(home, dtype=float),
                trocar_in_base=None if trocar is None else np.asarray(trocar, dtype=float),
            )
        except KeyError as e:
            raise RobotModelError(f"{path}: missing key {e.args[0]!r}") from e
        except (TypeError, ValueError) as e:
            if isinstance(e, RobotModelError):
                raise
            raise RobotModelError(f"{path}: bad value: {e}") from e


def panda_lap_description() -> RobotDescription:
    """The shipped 7-DOF Panda with a 0.40 m laparoscopic instrument."""
    return RobotDescription.from_toml(REPO_ROBOTS_DIR / "panda_lap" / "robot.toml")
