r"""The paper's controller: artificial potential field forces on the instrument, rendered
on the master, with the slave tracking the operator's command through the trocar.

Each cycle (Tang, Cao, Pan 2013, "Spatial motion constrained method design"):

1. the instrument inside the body, the segment :math:`QP` from the shaft point nearest
   the trocar to the tip (:meth:`RobotModel.shaft_inside_segment`), is queried against
   every fixture as a capsule of the shaft's radius :math:`r`, so every distance is to
   the shaft's surface. **A deviation from the paper**, which treats the instrument "as
   a line segment": the force law's :math:`d` is the paper's :math:`|P_1 S|` minus
   :math:`r` (4 mm on the shipped arm), :math:`d_{th}` acts from :math:`d_{th} + r` off
   the axis (1 cm -> 14 mm), and at equal axis distance the force is larger (8 mm off
   the axis, :math:`\lambda` = 6.25e-8 N·m³, :math:`d_{th}` = 1 cm: 0.586 N, against
   0.024 N for the paper's distance);
2. for the closest fixture (the paper), or every fixture within :math:`d_{th}`
   (``aggregation="sum"``), the repulsive force and, in mode ``"repulsive+guiding"``,
   the assistive guiding force act on :math:`P_1`
   (:mod:`vfix.control.apf_forces`); their tip equivalents :math:`F/k` are summed to
   :math:`F_{tip}`, saturated at ``max_force_n`` and returned as the master force;
3. the joints track :math:`v = v^* + K_a F_{tip}` with the RCM held
   (:class:`vfix.control.rcm_tracking.RCMTracker`). With the default
   :math:`K_a = 0` the slave follows the operator exactly and the forces act only
   through the operator's hand, as in the paper; :math:`K_a > 0` [m/(N·s)] adds an
   admittance so the slave itself yields to the forces (no master in the loop).

The guiding force needs the velocity of the tool end; the controller uses the operator's
commanded tip velocity :math:`v^*` (the slave follows it), which avoids an algebraic
loop with the admittance term.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
from numba import njit

from vfix._bound_kernel import bind_kernel, kernel_array, kernel_vector
from vfix._numbers import check_numbers
from vfix._numpy_dot import dot3
from vfix.control.apf_forces import (
    MIN_DISTANCE_M,
    MIN_LEVER_ARM_M,
    APFForces,
    pair_forces_into,
)
from vfix.control.controller import ControlDiagnostics, Controller, ControlOutput, ControlStatus
from vfix.control.rcm_tracking import RCMTracker, RCMTrackingParams
from vfix.distance import DistanceEngine
from vfix.errors import InvalidInputError
from vfix.fixtures import FixtureSet
from vfix.robot import RobotModel
from vfix.robot.rcm import shaft_inside_into

APF_MODES = ("repulsive", "repulsive+guiding")
AGGREGATIONS = ("closest", "sum")


@dataclass(frozen=True)
class APFParams:
    r"""Parameters of :class:`APFController`.

    Attributes:
        mode: ``"repulsive"`` or ``"repulsive+guiding"``.
        threshold_m: :math:`d_{th}`, distance below which forces act [m] (paper: 0.1 in
            the first experiment, 0.01 in the second), measured from the shaft's surface
            (the paper: from the instrument's segment, i.e. its axis).
        repulsive_gain: :math:`\lambda` [N·m³]; the default gives 3 N on :math:`P_1` at
            :math:`d = d_{th}/4`.
        guiding_gain: :math:`\gamma` [N·m·s] (used in mode ``"repulsive+guiding"``).
        aggregation: ``"closest"`` (the paper: the closest fixture's pair only) or
            ``"sum"`` (every fixture within :math:`d_{th}`).
        admittance_gain: :math:`K_a \ge 0` [m/(N·s)], the slave tracks
            :math:`v^* + K_a F_{tip}`.
        max_force_n: Saturation of :math:`|F_{tip}|` (the master's force range) [N].
        min_distance_m: Clamp of :math:`|D|` in the force law [m].
        min_lever_arm_m: Clamp of :math:`|P_1 Q|` in :math:`k` [m].
        tracking: Gains of the RCM-holding tip-velocity tracker.
    """

    mode: str = "repulsive"
    threshold_m: float = 0.02
    repulsive_gain: float = 5e-7
    guiding_gain: float = 2e-3
    aggregation: str = "closest"
    admittance_gain: float = 0.0
    max_force_n: float = 20.0
    min_distance_m: float = MIN_DISTANCE_M
    min_lever_arm_m: float = MIN_LEVER_ARM_M
    tracking: RCMTrackingParams = field(default_factory=RCMTrackingParams)

    def __post_init__(self) -> None:
        if self.mode not in APF_MODES:
            raise InvalidInputError(f"APFParams.mode must be one of {APF_MODES}, got {self.mode!r}")
        if self.aggregation not in AGGREGATIONS:
            raise InvalidInputError(
                f"APFParams.aggregation must be one of {AGGREGATIONS}, got {self.aggregation!r}"
            )
        check_numbers(
            self,
            "APFParams",
            positive=("threshold_m", "max_force_n", "min_distance_m", "min_lever_arm_m"),
            non_negative=("repulsive_gain", "guiding_gain", "admittance_gain"),
        )
        if self.min_distance_m >= self.threshold_m:
            raise InvalidInputError(
                f"APFParams.min_distance_m ({self.min_distance_m}) must be below threshold_m "
                f"({self.threshold_m})"
            )
        if not isinstance(self.tracking, RCMTrackingParams):
            raise InvalidInputError("APFParams.tracking must be an RCMTrackingParams")


class APFController(Controller):
    """Repulsive (+ guiding) potential-field forces and RCM-holding velocity tracking.

    Args:
        robot: Kinematic model.
        fixtures: Live fixture set (changes are picked up by the distance engine).
        trocar_in_base: Trocar point [m], (3,).
        params: Force law and tracking gains.
        distance_backend: :class:`~vfix.distance.DistanceEngine` backend name.

    Attributes:
        last_forces: The per-fixture :class:`APFForces` used in the last step (empty
            when no fixture is within :math:`d_{th}`).

    The status is ``CONSTRAINED`` whenever a fixture is within :math:`d_{th}` (a force is
    rendered), also with :math:`K_a = 0` where the joint command itself is unchanged.
    """

    name = "apf"
    params_type = APFParams
    params: APFParams

    def __init__(
        self,
        robot: RobotModel,
        fixtures: FixtureSet,
        trocar_in_base: np.ndarray,
        *,
        params: APFParams | None = None,
        distance_backend: str = "tracker",
    ) -> None:
        super().__init__(robot, fixtures, trocar_in_base, params)
        self.engine = DistanceEngine(fixtures, backend=distance_backend)
        self._radii = robot.capsule_radii[[robot.shaft_index]].copy()
        self._segment = np.zeros((1, 2, 3))
        self._shaft_segment = bind_kernel(
            _shaft_segment, (robot.tracking_args[2], self.trocar_in_base, self._segment[0])
        )
        self._tracker = RCMTracker(robot, self.params.tracking)
        self.last_forces: tuple[APFForces, ...] = ()
        self._bind_field(len(fixtures))

    def _bind_field(self, capacity: int) -> None:
        """Buffers for ``capacity`` fixtures' forces, and :func:`_field` bound to them."""
        p = self.params
        gamma = p.guiding_gain if p.mode == "repulsive+guiding" else 0.0
        settings = (p.aggregation == "closest", p.repulsive_gain, gamma, p.threshold_m,
                    p.min_distance_m, p.min_lever_arm_m, p.max_force_n)  # fmt: skip
        n = max(capacity, 1)
        self._pairs, self._forces, self._k = np.zeros(n, np.int64), np.zeros((n, 3, 3)), np.zeros(n)
        self._f_tip = np.zeros(3)
        self._field = bind_kernel(
            _field, (self._segment, settings, self._pairs, self._forces, self._k, self._f_tip),
            np.zeros(n), np.zeros((n, 3)), np.zeros((n, 3)), np.zeros(3),
        )  # fmt: skip

    def forces(self, v_tip_in_base: np.ndarray) -> tuple[np.ndarray, tuple[APFForces, ...], float]:
        """Master force [N] (3,), per-fixture forces and the minimum distance [m] at the
        configuration of the last ``robot.update``, for a tool-end velocity [m/s].
        """
        if len(self.fixtures) == 0:
            return np.zeros(3), (), math.inf
        self._shaft_segment()
        res = self.engine.query(self._segment, self._radii)
        d = kernel_array(res.distance[0])
        if d.size == 0:
            return np.zeros(3), (), math.inf
        if d.size > self._k.size:  # fixtures were added
            self._bind_field(d.size)
        normal, p1 = kernel_array(res.normal[0]), kernel_array(res.point_on_segment[0])
        v_tip = kernel_vector(v_tip_in_base, 3, "v_tip_in_base")
        n_used, min_d = self._field(d, normal, p1, v_tip)
        used = tuple(
            APFForces(*self._forces[i].copy(), float(self._k[i]), float(d[self._pairs[i]]))
            for i in range(n_used)
        )
        return self._f_tip.copy(), used, min_d

    def _step(self, q, v_des, dt, roll_rate, t0) -> ControlOutput:
        p = self.params
        self.robot.update(q)
        f_tip, used, min_d = self.forces(v_des)
        self.last_forces = used
        v_cmd = v_des + p.admittance_gain * f_tip if p.admittance_gain > 0.0 else v_des
        track = self._tracker.qdot(q, self.trocar_in_base, v_cmd, roll_rate, dt)
        status = ControlStatus.CONSTRAINED if used else ControlStatus.OK
        diagnostics = ControlDiagnostics(
            active_constraints=len(used),
            min_distance_m=min_d,
            rcm_error_m=track.rcm_error_m,
            step_time_us=(time.perf_counter_ns() - t0) / 1e3,
            message="" if track.scale >= 1.0 else f"scaled to joint limits (x{track.scale:.3f})",
        )
        return ControlOutput(track.qdot, f_tip, status, diagnostics)


@njit(cache=True)
def _shaft_segment(bound):  # pragma: no cover  (compiled)
    """The paper's segment QP (:meth:`RobotModel.shaft_inside_segment`) into ``out``;
    ``bound.args`` = (the robot's shaft axis, trocar, out).
    """
    axis, trocar, out = bound.args
    shaft_inside_into(axis, trocar, out)


@njit(cache=True)
def _field(bound, d, normal, p1, v_tip):  # pragma: no cover  (compiled)
    """Steps 2 of the module docstring on the query's distances ``d`` (M,), normals and
    closest points (M, 3): the forces of the closest pair (or of every pair within
    :math:`d_{th}`) into ``forces``/``k`` with their pair indices in ``pairs``, their
    saturated tip sum into ``f_tip``; returns (how many, the smallest distance). The
    smallest pair and distance as numpy's ``argmin``/``min`` (a NaN wins).
    ``bound.args`` = (segment (1, 2, 3), settings, pairs, forces, k, f_tip).
    """
    segment, settings, pairs, forces, k, f_tip = bound.args
    closest, lam, gamma, threshold, min_d, min_arm, max_force = settings
    best, smallest = 0, d[0]
    for m in range(1, d.size):
        if smallest != smallest:
            break
        if d[m] < smallest or d[m] != d[m]:
            best, smallest = m, d[m]
    used = 0
    for m in range(d.size):
        if (closest and m != best) or not d[m] <= threshold:  # also rejects NaN
            continue
        k[used] = pair_forces_into(d[m], normal[m], p1[m], segment[0, 1], segment[0, 0], v_tip,
                                   lam, gamma, threshold, min_d, min_arm, forces[used])  # fmt: skip
        pairs[used] = m
        used += 1
    f0 = f1 = f2 = 0.0
    for i in range(used):
        f0, f1, f2 = f0 + forces[i, 2, 0], f1 + forces[i, 2, 1], f2 + forces[i, 2, 2]
    norm = math.sqrt(dot3(f0, f1, f2, f0, f1, f2))
    if norm > max_force:  # the master saturates; keep the direction
        scale = max_force / norm
        f0, f1, f2 = f0 * scale, f1 * scale, f2 * scale
    f_tip[0], f_tip[1], f_tip[2] = f0, f1, f2
    return used, smallest
