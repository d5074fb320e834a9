"""Pinocchio model of an arm with a straight instrument: kinematics and Jacobians.

Call :meth:`RobotModel.update` once per control cycle; every query after it reads the
cached kinematics of that configuration, evaluated by :mod:`vfix.robot.chain_kinematics`
from Pinocchio's model (equal to Pinocchio's own to rounding, tested). The point and tip
Jacobians are LOCAL_WORLD_ALIGNED: they map joint velocities [rad/s] to velocities of
points expressed in the base frame [m/s]; :attr:`RobotModel.J_world` holds the joint
Jacobians in Pinocchio's WORLD convention (spatial velocity at the base origin).
"""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
from numba import njit

from vfix._bound_kernel import BoundKernels, bind_kernel, caller_array, kernel_array
from vfix._numbers import finite_vector
from vfix.errors import InvalidInputError, RobotModelError
from vfix.robot.capsule import SHAFT_CAPSULE_NAME, CapsuleSpec
from vfix.robot.chain_kinematics import ChainKinematics, chain_update
from vfix.robot.description import RobotDescription
from vfix.robot.instrument_checks import instrument_frames
from vfix.robot.point_rows import capsule_axes, normal_velocity_rows, tip_rows, warm_up
from vfix.robot.rcm import rcm_kernel, shaft_inside_into
from vfix.robot.urdf_checks import check_home, check_joints, check_urdf_xml

_IDENTITY = np.eye(3)
_F64 = np.dtype(np.float64)
_LAST_LINK = np.zeros(3, dtype=np.int64)

with warnings.catch_warnings():
    warnings.simplefilter("ignore", DeprecationWarning)  # pinocchio's hppfcl notice
    import pinocchio as pin


