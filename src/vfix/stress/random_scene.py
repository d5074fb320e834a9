"""Random scenes for the stress campaign: organs, fixtures, trocar, all from one seed.

Each scene (all positions in the robot base frame, the shipped ``panda_lap`` robot):

* the trocar at (0.45, 0, 0.30) jittered by up to :data:`TROCAR_JITTER_M`, the home
  configuration by IK with the tip 0.18 m straight below it (the loader's rule);
* 1-5 fixtures, each marked on its own protected organ (box, sphere, ellipsoid,
  capsule or convex mesh, 1-3 cm, random orientation) placed inside the instrument's
  reach (0.10-0.28 m below and around the trocar, see :mod:`vfix.stress.workspace`),
  marked with random noise (0-1 mm) and inflation (1.1-1.2); boxes at their 8 corners,
  convex meshes at their vertices, curved organs at 24 key positions with a 3 mm margin
  (what covers them, see ``scenarios/README.md``);
* with probability :data:`ARM_OBSTACLE_PROBABILITY` one of them instead is an obstacle
  outside the patient 2-6 cm from a link of the arm (a second arm, like
  ``arm_links.toml``), its fixture from surface samples: only whole-arm constraints
  avoid it;
* the adversarial operator of :mod:`vfix.stress.adversary`.

A scene is rejected and drawn again (same generator, so still a function of the seed)
when an organ overlaps another, the arm's start pose comes closer than
:data:`START_CLEARANCE_M` to any fixture (starting inside a fixture would be the
generator's fault, not the controller's), or a fixture covers less than
:data:`MIN_COVERAGE` of its organ (marking gone wrong). Each fixture's coverage of its
organ (the paper's requirement that a fixture cover its organ) is measured and reported:
a collision with an organ its fixture does not fully cover is the fixture's fault.
"""

from __future__ import annotations

import dataclasses
import logging
from dataclasses import dataclass

import numpy as np

from vfix.distance import DistanceEngine
from vfix.errors import InvalidInputError, VfixError
from vfix.fixtures import Fixture, FixtureSet, coverage
from vfix.fixtures.marking import spread_key_positions, within_reach
from vfix.geometry.shapes import Box, Capsule, ConvexMesh, Ellipsoid, Shape, Sphere
from vfix.geometry.shapes import rotation_from_quaternion as rotation
from vfix.scenarios.organ_motion import OrganMotionDef
from vfix.scenarios.schema import FixtureDef, OperatorDef, OrganDef, Scenario, SimDef
from vfix.sim.fixture_build import build_fixture, fixture_seed
from vfix.stress.adversary import adversarial_operator
from vfix.stress.workspace import Workspace, workspace

TROCAR_JITTER_M = np.array([0.02, 0.02, 0.01])
START_CLEARANCE_M = 0.008
#: A scene whose fixture covers less of its organ than this is drawn again.
MIN_COVERAGE = 0.9
ARM_OBSTACLE_PROBABILITY = 0.25
SHAPES = ("box", "sphere", "ellipsoid", "capsule", "convex_mesh")
#: Links an arm obstacle is placed next to (the ones that swing when the tip moves).
OBSTACLE_LINKS = ("link4", "link5", "link6", "link7")
_MAX_ATTEMPTS = 200
_BOX_CORNERS = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float)


@dataclass(frozen=True)
class StressScene:
    """One generated episode.

    Attributes:
        seed: The episode seed (everything below follows from it).
        scenario: The scenario (run it, or write it with :mod:`vfix.scenarios.writer`).
        moves: Names of the adversary's moves, in order.
        coverage: Fixture name -> fraction of its organ's surface inside it, in [0, 1].
        start_clearance_m: Arm-to-fixture distance at the start [m].
        attempts: Scenes drawn until one was valid.
    """

    seed: int
    scenario: Scenario
    moves: tuple[str, ...]
    coverage: dict[str, float]
    start_clearance_m: float
    attempts: int


def _unit(rng: np.random.Generator) -> np.ndarray:
    v = rng.normal(size=3)
    return v / np.linalg.norm(v)


def _random_shape(rng: np.random.Generator, kind: str, center: np.ndarray) -> Shape:
    quat = rng.normal(size=4)
    pose = {"center_in_base": center, "R_base_shape": rotation(quat / np.linalg.norm(quat))}
    size = rng.uniform(0.01, 0.03)
    if kind == "box":
        return Box(half_extents=size * rng.uniform(0.4, 1.0, 3), **pose)
    if kind == "sphere":
        return Sphere(radius=size, **pose)
    if kind == "ellipsoid":
        return Ellipsoid(radii=size * rng.uniform(0.4, 1.0, 3), **pose)
    if kind == "capsule":
        return Capsule(radius=size * rng.uniform(0.4, 0.7), half_length=size * 0.6, **pose)
    directions = rng.normal(size=(14, 3))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    return ConvexMesh(vertices=directions * size * rng.uniform(0.5, 1.0, (14, 1)), **pose)


