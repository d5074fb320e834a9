r"""The same task, solved by placo's :class:`placo.KinematicsSolver` (a peer to compare).

placo loads the robot's own URDF (``robot.description.urdf_path``) into its own
Pinocchio model and solves, each cycle, for :math:`\Delta q = \dot q\,dt`:

* tip velocity: a soft ``PositionTask`` on the tip frame with target
  :math:`p_{tip} + v^* dt` (weight ``tracking_weight``);
* roll about the shaft: a soft ``OrientationTask`` on the tip frame masked to its local
  z axis, target :math:`R_{tip} R_z(\rho^* dt)` (weight ``roll_weight``);
* joint position limits and velocity limits: placo's own
  (``enable_joint_limits``, ``enable_velocity_limits`` with ``solver.dt``);
* fixtures: placo's ``AvoidSelfCollisionsKinematicsConstraint`` (hard). Its collision
  model is the robot's capsules (``coal.Capsule`` on their links) plus one
  ``coal.Convex`` per fixture on the universe joint, with one collision pair per
  (capsule, fixture). For pairs closer than ``activation_distance_m`` it adds
  :math:`d + n^T(J_B - J_A)\Delta q \ge d_s`; it is rebuilt when the FixtureSet changes;
* RCM: a hard ``JointSpaceHalfSpacesConstraint``
  :math:`|r_{0:2} + J_{r,0:2}\Delta q| \le b`, re-linearised each cycle from placo's own
  shaft-frame Jacobian (:func:`vfix.robot.rcm.rcm_error_and_jacobian`).

What placo cannot express (0.10.2), found by reading its API and trying:

* **No RCM task.** There is no "point on a body-fixed line stays at a world point"
  task or constraint. Tasks and constraints cannot be written in Python
  (``placo.Task`` and ``placo.KinematicsConstraint`` "cannot be instantiated from
  Python"), so the RCM enters only as externally computed linear half-spaces in joint
  space, hence only as a band (two inequalities per axis, no equality) that the solver
  does not centre. ``AxisAlignTask`` re-aimed at the trocar each cycle is the closest
  native substitute, but its Jacobian ignores the translation of the shaft: measured
  here, 11 mm of lateral RCM error on a 5 cm/s circle (soft, weight 100), and
  infeasible as a hard task. ``DistanceConstraint`` only bounds distances between
  frame origins (the trocar is no frame).
* **No world obstacles.** Collision avoidance exists only as *self*-collision between
  objects of the robot's collision model; fixtures become avoidable only by inserting
  them into that model as geometry on the universe joint (done here). One margin and
  one trigger for every pair; no velocity damper (the linearised distance may reach the
  margin in a single step); the constraint rebuilds coal's ``GeometryData`` for every
  pair at every solve, and a pair at exactly zero distance has no normal.
* **No feedback.** No master force and no report of which rows conflicted: an
  infeasible problem raises ``RuntimeError("QPError: ...")``; the controller then drops
  the RCM band (status ``RCM_RELAXED``), then holds (``HOLD_INFEASIBLE``). With the
  shaft off the trocar by more than :data:`PLACO_RCM_FALLBACK_MAX_M` (no band step can
  reach the trocar within the velocity limits) it first widens the band to a step back
  toward the trocar, then to the error as it is (``RCM_RELAXED``, the message saying how
  far); the dropped band is accepted while it does not make the error worse.
* **No small periods.** The step is solved as a position :math:`\Delta q`: a ``dt`` below
  :data:`PLACO_MIN_DT_S` is refused (``INVALID_INPUT``, a controlled stop).

The command :math:`\Delta q / dt` is held to the velocity limits by one common factor
(placo keeps them only to its solver's tolerance), which keeps its direction and the RCM
(the message says so when it acts).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import coal
import numpy as np
import pinocchio as pin
import placo

from vfix._numbers import check_numbers
from vfix.control._validate import capsule_indices, check_capsules, check_flag
from vfix.control.breach_text import inside_fixture_text, rcm_off_text
from vfix.control.constraints.braking import discrete_gain
from vfix.control.controller import ControlDiagnostics, Controller, ControlOutput, ControlStatus
from vfix.control.qp_fallbacks import lateral_error_after_m
from vfix.errors import ControllerError, InvalidInputError
from vfix.fixtures import FixtureSet
from vfix.robot import RobotModel
from vfix.robot.kinematic_urdf import kinematic_urdf
from vfix.robot.rcm import rcm_error_and_jacobian

_FBASE_Q, _FBASE_V = 7, 6  # placo always adds a floating base: (xyz, quaternion)


#: Predicted lateral RCM error [m] beyond which placo's dropped band is a stop instead (as
#: the QP filter's ``rcm_fallback_max_m``).
PLACO_RCM_FALLBACK_MAX_M = 1e-3
#: Smallest period placo is asked to solve for [s]. Its answer is a position step
#: :math:`\Delta q = \dot q\,dt` with a round-off of ~1e-16 rad; divided by dt that error
#: became the command: from dt = 1e-13 s (2 cm/s asked at the home pose) every joint ran at
#: its velocity limit in an unrelated direction, the shaft sliding through the trocar at
#: 3.3 m/s, while 3e-12 s was still exact. 1e-8 s keeps that error below 1e-7 of even a
#: 1 mrad/s command (the scenario files accept no dt below 1e-5 s).
PLACO_MIN_DT_S = 1e-8
#: Rate [1/s] at which a shaft off the trocar is asked back (the APF tracker's default).
RCM_RECOVERY_GAIN_PER_S = 50.0


@dataclass(frozen=True)
class PlacoParams:
    """Parameters of :class:`PlacoController`.

    Attributes:
        capsules: Capsules paired with every fixture; ``None``: all (whole arm).
        activation_distance_m: placo's ``self_collisions_trigger`` [m], > margin.
        safety_distance_m: placo's ``self_collisions_margin`` [m], >= 0.
        rcm_band_m: Half-width of the RCM band per shaft axis [m], > 0 (a box: the
            lateral distance from the trocar can reach √2 times it).
        tracking_weight: Weight of the tip position task, > 0.
        roll_weight: Weight of the roll task (0: no roll task), >= 0.
        compute_min_distance: Fill ``diagnostics.min_distance_m`` and
            ``active_constraints`` (one more coal pass over every pair, placo does not
            expose its own); without it they stay inf / 0 and the status is never
            ``CONSTRAINED``.
    """

    capsules: tuple[str, ...] | None = None
    activation_distance_m: float = 0.04
    safety_distance_m: float = 0.001
    rcm_band_m: float = 1e-6
    tracking_weight: float = 1.0
    roll_weight: float = 1e-3
    compute_min_distance: bool = True

    def __post_init__(self) -> None:
        check_numbers(
            self,
            "PlacoParams",
            positive=("activation_distance_m", "rcm_band_m", "tracking_weight"),
            non_negative=("safety_distance_m", "roll_weight"),
        )
        check_capsules(self.capsules, "PlacoParams")
        check_flag(self.compute_min_distance, "PlacoParams.compute_min_distance")
        if self.safety_distance_m >= self.activation_distance_m:
            raise InvalidInputError(
                "PlacoParams: safety_distance_m must be below activation_distance_m "
                f"({self.safety_distance_m} >= {self.activation_distance_m})"
            )


class PlacoController(Controller):
    """Tip-velocity tracking with RCM band and fixture avoidance in placo.

    Args:
        robot: Kinematic model (its URDF is loaded again by placo; capsules from it).
        fixtures: Live fixture set.
        trocar_in_base: Trocar point [m], (3,).
        params: Task weights and distances.
    """

    name = "placo"
    params_type = PlacoParams
    params: PlacoParams

    def __init__(
        self,
        robot: RobotModel,
        fixtures: FixtureSet,
        trocar_in_base: np.ndarray,
        *,
        params: PlacoParams | None = None,
    ) -> None:
        super().__init__(robot, fixtures, trocar_in_base, params)
        p = self.params
        caps = capsule_indices(robot.capsule_names, p.capsules)
        desc = robot.description
        try:
            # Its own meshes would be opened, and a URDF's package:// ones refused.
            self.placo_robot = placo.RobotWrapper(
                str(desc.urdf_path), placo.Flags.ignore_collisions, kinematic_urdf(desc.urdf_path)
            )
        except (RuntimeError, ValueError) as e:
            raise ControllerError(f"placo could not load {desc.urdf_path}: {e}") from e
        pr = self.placo_robot
        if pr.model.nq != robot.nq + _FBASE_Q:
            raise ControllerError(f"placo sees {pr.model.nq - _FBASE_Q} joints, vfix {robot.nq}")
        self._tip_frame, self._shaft_frame = desc.tip_frame, desc.shaft_base_frame
        self._capsule_ids = self._add_capsules([desc.capsules[i] for i in caps])
        self._capsule_names = [desc.capsules[i].name for i in caps]
        self._fixture_ids: list[int] = []
        self._fixture_version = -1

        s = self.solver = placo.KinematicsSolver(pr)
        s.mask_fbase(True)
        s.enable_joint_limits(True)
        s.enable_velocity_limits(True)
        self._tip_task = s.add_position_task(self._tip_frame, np.zeros(3))
        self._tip_task.configure("tip", "soft", p.tracking_weight)
        self._roll_task = None
        if p.roll_weight > 0:
            self._roll_task = s.add_orientation_task(self._tip_frame, np.eye(3))
            self._roll_task.configure("roll", "soft", p.roll_weight)
            self._roll_task.mask.set_axises("z", "local")
        self._rcm_A = np.zeros((4, pr.model.nq))
        self._rcm_b = np.ones(4)
        self._rcm = s.add_joint_space_half_spaces_constraint(self._rcm_A, self._rcm_b)
        self._rcm.configure("rcm", "hard")
        self._collisions = s.add_avoid_self_collisions_constraint()
        self._collisions.configure("fixtures", "hard")
        self._collisions.self_collisions_margin = p.safety_distance_m
        self._collisions.self_collisions_trigger = p.activation_distance_m
        self._joint_names = list(pr.joint_names())
        self._limits = np.array([pr.get_joint_limits(n) for n in self._joint_names])
        self._widened = False
        self._distances: list[float] = []

    # --- collision model ----------------------------------------------------------------
    def _add_capsules(self, specs) -> list[int]:
        pr, ids = self.placo_robot, []
        for c in specs:
            fid = pr.model.getFrameId(c.frame)
            frame = pr.model.frames[fid]
            axis = c.p_to_in_frame - c.p_from_in_frame
            length = float(np.linalg.norm(axis))
            # coal's capsule is centred on its frame, along z.
            R = pin.Quaternion.FromTwoVectors(np.array([0.0, 0.0, 1.0]), axis / length)
            local = pin.SE3(R.matrix(), (c.p_from_in_frame + c.p_to_in_frame) / 2)
            geom = pin.GeometryObject(
                f"capsule_{c.name}",
                frame.parentJoint,
                fid,
                frame.placement * local,
                coal.Capsule(c.radius, length),
            )
            ids.append(pr.collision_model.addGeometryObject(geom))
        return ids

    def _sync_fixtures(self) -> None:
        """Mirror the FixtureSet into placo's collision model when its version changed."""
        version, fixtures = self.fixtures.snapshot()
        if version == self._fixture_version:
            return
        cm = self.placo_robot.collision_model
        cm.removeAllCollisionPairs()
        for name in [cm.geometryObjects[i].name for i in self._fixture_ids]:
            cm.removeGeometryObject(name)
        self._fixture_ids = []
        self._fixture_names = [f.name for f in fixtures]
        for fixture in fixtures:
            points = coal.StdVec_Vec3s()
            for v in fixture.vertices:
                points.append(v)
            hull = coal.Convex.convexHull(points, True, None)
            geom = pin.GeometryObject(f"fixture_{fixture.name}", 0, 0, pin.SE3.Identity(), hull)
            self._fixture_ids.append(cm.addGeometryObject(geom))
        for i in self._capsule_ids:
            for j in self._fixture_ids:
                cm.addCollisionPair(pin.CollisionPair(i, j))
        self._fixture_version = version

    # --- step ---------------------------------------------------------------------------
    def _step(self, q, v_des, dt, roll_rate, t0) -> ControlOutput:
        pr, s = self.placo_robot, self.solver
        if dt < PLACO_MIN_DT_S:
            message = (
                f"dt = {dt:.3g} s is below the smallest period placo supports, "
                f"{PLACO_MIN_DT_S:g} s (its position step's round-off over dt would be the "
                "command): holding; step with a larger dt"
            )
            return self._hold(ControlStatus.INVALID_INPUT, message, t0)
        self._sync_fixtures()
        self._widen_limits(q)
        pr.state.q[_FBASE_Q:] = q
        pr.update_kinematics()
        s.dt = dt
        T_tip = pr.get_T_world_frame(self._tip_frame)
        self._tip_task.target_world = T_tip[:3, 3] + v_des * dt
        if self._roll_task is not None:
            c, sn = math.cos(roll_rate * dt), math.sin(roll_rate * dt)
            Rz = np.array([[c, -sn, 0.0], [sn, c, 0.0], [0.0, 0.0, 1.0]])
            self._roll_task.R_world_frame = T_tip[:3, :3] @ Rz
        r2 = self._rcm_rows(q)
        rows = self._rcm_A[:2, _FBASE_Q:].copy()  # J_r2, before the band may be dropped
        off = float(math.hypot(r2[0], r2[1]))
        status, message = ControlStatus.OK, ""
        dq = self._solve()
        if dq is None and off > PLACO_RCM_FALLBACK_MAX_M:
            dq = self._solve_off_trocar(q, r2, dt)
            status = ControlStatus.RCM_RELAXED
            message = "placo QP infeasible: RCM band widened around the shaft, fixtures kept"
        if dq is None:
            self._rcm_A[:] = 0.0  # 0 <= 1: the band is dropped, the fixtures kept
            self._rcm_b[:] = 1.0
            self._rcm.A, self._rcm.b = self._rcm_A, self._rcm_b
            status, dq = ControlStatus.RCM_RELAXED, self._solve()
            message = "placo QP infeasible: RCM band dropped, fixtures kept"
            if dq is not None:  # the shaft would leave the trocar: stop instead
                after = lateral_error_after_m(r2, rows @ dq[_FBASE_V:], 1.0)
                dq = dq if after <= PLACO_RCM_FALLBACK_MAX_M or after <= off else None
        min_d, n_active = self._min_distance()
        breach = self._breach_message(off, min_d)
        if dq is None:
            message = "; ".join(filter(None, ("placo QP infeasible: holding", breach)))
            out = self._hold(ControlStatus.HOLD_INFEASIBLE, message, t0)
            out.diagnostics.rcm_error_m, out.diagnostics.min_distance_m = off, min_d
            return out
        qdot = dq[_FBASE_V:] / dt
        # placo keeps its velocity limits to its solver's tolerance (commands up to 3e-7
        # beyond them under adversarial commands): one common factor holds the command to
        # them, keeping its direction and the RCM (a clip per joint would change both).
        over = float(np.max(np.abs(qdot) / self.robot.v_max))
        if over > 1.0:
            qdot *= 1.0 / over
            qdot = np.clip(qdot, -self.robot.v_max, self.robot.v_max)  # an ulp over, if any
            scaled = f"scaled to the velocity limits (x{1.0 / over:.9f})"
            message = "; ".join(filter(None, (message, scaled)))
            status = ControlStatus.CONSTRAINED if status is ControlStatus.OK else status
        if status is ControlStatus.OK and n_active:
            status = ControlStatus.CONSTRAINED
        if breach:
            message = "; ".join(filter(None, (message, breach)))
            if not status.is_fallback:
                status = ControlStatus.RECOVERING
        diagnostics = ControlDiagnostics(
            active_constraints=n_active,
            min_distance_m=min_d,
            rcm_error_m=off,
            step_time_us=(time.perf_counter_ns() - t0) / 1e3,
            conflicting_rows=("rcm_x", "rcm_y") if status is ControlStatus.RCM_RELAXED else (),
            message=message,
        )
        return ControlOutput(qdot, np.zeros(3), status, diagnostics)

    def _min_distance(self) -> tuple[float, int]:
        """(smallest capsule-fixture distance [m], pairs within the activation distance)
        from placo's collision model (inf, 0 without ``compute_min_distance``).
        """
        p = self.params
        if not (p.compute_min_distance and self._fixture_ids):
            self._distances = []
            return math.inf, 0
        self._distances = [x.min_distance for x in self.placo_robot.distances()]
        n_active = sum(d < p.activation_distance_m for d in self._distances)
        return min(self._distances), n_active

    def _breach_message(self, off: float, min_d: float) -> str:
        """The shaft off the trocar by ``off`` [m], more than
        :data:`PLACO_RCM_FALLBACK_MAX_M`, or a capsule inside a fixture (``min_d`` < 0 [m],
        one added onto the arm); "" if neither.
        """
        texts = []
        if off > PLACO_RCM_FALLBACK_MAX_M:
            texts.append(rcm_off_text(off))
        if min_d < 0.0:
            # the pairs are (capsule, fixture) in capsule-major order (_sync_fixtures)
            capsule, m = divmod(int(np.argmin(self._distances)), len(self._fixture_ids))
            name, part = self._fixture_names[m], f"capsule {self._capsule_names[capsule]!r}"
            texts.append(
                inside_fixture_text(self.fixtures, name, -min_d, self.trocar_in_base, part)
            )
        return "; ".join(texts)

    def _solve_off_trocar(self, q: np.ndarray, r2: np.ndarray, dt: float) -> np.ndarray | None:
        """With the shaft off the trocar no band around it is reachable in one step: a band
        a step back toward it (the tracker's correction rate), else around the error as it
        is (never worse); None if both are infeasible.
        """
        shrink = 1.0 - discrete_gain(RCM_RECOVERY_GAIN_PER_S, dt) * dt
        for factor in (shrink, 1.0):
            self._rcm_rows(q, np.maximum(np.abs(r2) * factor, self.params.rcm_band_m))
            if (dq := self._solve()) is not None:
                return dq
        return None

    def _widen_limits(self, q: np.ndarray) -> None:
        """Placo's joint limits are hard: a measured joint slightly beyond one (the base
        class accepts ``joint_limit_tolerance_rad``) made every problem infeasible and
        the arm held for good. Widen that limit to the measured value, so the solver may
        stay or move back, never farther out; restore it once inside.
        """
        lo, hi = self._limits[:, 0], self._limits[:, 1]
        outside = bool(np.any(q < lo) or np.any(q > hi))
        if not (outside or self._widened):
            return
        for j, name in enumerate(self._joint_names):
            self.placo_robot.set_joint_limits(name, min(lo[j], q[j]), max(hi[j], q[j]))
        self._widened = outside

    def _rcm_rows(self, q: np.ndarray, band: np.ndarray | None = None) -> np.ndarray:
        r"""Set the band :math:`-b \le r + J_r \Delta q \le b` as A (q + Δq) <= rhs (``band``:
        b per axis [m], (2,); None: ``rcm_band_m``); return the lateral RCM error
        :math:`r_{0:2}` [m].
        """
        pr = self.placo_robot
        T = pr.get_T_world_frame(self._shaft_frame)
        J = pr.frame_jacobian(self._shaft_frame, "local_world_aligned")[:, _FBASE_V:]
        r, J_r = rcm_error_and_jacobian(T[:3, :3], T[:3, 3], J, self.trocar_in_base)
        r2, Jr2 = r[:2], J_r[:2]
        band = self.params.rcm_band_m if band is None else band
        Jq = J_r[:2] @ q
        self._rcm_A[:2, _FBASE_Q:] = Jr2
        self._rcm_A[2:, _FBASE_Q:] = -Jr2
        self._rcm_b[:2] = band - r2 + Jq
        self._rcm_b[2:] = band + r2 - Jq
        self._rcm.A, self._rcm.b = self._rcm_A, self._rcm_b
        return r2

    def _solve(self) -> np.ndarray | None:
        try:
            dq = self.solver.solve(False)
        except RuntimeError:  # placo's QPError: infeasible
            return None
        return dq if np.all(np.isfinite(dq)) else None
