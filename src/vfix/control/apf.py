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
from vfix.control.breach_text import inside_fixture_text, joint_beyond_text, rcm_off_text
from vfix.control.constraints.joint_box import farthest_beyond
from vfix.control.controller import ControlDiagnostics, Controller, ControlOutput, ControlStatus
from vfix.control.rcm_tracking import RCMTracker, RCMTrackingParams
from vfix.distance import DistanceEngine
from vfix.errors import InvalidInputError
from vfix.fixtures import FixtureSet
from vfix.robot import RobotModel
from vfix.robot.rcm import shaft_inside_into

APF_MODES = ("repulsive", "repulsive+guiding")
AGGREGATIONS = ("closest", "sum")
#: Lateral distance of the shaft from the trocar [m] beyond which a cycle is
#: ``RECOVERING`` (as the QP filter's default ``rcm_fallback_max_m``).
APF_RCM_REPORT_M = 1e-3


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
    rendered), also with :math:`K_a = 0` where the joint command itself is unchanged, or
    the joint limits scaled the command down; ``RECOVERING`` while a joint is beyond its
    limit (within the input tolerance: it moves back on its limit damper) or the shaft is
    inside a fixture (one added onto it) or farther than :data:`APF_RCM_REPORT_M` off the
    trocar (the tracker's RCM rows move it back), the message naming which and how far.

    The paper's lever ratio :math:`k = |PQ|/|P_1Q|` is not continuous where the shaft is
    parallel to a fixture's face: every point of the face-facing stretch is equally
    close, and :math:`P_1` jumps between its ends on a tilt of a µrad (at the tip,
    :math:`k = 1`; at the face's edge, :math:`k > 1`), so :math:`|F_{tip}|` jumps with it
    (1.62 N against 1.26 N, 22 %, on a tilt of ±1 µrad in the fuzzer's scene) while
    :math:`d` changes by 0.3 µm. At the exactly parallel pose the tie is broken by the
    distance backend (the tracker and coal pick different ends: 1.62 N against
    1.36 N). This is the paper's law, kept as published.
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
        self._q_limits = np.ascontiguousarray(np.vstack([robot.q_lower, robot.q_upper]), float)
        self._d = np.full(1, math.inf)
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
        self._d = d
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
        scaled = track.scale < 1.0
        status = ControlStatus.CONSTRAINED if used or scaled else ControlStatus.OK
        # + 0.0: a scale of -0.0 (a bound of 0 over a negative command) reads "x0.000"
        message = f"scaled to joint limits (x{track.scale + 0.0:.3f})" if scaled else ""
        breach = self._breach_message(q, track.qdot, min_d, track.rcm_error_m)
        if breach:
            status = ControlStatus.RECOVERING
            message = "; ".join(filter(None, (message, breach)))
        diagnostics = ControlDiagnostics(
            active_constraints=len(used),
            min_distance_m=min_d,
            rcm_error_m=track.rcm_error_m,
            step_time_us=(time.perf_counter_ns() - t0) / 1e3,
            message=message,
        )
        return ControlOutput(track.qdot, f_tip, status, diagnostics)

    def _breach_message(self, q, qdot, min_d: float, rcm_error_m: float) -> str:
        """What is beyond its limit (the shaft off the trocar by more than
        :data:`APF_RCM_REPORT_M`, a joint beyond its limit, the shaft inside a fixture) and
        what happens about it; "" if nothing.
        """
        texts = []
        if rcm_error_m > APF_RCM_REPORT_M:
            texts.append(f"{rcm_off_text(rcm_error_m)}: moving it back")
        j, excess = farthest_beyond(q, qdot, 0.0, self._q_limits)
        if j >= 0:
            beyond = joint_beyond_text(j, excess, self._q_limits)
            texts.append(f"{beyond}: moving it back on its limit damper")
        if min_d < 0.0:
            name = self.engine.fixture_names[int(np.argmin(self._d))]
            trocar = self.trocar_in_base
            texts.append(inside_fixture_text(self.fixtures, name, -min_d, trocar, "the shaft"))
        return "; ".join(texts)

    def _reset_state(self, q: np.ndarray) -> None:
        # The tracker's witnesses of equally close features (a face and its edge) differ
        # by an ulp: without this a reset controller would not repeat a fresh one.
        self.engine.forget_tracking()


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
        if norm == math.inf:  # the squares overflowed (|v*| ~ 1e150 m/s): norm of f / max
            big = max(abs(f0), abs(f1), abs(f2))
            if big == math.inf:  # the infinite components give the direction
                f0 = math.copysign(1.0, f0) if abs(f0) == math.inf else 0.0
                f1 = math.copysign(1.0, f1) if abs(f1) == math.inf else 0.0
                f2 = math.copysign(1.0, f2) if abs(f2) == math.inf else 0.0
            else:
                f0, f1, f2 = f0 / big, f1 / big, f2 / big
            norm = math.sqrt(dot3(f0, f1, f2, f0, f1, f2))
        scale = max_force / norm
        g0, g1, g2 = f0 * scale, f1 * scale, f2 * scale
        while math.sqrt(dot3(g0, g1, g2, g0, g1, g2)) > max_force:  # rounding: an ulp over
            scale *= 1.0 - 2.0**-52
            g0, g1, g2 = f0 * scale, f1 * scale, f2 * scale
        f0, f1, f2 = g0, g1, g2
    f_tip[0], f_tip[1], f_tip[2] = f0, f1, f2
    return used, smallest