def _marked_fixture(
    rng: np.random.Generator, ws: Workspace, name: str, organ: str, shape: Shape
) -> FixtureDef:
    """Marking at the corners of a box or mesh (their hull covers it), or at 24 key
    positions spread over a curved organ, each moved where the instrument reaches it
    through the trocar (:func:`~vfix.fixtures.marking.within_reach`: an underside is
    marked beside the organ). Marks scatter and merge well below the spacing
    of the key positions: merging two of them into one key point cuts the organ off (a
    5 mm ellipsoid merged into 4 key points covered 2 % of its surface). The margin covers
    twice the marking noise (a surgeon knows their marking error); curved organs get 3 mm
    more (their hull's flat faces cut the surface between key positions).
    """
    noise = rng.uniform(0.0, 1e-3)
    if isinstance(shape, Box):
        keys = shape.to_base(_BOX_CORNERS * shape.half_extents)
    elif isinstance(shape, ConvexMesh):
        keys = shape.to_base(shape.vertices)
    else:
        keys = spread_key_positions(shape, 24, rng)
    shaft_radius = float(ws.capsule_radii[ws.capsule_names.index("shaft")])
    keys = within_reach(shape, keys, ws.trocar, shaft_radius + 1e-3)
    gaps = np.linalg.norm(keys[:, None] - keys[None], axis=2)
    spacing = float(gaps[gaps > 0].min())
    curved = not isinstance(shape, Box | ConvexMesh)
    return FixtureDef(
        name, "marking", organ, merge_radius_m=min(0.004, 0.3 * spacing),
        inflation=rng.uniform(1.15 if curved else 1.1, 1.2),
        margin_m=2 * noise + (0.003 if curved else rng.uniform(0.0, 1e-3)),
        n_points=len(keys) * int(rng.integers(2, 5)), key_positions_m=keys,
        cluster_radius_m=min(0.0015, 0.1 * spacing), noise_m=noise, min_coverage=MIN_COVERAGE,
    )  # fmt: skip


def _arm_obstacle(rng: np.random.Generator, ws: Workspace) -> tuple[Shape, FixtureDef]:
    """A capsule 2-6 cm from a link of the arm at its start pose."""
    segments = ws.start_segments
    link = ws.capsule_names.index(str(rng.choice(OBSTACLE_LINKS)))
    a, b = segments[link]
    axis = (b - a) / max(float(np.linalg.norm(b - a)), 1e-9)
    side = np.cross(axis, _unit(rng))
    side /= np.linalg.norm(side)
    radius = rng.uniform(0.02, 0.04)
    gap = ws.capsule_radii[link] + radius * 1.1 + rng.uniform(0.02, 0.06)
    center = a + rng.uniform(0.2, 0.8) * (b - a) + gap * side
    along = np.cross(side, _unit(rng))  # the obstacle's axis, across the offset
    z = np.array([0.0, 0.0, 1.0])
    quat = np.concatenate([[1.0 + z @ along], np.cross(z, along / np.linalg.norm(along))])
    shape = Capsule(
        radius=radius, half_length=rng.uniform(0.03, 0.08), center_in_base=center,
        R_base_shape=rotation(quat / np.linalg.norm(quat)),
    )  # fmt: skip
    fdef = FixtureDef(
        "vf_arm_obstacle", "surface", "arm_obstacle", merge_radius_m=0.002, inflation=1.15,
        margin_m=0.003, n_points=200,
    )  # fmt: skip
    return shape, fdef


def _organs(rng: np.random.Generator, ws: Workspace) -> tuple[list[OrganDef], list[FixtureDef]]:
    """Draw 1-5 organs (each with its fixture) that do not overlap each other or the
    instrument's start pose (checked on bounding spheres).
    """
    n = int(rng.integers(1, 6))
    organs: list[OrganDef] = []
    fixtures: list[FixtureDef] = []
    spheres: list[tuple[np.ndarray, float]] = []
    if rng.uniform() < ARM_OBSTACLE_PROBABILITY:
        shape, fdef = _arm_obstacle(rng, ws)
        organs.append(OrganDef("arm_obstacle", shape))
        fixtures.append(fdef)
        spheres.append((shape.center_in_base, shape.bounding_radius * 1.2))
    for _ in range(_MAX_ATTEMPTS):
        if len(organs) >= n:
            break
        kind = str(rng.choice(SHAPES))
        shape = _random_shape(rng, kind, ws.sample_organ_center(rng))
        radius = shape.bounding_radius * 1.25 + 0.004  # inflation, margin and noise
        if not ws.holds_sphere(shape.center_in_base, radius):
            continue
        if ws.shaft_clearance(shape.center_in_base) < radius + START_CLEARANCE_M:
            continue
        if any(np.linalg.norm(c - shape.center_in_base) < r + radius for c, r in spheres):
            continue
        name = f"organ{len(organs)}_{kind}"
        organs.append(OrganDef(name, shape))
        fixtures.append(_marked_fixture(rng, ws, f"vf_{name}", name, shape))
        spheres.append((shape.center_in_base, radius))
    return organs, fixtures