class RobotModel(BoundKernels):
    """Kinematics of one arm from a :class:`RobotDescription`.

    Attributes:
        description: The description it was built from.
        model: The ``pinocchio.Model``; ``data`` its ``pinocchio.Data``.
        nq: Number of joints.
        q_lower, q_upper: Joint position limits [rad]; ``v_max`` velocity limits [rad/s].
        capsule_radii: (S,) capsule radii [m], in ``description.capsules`` order.
        shaft_index: Index of the shaft capsule.
        tip_along_shaft_m: The tip's coordinate along the shaft base frame's z axis [m]
            (the shaft is rigid from that frame to the tip; negative: the tip on -z).
    """

    def __init__(self, description: RobotDescription) -> None:
        if not isinstance(description, RobotDescription):
            raise RobotModelError(
                f"RobotModel takes a RobotDescription, got {description!r}; for a robot.toml "
                "file use RobotModel.from_toml(path), for a URDF RobotModel.from_urdf(...)"
            )
        self.description = description
        check_urdf_xml(description.urdf_path)  # names what urdfdom only prints to stderr
        try:
            self.model = pin.buildModelFromUrdf(str(description.urdf_path))
        except Exception as e:  # pinocchio raises plain RuntimeError / ValueError
            raise RobotModelError(f"could not load URDF {description.urdf_path}: {e}") from e
        if self.model.nq != self.model.nv:
            others = [
                f"{name!r} ({joint.shortname()})"
                for name, joint in zip(self.model.names[1:], self.model.joints[1:], strict=True)
                if joint.nq != joint.nv
            ]
            raise RobotModelError(
                f"{description.urdf_path}: joints {', '.join(others)} have more coordinates "
                "than velocities; only revolute and prismatic joints with limits are supported "
                "(a continuous joint: make it revolute with a lower and upper limit)"
            )
        check_joints(self.model, description.urdf_path)
        if description.home_q is not None:
            check_home(description.home_q, self.model, description)
        self.data = self.model.createData()
        self.nq = int(self.model.nq)
        self._q_shape = (self.nq,)
        self.q_lower = np.array(self.model.lowerPositionLimit, dtype=float)
        self.q_upper = np.array(self.model.upperPositionLimit, dtype=float)
        self.v_max = np.array(self.model.velocityLimit, dtype=float)
        home = description.home_q
        q_check = np.zeros(self.nq) if home is None else np.asarray(home, dtype=float)
        frames = instrument_frames(self.model, description, q_check)  # links, rigid shaft
        self.tip_frame_id, self.shaft_frame_id = frames.tip, frames.shaft_base
        self.tip_along_shaft_m = frames.tip_along_shaft_m
        caps = description.capsules
        self.capsule_names = tuple(c.name for c in caps)
        self.capsule_frame_ids = frames.capsules
        self.capsule_radii = np.array([c.radius for c in caps])
        self._p_from = np.array([c.p_from_in_frame for c in caps])
        self._p_to = np.array([c.p_to_in_frame for c in caps])
        self.shaft_index = self.capsule_names.index(SHAFT_CAPSULE_NAME)
        s = len(caps)
        # Frames whose placements each cycle needs: the capsules', the tip, the shaft base.
        self._frames = tuple(
            dict.fromkeys((*self.capsule_frame_ids, self.tip_frame_id, self.shaft_frame_id))
        )
        slot = {f: i for i, f in enumerate(self._frames)}
        self._capsule_slot = np.array([slot[f] for f in self.capsule_frame_ids], dtype=np.int64)
        self._tip_slot, self._shaft_slot = slot[self.tip_frame_id], slot[self.shaft_frame_id]
        # support[k, j] = 1 where joint velocity j moves capsule k (its ancestors).
        self._capsule_support = np.array([self._support(f) for f in self.capsule_frame_ids])
        self._instrument_support = self._support(self.tip_frame_id)[None, :]
        self._H = np.zeros((len(self._frames), 4, 4))
        self._J_world = np.zeros((6, self.nq))
        self._segments = np.zeros((s, 2, 3))
        self._J_tip_v, self._roll_row = np.zeros((3, self.nq)), np.zeros(self.nq)
        H_shaft = self._H[self._shaft_slot]  # rcm()'s arguments, bound once
        # The shaft axis moves with the joints that move the shaft base frame (checked
        # above to be the tip's too).
        shaft_support = self._support(self.shaft_frame_id)
        self._shaft = (H_shaft[:3, :3], H_shaft[:3, 3], self._J_world, shaft_support)
        chain = ChainKinematics.from_model(self.model, self._frames)
        self._kinematics = (  # update_kinematics' arguments, bound once
            (chain.chain, chain.frames, chain.oMi, self._H, self._J_world),
            (self._capsule_slot, self._p_from, self._p_to, self._segments),
            (self._tip_slot, self._instrument_support[0], self._J_tip_v, self._roll_row),
        )
        warm_up()
        self._bind()  # compiles (or loads) the chain kernel now
        self.update(np.zeros(self.nq))
        # Arrays no one can write: `q = robot.home_q; q += dq` would move the home of every
        # controller's posture term with it, `robot.v_max *= 0.2` the limits of some
        # controllers and not of others (those that copied them when built).
        self.home_q = None if home is None else self.check_q(home).copy()
        for fixed in (self.home_q, self.q_lower, self.q_upper, self.v_max, self.capsule_radii):
            if fixed is not None:
                fixed.setflags(write=False)

    _bound_names = ("_update",)

    def _bind(self) -> None:
        self._update = bind_kernel(_update_bound, self._kinematics, np.zeros(self.nq))

    @classmethod
    def from_toml(cls, path: str | Path) -> RobotModel:
        """Build from a robot description TOML file.

        Raises:
            RobotModelError: The file or its URDF is bad (named with the file).
        """
        description = RobotDescription.from_toml(path)
        try:
            return cls(description)
        except RobotModelError as e:
            raise RobotModelError(f"{path}: {e}") from e

    @classmethod
    def from_urdf(
        cls,
        urdf_path: str | Path,
        *,
        tip_frame: str,
        shaft_base_frame: str,
        capsules: tuple[CapsuleSpec, ...],
        home_q: np.ndarray | None = None,
    ) -> RobotModel:
        """Build from any URDF with named tip and shaft frames and your own capsules."""
        try:
            urdf = Path(urdf_path)
            capsules = tuple(capsules)
        except TypeError as e:
            raise RobotModelError(
                f"from_urdf takes the path of a URDF file and a tuple of CapsuleSpec (one "
                f"named {SHAFT_CAPSULE_NAME!r}; a single capsule too: (capsule,)), got "
                f"urdf_path={urdf_path!r}, capsules={capsules!r}"
            ) from e
        return cls(
            RobotDescription(
                name=urdf.stem,
                urdf_path=urdf,
                tip_frame=tip_frame,
                shaft_base_frame=shaft_base_frame,
                capsules=capsules,
                home_q=home_q,
            )
        )

    def _support(self, frame_id: int) -> np.ndarray:
        mask = np.zeros(self.nq)
        for joint in self.model.supports[self.model.frames[frame_id].parentJoint]:
            if joint > 0:
                idx = self.model.joints[joint].idx_v
                mask[idx : idx + self.model.joints[joint].nv] = 1.0
        return mask

    def check_q(self, q: np.ndarray) -> np.ndarray:
        """Return ``q`` as a float array of shape (nq,), or raise InvalidInputError."""
        try:
            q = caller_array(q)
        except (TypeError, ValueError) as e:
            raise InvalidInputError(f"q must be {self.nq} joint angles [rad], got {q!r}") from e
        if q.shape != (self.nq,) or not np.all(np.isfinite(q)):
            raise InvalidInputError(
                f"q must be {self.nq} finite joint angles [rad], got shape {q.shape}"
            )
        return q

    def update(self, q: np.ndarray) -> None:
        """Compute placements and Jacobians of every frame vfix uses at ``q`` [rad].

        Raises:
            InvalidInputError: ``q`` is not nq finite joint angles (nothing is changed).
        """
        # The control loop's q passes as it is; anything else is checked and copied (a
        # wrong length would make the compiled chain read past the array).
        if (
            type(q) is not np.ndarray
            or q.dtype is not _F64
            or q.shape != self._q_shape
            or not q.flags.carray  # the bound kernel's argument type (vfix._bound_kernel)
        ):
            q = kernel_array(self.check_q(q))
        if not self._update(q):  # Pinocchio's model, compiled
            raise InvalidInputError(
                f"q must be {self.nq} finite joint angles [rad], got {q.tolist()}"
            )

    # --- queries on the last update -------------------------------------------------
    def tip_position(self) -> np.ndarray:
        """Instrument tip position in the base frame [m], (3,)."""
        return self._H[self._tip_slot, :3, 3].copy()

    def tip_rotation(self) -> np.ndarray:
        """Instrument tip orientation in the base frame, (3,3); column 2 along the shaft."""
        return self._H[self._tip_slot, :3, :3].copy()

    def shaft_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """Shaft base frame: (rotation (3,3), origin (3,) [m]) in the base frame."""
        H = self._H[self._shaft_slot]
        return H[:3, :3].copy(), H[:3, 3].copy()

    def capsule_segments(self) -> np.ndarray:
        """Capsule axes in the base frame [m], (S,2,3). A view: copy to keep it."""
        return self._segments

    def point_velocity_jacobian(self, p_in_base: np.ndarray) -> np.ndarray:
        r"""(3, nq) Jacobian of a point moving with the last link (the instrument) [m/s]:
        :math:`J_p = J_v + J_\omega \times p` (WORLD-convention joint Jacobians).
        """
        points = np.broadcast_to(finite_vector(p_in_base, "p_in_base"), (3, 3))
        return normal_velocity_rows(
            self._J_world,
            self._instrument_support,
            _LAST_LINK,
            points,
            _IDENTITY,
            np.empty((3, self.nq)),
        )

    def tip_jacobian(self) -> np.ndarray:
        """(6, nq) Jacobian of the tip: rows 0:3 linear [m/s], 3:6 angular [rad/s], both
        in the base frame (LOCAL_WORLD_ALIGNED).
        """
        return np.vstack([self._J_tip_v, self._J_world[3:]])

    @property
    def tip_linear_jacobian(self) -> np.ndarray:
        """(3, nq) linear rows of :meth:`tip_jacobian` [m/s per rad/s], of the last update
        (read-only use: overwritten by the next update).
        """
        return self._J_tip_v

    @property
    def tip_roll_row(self) -> np.ndarray:
        r"""(nq,) the tip's rotation rate about the shaft axis per joint velocity [rad/s per
        rad/s], :math:`z^T J_\omega`, of the last update (read-only use).
        """
        return self._roll_row

    def distance_rows(
        self, capsule_index: np.ndarray, p_in_base: np.ndarray, normal: np.ndarray
    ) -> np.ndarray:
        """Rows :math:`n^T J_p` (K, nq): the rate at which each witness point ``p_in_base``
        (K,3) [m], fixed to capsule ``capsule_index`` (K,), moves along the unit
        ``normal`` (K,3) [m/s per rad/s]; see :mod:`vfix.robot.point_rows`.
        """
        try:
            index = np.asarray(capsule_index)
            points = np.ascontiguousarray(p_in_base, dtype=float)
            normals = np.ascontiguousarray(normal, dtype=float)
        except (TypeError, ValueError) as e:
            raise InvalidInputError(f"distance_rows: {e}") from e
        k, n_caps = index.size, len(self.capsule_radii)
        if (
            index.ndim != 1
            or index.dtype.kind not in "iu"
            or not np.all((index >= 0) & (index < n_caps))
            or points.shape != (k, 3)
            or normals.shape != (k, 3)
            or not (np.all(np.isfinite(points)) and np.all(np.isfinite(normals)))
        ):
            raise InvalidInputError(
                f"distance_rows takes capsule indices (K,) in [0, {n_caps}) and finite points "
                f"and normals (K, 3); got {index.shape} {index.dtype}, {points.shape}, "
                f"{normals.shape}"
            )
        out = np.empty((k, self.nq))
        return normal_velocity_rows(
            self._J_world, self._capsule_support, index.astype(np.int64), points, normals, out
        )

    @property
    def kernel_args(self) -> tuple[tuple, tuple]:
        """The arguments of :func:`update_kinematics` after ``q``, and of
        :func:`~vfix.robot.rcm.rcm_kernel` before the trocar, bound once: for a caller
        that runs them inside its own compiled cycle (the QP filter's
        :func:`~vfix.control.qp_cycle.fixed_part`), where each array passed costs ~1000
        instructions. The buffers are this model's: they hold the last update.
        """
        return self._kinematics, self._shaft

    @property
    def tracking_args(self) -> tuple:
        """Buffers of the last update for a compiled tip-velocity tracker
        (:class:`~vfix.control.rcm_tracking.RCMTracker`): the tip's linear Jacobian
        (3, nq) [m/s per rad/s], its rotation (3, 3) (a view), the shaft's axis (2, 3) [m]
        and :func:`~vfix.robot.rcm.rcm_kernel`'s arguments before the trocar.
        """
        R_tip = self._H[self._tip_slot, :3, :3]
        return self._J_tip_v, R_tip, self._segments[self.shaft_index], self._shaft

    @property
    def J_world(self) -> np.ndarray:
        """(6, nq) joint Jacobians of the last update, WORLD convention (read-only use)."""
        return self._J_world

    @property
    def capsule_support(self) -> np.ndarray:
        """(S, nq) 0/1: which joints move each capsule."""
        return self._capsule_support

    def rcm(self, trocar_in_base: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """RCM error r (3,) [m] and its Jacobian (3, nq) for the trocar point, fresh
        arrays; see :mod:`vfix.robot.rcm`.
        """
        r, J_r = np.empty(3), np.empty((3, self.nq))
        rcm_kernel(*self._shaft, _point(trocar_in_base, "trocar_in_base"), r, J_r)
        return r, J_r

    def shaft_inside_segment(self, trocar_in_base: np.ndarray) -> np.ndarray:
        """The shaft axis from its point nearest the trocar to the tip [m], (2,3): the
        paper's instrument segment QP (Q the fulcrum, P the tip).
        """
        out = np.empty((2, 3))
        shaft_inside_into(
            self._segments[self.shaft_index], _point(trocar_in_base, "trocar_in_base"), out
        )
        return out


def _point(value: object, what: str) -> np.ndarray:
    """``value`` itself if a float64 (3,) array (the control loop's, checked once), else
    checked and copied (:func:`~vfix._numbers.finite_vector`).
    """
    if type(value) is np.ndarray and value.dtype is _F64 and value.shape == (3,):
        return value
    return finite_vector(value, what)


@njit(cache=True)
def update_kinematics(q, chain, capsules, tip):  # pragma: no cover  (compiled)
    """Frame placements, WORLD Jacobians, capsule axes and the tip's rows at ``q`` in one
    call (three calls and their Python cost ~3 µs a cycle); False, with nothing written,
    if ``q`` is not finite.
    """
    for x in q:
        if not np.isfinite(x):
            return False
    chain_update(q, *chain)
    capsule_axes(chain[3], *capsules)
    tip_slot, support, linear, roll = tip
    tip_rows(chain[3][tip_slot], chain[4], support, linear, roll)
    return True


@njit(cache=True)
def _update_bound(bound, q):  # pragma: no cover  (compiled)
    """:func:`update_kinematics` with its buffers bound (:mod:`vfix._bound_kernel`)."""
    return update_kinematics(q, *bound.args)
