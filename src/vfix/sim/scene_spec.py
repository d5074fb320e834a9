r"""The MuJoCo scene's specification: what goes in it, and its assembly with ``MjSpec``.

Built with ``mujoco.MjSpec`` from a :class:`~vfix.robot.RobotDescription`, so the capsules
MuJoCo measures are the ones declared in ``robot.toml`` (never copied by hand).

Choices, and why:

- **Actuation** ``"servo"``: per joint a position servo (``kp``) on an integrated reference
  ``q_ref`` plus a velocity servo (``kv``) on the commanded ``qdot``: the torque is
  :math:`k_p (q_{ref} - q) + k_v (\dot q_{cmd} - \dot q)`, a PD with velocity feed-forward,
  so a ramp is tracked without steady lag. Joints get an armature (rotor inertia), every
  body gravity compensation, and :meth:`~vfix.sim.scene.Scene.end_cycle` adds the inertia
  feed-forward :math:`M(q)\ddot q_{cmd}`, so the PD only corrects what the model
  misses (velocity-dependent forces, integration). ``"kinematic"``:
  ``qpos += qdot dt`` exactly (no dynamics), for testing a controller without tracking error.
- **No contact dynamics**: every geom has ``contype = conaffinity = 0`` and contacts are
  disabled. Organs are soft tissue to be *measured*, not obstacles that push the arm away;
  the judge (:mod:`vfix.sim.judge`) reports penetrations with ``mj_geomDistance``, which
  ignores contact bits.
- **Boxes are 8-vertex convex meshes**: MuJoCo's primitive capsule-box collider returned
  wrong signs on overlapping poses; the mesh is exact. Meshes are placed through a body at
  the shape's pose because MuJoCo re-centres mesh geoms.
- **Fixtures are pre-allocated**: a compiled model cannot gain a geom, so every fixture
  the episode will ever use (marked ones and those added mid-run) is compiled in from the
  start, invisible (alpha 0), and :meth:`Scene.show_fixture` makes it appear when the
  :class:`~vfix.fixtures.FixtureSet` gains it. They never collide and the judge measures
  them only for the fixture-distance log.
- **A non-convex organ is the union of a fine convex decomposition**: MuJoCo collides a
  mesh geom as its convex hull, so a C-shaped organ given as one mesh would be judged as
  the hull that fills its curve: a tip inside the curve, clear of the organ, would count
  as a collision, and a judge built that way would excuse fixtures that fill the curve
  too. A :class:`~vfix.geometry.TriangleMesh` organ is therefore one body with a geom
  ``organ/<name>/<k>`` per piece of its own CoACD decomposition
  (``OrganDef.judge_threshold``, 0.02 by default, no margin, no vertex decimation),
  independent of and finer than the fixtures' (0.05, decimated, inflated). CoACD's parts
  partition the solid and each piece is its part's hull, so the union contains the
  organ (up to CoACD's round-off, 4-5 µm measured): the judge misses no contact deeper
  than that, and it is conservative by the pieces' bulge out of the true surface (0.76-0.97
  mm on the shipped organs; both checked against the exact mesh distance,
  :meth:`~vfix.geometry.TriangleMesh.capsule_distance`, in ``tests/test_mesh_judge.py``).
  Contacts are counted per piece (a crossing at a seam of two pieces counts twice).
- The body wall is visual only: a translucent slab with a square hole and a cannula marker
  at the RCM point.
- **The URDF without its geometry**: MuJoCo gets the URDF's links, joints and inertials
  only (:func:`~vfix.robot.kinematic_urdf.kinematic_urdf`). The robot's collision
  geometry is ``robot.toml``'s capsules; a URDF's ``<collision>`` and ``<visual>``
  elements are dropped, since MuJoCo cannot open most robot descriptions' meshes
  (``package://`` paths, ASCII STL, ``.dae``: the scene failed to compile) and the scene
  draws the capsules the filter and judge use.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import mujoco
import numpy as np

from vfix.errors import SimulationError
from vfix.fixtures import Fixture
from vfix.fixtures.convex_decomposition import DecompositionSettings, decompose
from vfix.geometry.shapes import Box, Capsule, ConvexMesh, Ellipsoid, Sphere
from vfix.geometry.triangle_mesh import TriangleMesh
from vfix.robot import RobotDescription
from vfix.robot.kinematic_urdf import kinematic_urdf
from vfix.scenarios.schema import ACTUATIONS, OrganDef, SimDef

PROTECTED_RGBA = (0.35, 0.75, 0.35, 1.0)
FREE_RGBA = (0.85, 0.2, 0.2, 1.0)
FIXTURE_RGBA = (0.2, 0.5, 1.0, 0.3)
_BOX_CORNERS = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float)


@dataclass(frozen=True)
class SceneConfig:
    """Everything in the scene besides the robot.

    Attributes:
        organs: Organs with their poses (the MuJoCo geom of each is ``organ/<name>``;
            colour by default green when protected, red otherwise).
        trocar_in_base: RCM point [m], (3,).
        fixtures: Every fixture the episode may show (pre-allocated, hidden at start).
        fixture_organs: (fixture, organ) names of the fixtures attached to a moving organ
            (they move with it: a mocap body each).
        sim: The scenario's simulation settings; the scene reads its actuation
            (``"servo"`` or ``"kinematic"``, see the module docstring), servo gains
            ``kp_nm_per_rad``, ``kv_nms_per_rad`` (> 0 both), rotor inertia
            ``armature_kgm2`` added to every joint and ``body_wall`` (draw the abdominal
            wall and the cannula).
        timestep_s: Control period [s]: one :meth:`~vfix.sim.scene.Scene.end_cycle`. The
            physics steps it in :func:`physics_substeps` equal steps of at most
            :data:`MAX_PHYSICS_STEP_S` (one step at the shipped 1 ms).
        wall_half_size_m: Half side of the wall slab [m]; ``wall_hole_half_m`` of its hole.
        floor_z_m: Height of the table top [m].
        camera_lookat_m: Point the cameras look at [m] (default: 0.15 m below the trocar).
    """

    organs: tuple[OrganDef, ...]
    trocar_in_base: np.ndarray
    fixtures: tuple[Fixture, ...] = ()
    fixture_organs: tuple[tuple[str, str], ...] = ()
    sim: SimDef = field(default_factory=SimDef)
    timestep_s: float = 1e-3
    wall_half_size_m: float = 0.2
    wall_hole_half_m: float = 0.015
    floor_z_m: float = -0.02
    camera_lookat_m: np.ndarray | None = field(default=None)

    def __post_init__(self) -> None:
        if not isinstance(self.sim, SimDef):
            raise SimulationError(
                f"sim must be a vfix.scenarios.schema.SimDef, got {type(self.sim).__name__}"
            )
        if self.sim.actuation not in ACTUATIONS:
            raise SimulationError(
                f"actuation must be one of {ACTUATIONS}, got {self.sim.actuation!r}"
            )
        names = [o.name for o in self.organs] + [f.name for f in self.fixtures]
        if len(set(names)) != len(names):
            raise SimulationError(f"organ and fixture names must be unique, got {names}")
        positive = {
            "kp_nm_per_rad": self.sim.kp_nm_per_rad,
            "kv_nms_per_rad": self.sim.kv_nms_per_rad,
            "timestep_s": self.timestep_s,
            "wall_hole_half_m": self.wall_hole_half_m,
        }
        for label, value in positive.items():
            if not value > 0:
                raise SimulationError(f"{label} must be > 0, got {value!r}")


def _quat(R: np.ndarray) -> np.ndarray:
    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(R, dtype=float).ravel())
    return q


def _look_at(pos: np.ndarray, target: np.ndarray) -> np.ndarray:
    """Camera quaternion looking from ``pos`` at ``target`` with +z up (camera looks -z)."""
    z = pos - target
    z /= np.linalg.norm(z)
    x = np.cross([0.0, 0.0, 1.0], z)
    x /= np.linalg.norm(x)
    return _quat(np.column_stack([x, np.cross(z, x), z]))


def _no_contact(geom) -> None:
    geom.contype = 0
    geom.conaffinity = 0


def _add_mesh_geom(spec, body, name: str, vertices: np.ndarray, faces=None) -> object:
    mesh = spec.add_mesh()
    mesh.name = f"mesh/{name}"
    mesh.uservert = np.asarray(vertices, dtype=float).ravel()
    if faces is not None:
        mesh.userface = np.asarray(faces, dtype=np.int32).ravel()
    # Mass is irrelevant (static bodies); the shell rule avoids volume errors on thin hulls.
    mesh.inertia = mujoco.mjtMeshInertia.mjMESH_INERTIA_SHELL
    geom = body.add_geom()
    geom.name = name
    geom.type = mujoco.mjtGeom.mjGEOM_MESH
    geom.meshname = mesh.name
    return geom


def judge_pieces(organ: OrganDef) -> tuple[np.ndarray, ...]:
    """The convex pieces (vertices in the organ's frame [m]) MuJoCo holds for a mesh
    organ (module docstring), from the cache beside its mesh file when there.
    """
    mesh = organ.shape
    settings = DecompositionSettings(
        threshold=organ.judge_threshold, max_pieces=organ.judge_max_pieces,
        max_piece_vertices=256,
    )  # fmt: skip
    cache = () if mesh.source_file is None else (Path(mesh.source_file).parent / "cache",)
    return decompose(mesh, settings, cache_dirs=cache)


def organ_geom_names(organ: OrganDef) -> tuple[str, ...]:
    """The MuJoCo geom names of an organ: ``organ/<name>``, or one per judge piece."""
    if isinstance(organ.shape, TriangleMesh):
        return tuple(f"organ/{organ.name}/{k}" for k in range(len(judge_pieces(organ))))
    return (f"organ/{organ.name}",)


def _add_organ(spec, organ: OrganDef) -> None:
    s = organ.shape
    body = spec.worldbody.add_body()
    body.name = f"organ_body/{organ.name}"
    body.pos = s.center_in_base
    body.quat = _quat(s.R_base_shape)
    body.mocap = organ.motion is not None  # moved every step by Scene.move_organs
    name = f"organ/{organ.name}"
    if isinstance(s, Box):
        geom = _add_mesh_geom(spec, body, name, _BOX_CORNERS * s.half_extents)
    elif isinstance(s, ConvexMesh):
        geom = _add_mesh_geom(spec, body, name, s.vertices, s.hull.triangles)
    elif isinstance(s, TriangleMesh):
        for k, vertices in enumerate(judge_pieces(organ)):
            geom = _add_mesh_geom(spec, body, f"{name}/{k}", vertices)
            geom.rgba = organ.rgba or (PROTECTED_RGBA if organ.protected else FREE_RGBA)
            _no_contact(geom)
        return
    else:
        geom = body.add_geom()
        geom.name = name
        if isinstance(s, Sphere):
            geom.type, geom.size = mujoco.mjtGeom.mjGEOM_SPHERE, [s.radius, 0, 0]
        elif isinstance(s, Ellipsoid):
            geom.type, geom.size = mujoco.mjtGeom.mjGEOM_ELLIPSOID, s.radii
        elif isinstance(s, Capsule):
            geom.type = mujoco.mjtGeom.mjGEOM_CAPSULE
            geom.size = [s.radius, s.half_length, 0]
        else:
            raise SimulationError(f"organ {organ.name!r}: unsupported shape {type(s).__name__}")
    geom.rgba = organ.rgba or (PROTECTED_RGBA if organ.protected else FREE_RGBA)
    _no_contact(geom)


def _robot_body(spec, name: str, what: str, description: RobotDescription):
    """The body of the URDF link ``name``, or a SimulationError naming ``what`` and the
    links (a joint's name is a Pinocchio frame, no MuJoCo body).
    """
    body = spec.body(name)
    if body is None:
        links = [b.name for b in spec.bodies[1:]]
        raise SimulationError(
            f"robot description {description.name!r}: {what} {name!r} is not a link of "
            f"{description.urdf_path}; name one of {links}"
        )
    return body


def _add_robot(spec, description: RobotDescription, config: SceneConfig) -> None:
    for name, what in ((description.tip_frame, "tip_frame"),
                       (description.shaft_base_frame, "shaft_base_frame")):  # fmt: skip
        _robot_body(spec, name, what, description)  # Scene looks both up by name
    for c in description.capsules:
        geom = _robot_body(spec, c.frame, f"capsule {c.name!r}: frame", description).add_geom()
        geom.name = f"capsule/{c.name}"
        geom.type = mujoco.mjtGeom.mjGEOM_CAPSULE
        geom.fromto = np.concatenate([c.p_from_in_frame, c.p_to_in_frame])
        geom.size = [c.radius, 0, 0]
        geom.rgba = (0.75, 0.75, 0.8, 1.0) if c.name != "shaft" else (0.15, 0.15, 0.15, 1.0)
        _no_contact(geom)
    for body in spec.bodies[1:]:
        body.gravcomp = 1.0
    for joint in spec.joints:
        joint.armature = config.sim.armature_kgm2
    # Two servos per joint: ctrl[:nq] are position targets, ctrl[nq:] velocity targets.
    for kind in ("pos", "vel"):
        for joint in spec.joints:
            act = spec.add_actuator()
            act.name, act.target = f"{kind}/{joint.name}", joint.name
            act.trntype = mujoco.mjtTrn.mjTRN_JOINT
            if kind == "pos":
                act.set_to_position(kp=config.sim.kp_nm_per_rad)
            else:
                act.set_to_velocity(kv=config.sim.kv_nms_per_rad)


def _add_environment(spec, config: SceneConfig) -> None:
    world, t = spec.worldbody, np.asarray(config.trocar_in_base, dtype=float)
    floor = world.add_geom()
    floor.name, floor.type = "floor", mujoco.mjtGeom.mjGEOM_PLANE
    floor.size, floor.pos, floor.rgba = [2, 2, 0.05], [0, 0, config.floor_z_m], (0.55, 0.5, 0.45, 1)
    _no_contact(floor)
    pedestal = world.add_geom()  # visual only: the URDF's base link has no capsule
    pedestal.name, pedestal.type = "robot_pedestal", mujoco.mjtGeom.mjGEOM_CYLINDER
    pedestal.size = [0.08, (0.14 - config.floor_z_m) / 2, 0]
    pedestal.pos = [0.0, 0.0, (0.14 + config.floor_z_m) / 2]
    pedestal.rgba = (0.3, 0.3, 0.33, 1.0)
    _no_contact(pedestal)
    if config.sim.body_wall:
        a, h = config.wall_half_size_m, config.wall_hole_half_m
        w = (a - h) / 2  # four slabs frame a square hole of half-side h around the trocar
        for i, (dx, dy, sx, sy) in enumerate(
            [(h + w, 0, w, a), (-(h + w), 0, w, a), (0, h + w, h, w), (0, -(h + w), h, w)]
        ):
            g = world.add_geom()
            g.name, g.type = f"body_wall/{i}", mujoco.mjtGeom.mjGEOM_BOX
            g.pos, g.size, g.rgba = t + [dx, dy, 0], [sx, sy, 0.01], (0.95, 0.75, 0.65, 0.2)
            g.castshadow = False  # a shadow would darken the whole site in renders
            _no_contact(g)
        cannula = world.add_geom()
        cannula.name, cannula.type = "trocar", mujoco.mjtGeom.mjGEOM_CYLINDER
        cannula.pos, cannula.size, cannula.rgba = t, [0.008, 0.02, 0], (1.0, 0.55, 0.0, 0.6)
        _no_contact(cannula)
    site = world.add_site()
    site.name, site.pos, site.size, site.rgba = "rcm", t, [0.004, 0, 0], (1, 0.9, 0, 1)
    lookat = t - [0, 0, 0.15] if config.camera_lookat_m is None else config.camera_lookat_m
    lookat = np.asarray(lookat, dtype=float)
    overview_lookat = (lookat + [0.0, 0.0, 0.45]) / 2  # between the base and the site
    for name, target, offset in (
        ("overview", overview_lookat, [1.0, -1.5, 0.8]),
        ("site", lookat, [0.25, -0.35, 0.25]),
    ):
        cam = world.add_camera()
        cam.name, cam.pos = name, target + offset
        cam.quat = _look_at(target + np.asarray(offset), target)
    light = world.add_light()
    light.name, light.pos, light.dir = "top", [0.4, -0.3, 2.0], [0, 0.15, -1]
    light.type = mujoco.mjtLightType.mjLIGHT_DIRECTIONAL


def robot_spec(description: RobotDescription) -> mujoco.MjSpec:
    """The robot's URDF without its ``<collision>`` and ``<visual>`` elements (module
    docstring) as an uncompiled MuJoCo model that keeps what vfix adds: the fixed-joint
    tool frames stay bodies (``fusestatic``) and geoms without contacts stay
    (``discardvisual``: MuJoCo's URDF import drops them by default, and a user's URDF
    carries no ``<mujoco>`` tag that says otherwise).
    """
    urdf = description.urdf_path
    try:
        # From a string: with no mesh left, nothing is resolved against the URDF's folder.
        spec = mujoco.MjSpec.from_string(kinematic_urdf(urdf))
    except Exception as e:  # RobotModelError (not XML), mujoco's ValueError (its parser's)
        raise SimulationError(f"MuJoCo could not read {urdf}: {e}") from e
    spec.compiler.fusestatic = False
    spec.compiler.discardvisual = False
    return spec


#: Longest physics step [s]: the servo gains (``kp_nm_per_rad``, ``kv_nms_per_rad``) are
#: tuned for 1 ms. With one 10 ms step a cycle (dt_s = 0.01), one cycle's rate-limit step
#: of 0.15 rad/s asked the servos for kv 0.15 + kp 0.15 dt = 45 + 15 N m, beyond the
#: wrist joints' 12 N m actuator limit (the URDF's effort): MuJoCo clamps the joint force,
#: so the step was no longer the PD's implicit step, and the wrist missed its command by
#: up to 1.4 rad/s, in a 2-4 cycle oscillation (the arm off its commands: the QP filter's
#: rows no longer described the motion; the shaft 9-10 mm off the trocar and into a
#: fixture). At most 1 ms a step, every dt_s up to 0.01 held (fixture >= d_s, RCM
#: <= 0.1 mm) in the same scenes.
MAX_PHYSICS_STEP_S = 1e-3


def physics_substeps(period_s: float) -> int:
    """Physics steps per control period ``period_s`` [s] (> 0): the fewest equal steps of
    at most :data:`MAX_PHYSICS_STEP_S` (1 at 1 ms and below), to a relative 1e-9 so that
    e.g. 0.003 s is 3 steps, not 4.
    """
    return max(1, math.ceil(period_s / MAX_PHYSICS_STEP_S * (1.0 - 1e-9)))


def build_spec(description: RobotDescription, config: SceneConfig) -> mujoco.MjSpec:
    """The uncompiled scene: the URDF (:func:`robot_spec`), its capsules and servos, the
    environment, the organs and the fixtures.
    """
    spec = robot_spec(description)
    spec.option.timestep = config.timestep_s / physics_substeps(config.timestep_s)
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.option.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT
    spec.visual.global_.offwidth, spec.visual.global_.offheight = 1280, 960
    _add_robot(spec, description, config)
    _add_environment(spec, config)
    for organ in config.organs:
        _add_organ(spec, organ)
    holder = spec.worldbody.add_body()
    holder.name = "fixtures"  # at the base origin: fixture vertices are in the base frame
    attached = dict(config.fixture_organs)
    for fixture in config.fixtures:
        body = holder
        if fixture.name in attached:  # its rest frame is the base frame; the body moves it
            body = spec.worldbody.add_body()
            body.name, body.mocap = f"fixture_body/{fixture.name}", True
        geom = _add_mesh_geom(spec, body, f"fixture/{fixture.name}", fixture.vertices)
        geom.rgba = (*FIXTURE_RGBA[:3], 0.0)  # hidden until show_fixture
        geom.group = 1
        _no_contact(geom)
    return spec