def _start_clearance(ws: Workspace, built: list[Fixture]) -> float:
    engine = DistanceEngine(FixtureSet(built), backend="brute")
    return float(engine.query(ws.start_segments, ws.capsule_radii).distance.min())


def random_scene(
    seed: int, *, duration_s: float = 2.5, moving_fraction: float = 0.0
) -> StressScene:
    """The stress scene of ``seed`` (deterministic: the same seed gives the same scene).

    Args:
        seed: Episode seed, an int >= 0.
        duration_s: Task duration [s].
        moving_fraction: Probability in [0, 1] that one marked organ of the scene moves
            (:func:`_organ_motion`); drawn from a stream of its own, so the scene is
            otherwise the same as without it.

    Raises:
        InvalidInputError: A seed that is not an int >= 0, or a bad duration.
        VfixError: No valid scene after many draws (a bug in the generator).
    """
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise InvalidInputError(f"seed must be an int >= 0, got {seed!r}")
    if not (isinstance(duration_s, int | float) and 0.0 < duration_s <= 600.0):
        raise InvalidInputError(f"duration_s must be within (0, 600] s, got {duration_s!r}")
    rng = np.random.default_rng(seed)
    for attempt in range(1, _MAX_ATTEMPTS + 1):
        try:
            ws = workspace(rng.uniform(-1.0, 1.0, 3) * TROCAR_JITTER_M)
        except VfixError:  # no home for this trocar: draw again
            continue
        organs, fdefs = _organs(rng, ws)
        threshold = float(rng.uniform(0.01, 0.04))
        scenario = Scenario(
            name=f"stress_{seed}", seed=seed, duration_s=duration_s, robot=ws.robot.description,
            home_q=ws.home_q, trocar_in_base=ws.trocar, organs=tuple(organs),
            fixtures=tuple(fdefs), threshold_m=threshold,
            operator=OperatorDef(ws.default_operator, (ws.rest_goal,)),
            sim=SimDef(marking_phase=False, body_wall=False),
        )  # fmt: skip
        try:
            built = [
                build_fixture(scenario, ws.robot, f, fixture_seed(seed, i)).fixture
                for i, f in enumerate(fdefs)
            ]
        except VfixError:  # a degenerate hull from unlucky marks: draw again
            continue
        clearance = _start_clearance(ws, built)
        if clearance < START_CLEARANCE_M:
            continue
        shapes = [scenario.organ(f.organ).shape for f in fdefs]
        covered = _coverage(built, shapes, seed)
        if min(covered.values()) < MIN_COVERAGE:  # marking gone wrong: not a test of control
            continue
        operator, moves = adversarial_operator(rng, ws, built, duration_s)
        apf = {"repulsive_gain": 3 * threshold**3 / 48}  # 3 N at d_th / 4
        organs = scenario.organs
        motion_rng = np.random.default_rng([seed, 0x4D4F5645])  # "MOVE": its own stream
        if motion_rng.random() < moving_fraction:
            name = fdefs[int(motion_rng.integers(len(fdefs)))].organ
            organs = tuple(
                dataclasses.replace(o, motion=_organ_motion(motion_rng)) if o.name == name else o
                for o in organs
            )
            moves = (*moves, f"{name} {next(o for o in organs if o.name == name).motion.kind}")
        scenario = dataclasses.replace(
            scenario,
            organs=organs,
            operator=operator,
            description="stress: " + ", ".join(moves),
            controller_overrides={"apf": dict(apf), "apf-guided": dict(apf)},
        )
        return StressScene(seed, scenario, moves, covered, clearance, attempt)
    raise VfixError(f"stress seed {seed}: no valid scene in {_MAX_ATTEMPTS} draws")


def _organ_motion(rng: np.random.Generator) -> OrganMotionDef:
    """A breathing organ (5-20 mm at 0.2-0.5 Hz, 70 %) or a pulsing one (1-3 mm at
    1-1.5 Hz), in a random direction, starting at rest.
    """
    direction = rng.normal(size=3)
    if rng.random() < 0.7:
        return OrganMotionDef(
            "breathing", direction=direction, amplitude_m=float(rng.uniform(0.005, 0.02)),
            frequency_hz=float(rng.uniform(0.2, 0.5)),
        )  # fmt: skip
    return OrganMotionDef(
        "pulse", direction=direction, amplitude_m=float(rng.uniform(0.001, 0.003)),
        frequency_hz=float(rng.uniform(1.0, 1.5)),
    )  # fmt: skip


def _coverage(built: list[Fixture], shapes: list[Shape], seed: int) -> dict[str, float]:
    vfix_logger = logging.getLogger("vfix")
    level = vfix_logger.level
    vfix_logger.setLevel(logging.ERROR)  # incomplete coverage is reported, not warned
    try:
        return {
            f.name: coverage(f, s, n_samples=1000, seed=seed).fraction_inside
            for f, s in zip(built, shapes, strict=True)
        }
    finally:
        vfix_logger.setLevel(level)
