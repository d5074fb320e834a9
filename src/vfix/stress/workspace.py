"""Where the instrument can go: the reach of the shipped arm through a (moved) trocar.

Through the trocar the tip of ``panda_lap`` reaches about 0.05-0.30 m below it (see
``scenarios/README.md``). Measured here, IK from the home configuration (shaft through
the trocar) reached every sampled tip goal 0.06-0.33 m from the trocar within 20 degrees
of straight down, 75-100 % of them at 30 degrees and 40-95 % at 40 degrees. So goals are
clipped to a 35-degree cone and then checked by IK (pulled toward the axis where IK
fails), and organs are kept inside a narrower one (30 degrees, 0.07-0.29 m) so that every
point of their surface can be marked.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from vfix.errors import VfixError
from vfix.robot import RobotModel, panda_lap_description, solve_tip_ik
from vfix.sim.operator import Goal, OperatorParams

#: Tip distance from the trocar [m] and angle from straight down [rad] of tip goals.
REACH_M = (0.06, 0.30)
REACH_CONE_RAD = math.radians(35.0)
#: The same for organs (their whole bounding sphere).
ORGAN_REACH_M = (0.07, 0.29)
ORGAN_CONE_RAD = math.radians(30.0)
#: Home: the tip this far straight below the trocar [m] (as the scenario loader does).
HOME_DEPTH_M = 0.18
_DOWN = np.array([0.0, 0.0, -1.0])


@functools.cache
def shipped_robot() -> RobotModel:
    """The ``panda_lap`` model, built once per process."""
    return RobotModel(panda_lap_description())


@dataclass(frozen=True)
class Workspace:
    """The arm at its start through one trocar.

    Attributes:
        robot: Kinematic model (shared; its state is changed by the methods).
        trocar: Trocar point [m]. home_q: Start configuration [rad]. tip0: Start tip [m].
        start_segments: (S, 2, 3) capsule axes at the start [m]; ``capsule_radii`` (S,) [m];
            ``capsule_names`` their names.
    """

    robot: RobotModel
    trocar: np.ndarray
    home_q: np.ndarray
    tip0: np.ndarray
    start_segments: np.ndarray
    capsule_radii: np.ndarray
    capsule_names: tuple[str, ...]

    @property
    def default_operator(self) -> OperatorParams:
        """The default hand and teleoperation parameters, ``OperatorParams()``."""
        return OperatorParams()

    @property
    def rest_goal(self) -> Goal:
        """Hold the tip where it starts: goal ``tip0`` at t = 0 s."""
        return Goal(self.tip0, 0.0)

    def _polar(self, p: np.ndarray) -> tuple[float, float]:
        v = p - self.trocar
        rho = float(np.linalg.norm(v))
        return rho, math.acos(max(-1.0, min(1.0, float(v @ _DOWN) / max(rho, 1e-12))))

    def sample_organ_center(self, rng: np.random.Generator) -> np.ndarray:
        """A point [m] drawn uniformly in angle and depth inside the organ cone."""
        rho = rng.uniform(0.10, ORGAN_REACH_M[1] - 0.01)
        theta = ORGAN_CONE_RAD * math.sqrt(rng.uniform())
        phi = rng.uniform(0.0, 2 * math.pi)
        s = math.sin(theta)
        return self.trocar + rho * np.array(
            [s * math.cos(phi), s * math.sin(phi), -math.cos(theta)]
        )

    def holds_sphere(self, center: np.ndarray, radius: float) -> bool:
        """Whether a sphere [m] lies inside the organ cone and shell."""
        rho, theta = self._polar(center)
        if not ORGAN_REACH_M[0] <= rho - radius and rho + radius <= ORGAN_REACH_M[1]:
            return False
        return theta + math.asin(min(1.0, radius / rho)) <= ORGAN_CONE_RAD

    def shaft_clearance(self, point: np.ndarray) -> float:
        """Distance [m] from ``point`` to the surface of the shaft at the start."""
        i = self.capsule_names.index("shaft")
        a, b = self.start_segments[i]
        u = np.clip((point - a) @ (b - a) / float((b - a) @ (b - a)), 0.0, 1.0)
        return float(np.linalg.norm(point - (a + u * (b - a)))) - float(self.capsule_radii[i])

    def clip(self, p: np.ndarray, cone_rad: float = REACH_CONE_RAD) -> np.ndarray:
        """``p`` [m] moved into the reach cone and shell (unchanged if inside)."""
        rho, theta = self._polar(p)
        v = (p - self.trocar) / max(rho, 1e-12)
        if theta > cone_rad:  # rotate toward straight down, in the plane of v and down
            side = v - (v @ _DOWN) * _DOWN
            side /= max(float(np.linalg.norm(side)), 1e-12)
            v = math.cos(cone_rad) * _DOWN + math.sin(cone_rad) * side
        return self.trocar + float(np.clip(rho, *REACH_M)) * v

    def reach(self, p: np.ndarray) -> np.ndarray:
        """The nearest goal to ``p`` [m] that IK reaches with the shaft through the trocar:
        clipped into the cone, then pulled toward its axis until IK converges.
        """
        cone = REACH_CONE_RAD
        for _ in range(4):
            goal = self.clip(p, cone)
            ik = solve_tip_ik(
                self.robot, goal, self.trocar, self.home_q, tolerance_m=1e-6, max_iterations=100
            )
            if ik.converged:
                return goal
            cone *= 0.6
        rho = float(np.clip(np.linalg.norm(p - self.trocar), *REACH_M))
        return self.trocar + rho * _DOWN  # straight down always converges


def workspace(trocar_offset_m: np.ndarray) -> Workspace:
    """The workspace with the trocar moved by ``trocar_offset_m`` [m] from the shipped one.

    Raises:
        VfixError: IK finds no home with the tip 0.18 m below the moved trocar.
    """
    robot = shipped_robot()
    desc = robot.description
    trocar = desc.trocar_in_base + np.asarray(trocar_offset_m, dtype=float)
    ik = solve_tip_ik(robot, trocar + HOME_DEPTH_M * _DOWN, trocar, desc.home_q, tolerance_m=1e-8)
    if not ik.converged:
        raise VfixError(f"no home configuration for the trocar at {trocar.tolist()} m")
    robot.update(ik.q)
    return Workspace(
        robot=robot,
        trocar=trocar,
        home_q=ik.q,
        tip0=robot.tip_position().copy(),
        start_segments=robot.capsule_segments().copy(),
        capsule_radii=robot.capsule_radii.copy(),
        capsule_names=tuple(robot.capsule_names),
    )
