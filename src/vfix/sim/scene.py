"""The compiled MuJoCo scene: ids looked up by name, the cycle's two halves, readings.

What the scene holds and why (servos, no contacts, boxes as meshes, pre-allocated
fixtures) is in :mod:`vfix.sim.scene_spec`.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass

import mujoco
import numpy as np
from numba import njit

from vfix._bound_kernel import BoundKernels, bind_kernel, kernel_vector
from vfix.errors import SimulationError
from vfix.fixtures import FixtureMotion
from vfix.robot import RobotDescription
from vfix.scenarios.schema import OrganDef
from vfix.sim.mujoco_c import MUL_M, addresses, mul_m
from vfix.sim.scene_spec import (
    FIXTURE_RGBA,
    SceneConfig,
    build_spec,
    organ_geom_names,
    physics_substeps,
)

__all__ = ["OrganDef", "Scene", "SceneConfig"]


@njit(cache=True)
def _servo_targets(bound, qdot, dt):  # pragma: no cover  (compiled)
    """The servo step's inputs for ``qdot`` [rad/s] over ``dt`` [s] (:meth:`Scene.end_cycle`):
    the inertia feed-forward ``qfrc_applied = M (qdot - qdot_cmd) / dt`` (MuJoCo's C
    ``mj_mulM``), ``q_ref += qdot dt``, ``ctrl = (q_ref, qdot)``, ``qdot_cmd = qdot``.
    ``bound.args`` = (qdot_cmd, accel, q_ref, ctrl, qfrc_applied, mj_mulM addresses).
    """
    qdot_cmd, accel, q_ref, ctrl, qfrc_applied, (function, model, data) = bound.args
    n = qdot.size
    for i in range(n):
        accel[i] = (qdot[i] - qdot_cmd[i]) / dt
    mul_m(function, model, data, qfrc_applied, accel)
    for i in range(n):
        qdot_cmd[i] = qdot[i]
        q_ref[i] += qdot[i] * dt
        ctrl[i], ctrl[n + i] = q_ref[i], qdot[i]


@njit(cache=True)
def _rcm_error(bound):  # pragma: no cover  (compiled)
    """:meth:`Scene.rcm_error`; ``bound.args`` = (xpos, xmat, shaft body id, trocar)."""
    xpos, xmat, body, trocar = bound.args
    rx, ry, rz = trocar[0] - xpos[body, 0], trocar[1] - xpos[body, 1], trocar[2] - xpos[body, 2]
    ax, ay, az = xmat[body, 2], xmat[body, 5], xmat[body, 8]  # row-major: the axis is column 2
    along = rx * ax + ry * ay + rz * az
    # The lateral vector itself, not |r|^2 - along^2 (that cancels to ~1e-9 m of noise).
    lx, ly, lz = rx - along * ax, ry - along * ay, rz - along * az
    return math.sqrt(lx * lx + ly * ly + lz * lz)


@dataclass(frozen=True)
class SceneState:
    """Everything a scene's next cycle reads of its past (:meth:`Scene.state`).

    Attributes:
        data: A copy of MuJoCo's ``MjData`` (state, warm start and derived quantities).
        q_ref: The position servos' reference [rad], (nq,).
        qdot_cmd: The last commanded joint velocity [rad/s], (nq,).
    """

    data: mujoco.MjData
    q_ref: np.ndarray
    qdot_cmd: np.ndarray


class Scene(BoundKernels):
    """A compiled scene and the ids the simulation needs (looked up by name).

    Attributes:
        model, data: The MuJoCo model and its data.
        capsule_names: Robot capsule names in description order; ``capsule_geom_ids`` (S,).
        organ_geom_ids: Organ name -> geom id (a mesh organ's first piece);
            ``organ_piece_ids`` organ name -> all its geom ids; ``protected_names`` /
            ``protected_geom_ids`` (P,) the geoms the judge watches and their organs' names.
        fixture_geom_ids: Fixture name -> geom id (pre-allocated, see :meth:`show_fixture`).
        tip_body_id, shaft_body_id: Bodies of the tip and shaft-base frames.
        trocar_in_base: RCM point [m].
    """

    def __init__(self, description: RobotDescription, config: SceneConfig) -> None:
        self.description, self.config = description, config
        try:
            self.model = build_spec(description, config).compile()
        except SimulationError:  # the spec's own, naming the description: as it is
            raise
        except Exception as e:  # mujoco raises ValueError with the compiler's message
            raise SimulationError(f"MuJoCo could not compile the scene: {e}") from e
        self.data = mujoco.MjData(self.model)
        m = self.model
        self.capsule_names = tuple(c.name for c in description.capsules)
        self.capsule_geom_ids = np.array([m.geom(f"capsule/{n}").id for n in self.capsule_names])
        self.organ_piece_ids = {
            o.name: tuple(m.geom(g).id for g in organ_geom_names(o)) for o in config.organs
        }
        self.organ_geom_ids = {name: ids[0] for name, ids in self.organ_piece_ids.items()}
        # A mesh organ is several geoms (scene_spec): the judge watches each, by its organ's name.
        protected = [(o.name, i) for o in config.organs if o.protected
                     for i in self.organ_piece_ids[o.name]]  # fmt: skip
        self.protected_names = tuple(name for name, _ in protected)
        self.protected_geom_ids = np.array([i for _, i in protected], dtype=int)
        self.fixture_geom_ids = {f.name: m.geom(f"fixture/{f.name}").id for f in config.fixtures}
        self.tip_body_id = m.body(description.tip_frame).id
        self.shaft_body_id = m.body(description.shaft_base_frame).id
        self.trocar_in_base = np.asarray(config.trocar_in_base, dtype=float)
        self.nq = m.nq
        self._moving_organs = [
            (o.name, o.motion, m.body_mocapid[m.body(f"organ_body/{o.name}").id],
             np.array(o.shape.center_in_base, float), np.array(o.shape.R_base_shape, float))
            for o in config.organs if o.motion is not None
        ]  # fmt: skip
        self._moving_fixtures = [
            (organ, m.body_mocapid[m.body(f"fixture_body/{name}").id])
            for name, organ in config.fixture_organs
        ]
        self._quat = np.zeros(4)
        self.q_ref = np.zeros(m.nq)
        self._qdot_cmd = np.zeros(m.nq)  # last command [rad/s], for the inertia feed-forward
        self._accel_cmd = np.zeros(m.nq)
        self.kinematic = config.sim.actuation == "kinematic"
        self.substeps = physics_substeps(config.timestep_s)  # physics steps a cycle
        if m.nv != m.nq or m.nu != 2 * m.nq:
            raise SimulationError(
                f"the scene must have one dof and two servos (position, velocity) per joint; "
                f"it has nq={m.nq}, nv={m.nv}, nu={m.nu}"
            )
        self._bind()

    _bound_names = ("_rcm_error", "_servo_targets")

    def _bind(self) -> None:
        m, d = self.model, self.data  # d's arrays stay the same for the scene's life
        self._rcm_error = bind_kernel(
            _rcm_error, (d.xpos, d.xmat, self.shaft_body_id, self.trocar_in_base)
        )
        self._servo_targets = bind_kernel(
            _servo_targets,
            (self._qdot_cmd, self._accel_cmd, self.q_ref, d.ctrl, d.qfrc_applied,
             addresses(MUL_M, m, d)),
            self._accel_cmd, 1e-3,
        )  # fmt: skip

    def set_q(self, q: np.ndarray) -> None:
        """Place the arm at rest at ``q`` [rad] and reset the servo references."""
        self.data.qpos[:] = q
        self.data.qvel[:] = 0.0
        self.q_ref[:] = q
        self._qdot_cmd[:] = 0.0
        self.data.qfrc_applied[:] = 0.0
        self.data.ctrl[:] = np.concatenate([q, np.zeros(self.nq)])
        mujoco.mj_forward(self.model, self.data)

    @property
    def servo_memory(self) -> tuple[np.ndarray, np.ndarray]:
        """What the servo step remembers: the position reference [rad] and the last
        commanded velocity [rad/s], both (nq,) (copies). The commanded acceleration is
        not memory: each step writes it before it reads it.
        """
        return self.q_ref.copy(), self._qdot_cmd.copy()

    def state(self) -> SceneState:
        """A copy of the scene's state: :meth:`restore` puts this scene, or another built
        from the same model, back into it, and its cycles then run as this one's would.
        """
        return SceneState(copy.copy(self.data), *self.servo_memory)

    def restore(self, state: SceneState) -> None:
        """Put the scene into ``state`` (:meth:`state` of a scene of the same model), in
        place: the arrays the bound kernels read stay where they are.
        """
        d = state.data
        if d.nbuffer != self.data.nbuffer or d.qpos.shape != self.data.qpos.shape:
            raise SimulationError(
                "a scene's state restores only into a scene of the same model; build both "
                "from the same scenario and seed"
            )
        mujoco.mj_copyData(self.data, self.model, d)
        self.q_ref[:] = state.q_ref
        self._qdot_cmd[:] = state.qdot_cmd

    def begin_cycle(self) -> None:
        """Compute the kinematics of the current state (MuJoCo's ``mj_step1``): after it,
        ``data.qpos``, ``xpos`` and ``geom_xpos`` all describe the same instant.
        """
        if self.kinematic:
            mujoco.mj_kinematics(self.model, self.data)
        else:
            mujoco.mj_step1(self.model, self.data)

    def end_cycle(self, qdot: np.ndarray, dt: float) -> None:
        r"""Command joint velocities ``qdot`` [rad/s] and advance ``dt`` [s] (``mj_step2``).

        In servo mode ``dt`` must be the control period the scene was built for
        (``SceneConfig.timestep_s``); it runs :attr:`substeps` physics steps of
        :math:`h = dt / n` (:func:`~vfix.sim.scene_spec.physics_substeps`: one at 1 ms and
        below) with ``qdot`` held. Each step integrates the servo reference
        ``q_ref += qdot h``, the velocity servo gets ``qdot`` as feed-forward, and the
        inertia feed-forward :math:`M(q)(\dot q_k - \dot q_{k-1})/h` (joint torques, from
        the step's mass matrix, armature included; zero after a cycle's first step)
        supplies the commanded acceleration,
        as a drive's torque feed-forward does. Without it the PD lags a constant
        acceleration :math:`a` by :math:`M a / k_p`: at the rate limit that was ~1 mm at
        the trocar, seen by the judge as RCM error the filter never commanded.
        """
        if self.kinematic:
            self.data.qpos[:] += qdot * dt
            self.data.qvel[:] = qdot
            self.data.time += dt
            return
        qdot, n = kernel_vector(qdot, self.nq, "qdot"), self.substeps
        h = float(dt) / n
        self._servo_targets(qdot, h)
        mujoco.mj_step2(self.model, self.data)
        for _ in range(n - 1):  # the same qdot: no feed-forward after the first step
            mujoco.mj_step1(self.model, self.data)
            self._servo_targets(qdot, h)
            mujoco.mj_step2(self.model, self.data)

    def servo_to(self, q_target: np.ndarray) -> None:
        """One cycle toward the joint target ``q_target`` [rad] (used while marking)."""
        dt = self.config.timestep_s
        self.end_cycle((q_target - self.q_ref) / dt, dt)

    @property
    def has_moving_organs(self) -> bool:
        """Whether any organ moves (:meth:`move_organs` does something)."""
        return bool(self._moving_organs)

    def move_organs(self, t: float) -> dict[str, FixtureMotion]:
        """Put every moving organ, and the fixtures attached to it, where its motion has
        it at time ``t`` [s] (mocap bodies: the next kinematics places their geoms).
        A rest point x is at :math:`R x + t` (:class:`~vfix.fixtures.FixtureMotion`).

        Returns:
            Organ name -> its motion at ``t`` (each evaluated once).
        """
        d, motions = self.data, {}
        for name, motion, mocap, centre, R0 in self._moving_organs:
            motions[name] = now = motion.motion_at(t)
            d.mocap_pos[mocap] = now.rotation @ centre + now.translation_m
            mujoco.mju_mat2Quat(self._quat, (now.rotation @ R0).ravel())
            d.mocap_quat[mocap] = self._quat
        for organ, mocap in self._moving_fixtures:
            now = motions[organ]
            d.mocap_pos[mocap] = now.translation_m
            mujoco.mju_mat2Quat(self._quat, np.ascontiguousarray(now.rotation).ravel())
            d.mocap_quat[mocap] = self._quat
        return motions

    def tip_position(self) -> np.ndarray:
        """Tip position in the base frame from MuJoCo's last kinematics [m], (3,)."""
        return self.data.xpos[self.tip_body_id].copy()

    def rcm_error(self) -> float:
        """Lateral distance of the trocar from the shaft axis, from MuJoCo [m]."""
        return self._rcm_error()

    def show_fixture(self, name: str, visible: bool = True) -> None:
        """Make the pre-allocated fixture geom ``name`` visible (or hide it)."""
        try:
            gid = self.fixture_geom_ids[name]
        except KeyError as e:
            raise SimulationError(
                f"fixture {name!r} was not pre-allocated in the scene; "
                f"known: {sorted(self.fixture_geom_ids)}"
            ) from e
        self.model.geom_rgba[gid, 3] = FIXTURE_RGBA[3] if visible else 0.0
