"""MuJoCo scene and judge: every shipped scene compiles and steps cleanly; the judge's
distances match analytic values and its sparse schedule matches brute force."""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np
import pytest
from numba import njit

from vfix.errors import SimulationError
from vfix.geometry.shapes import (
    Box,
    Capsule,
    ConvexMesh,
    Ellipsoid,
    Sphere,
    rotation_from_quaternion,
)
from vfix.robot import RobotModel, panda_lap_description
from vfix.scenarios import load_scenario, shipped_scenarios
from vfix.scenarios.schema import SimDef
from vfix.sim import CapsuleOdometer, OrganDef, PairJudge, Scene, SceneConfig, build_scene
from vfix.sim.episode_scene import fixture_pieces
from vfix.sim.mujoco_c import GEOM_DISTANCE, addresses, geom_distance

SHIPPED = shipped_scenarios()
SHAFT_RADIUS = 0.004


@pytest.fixture(scope="module")
def description():
    return panda_lap_description()


def _warnings(data: mujoco.MjData) -> dict[str, int]:
    return {
        mujoco.mjtWarning(i).name: int(data.warning[i].number)
        for i in range(mujoco.mjtWarning.mjNWARNING.value)
        if data.warning[i].number
    }


def test_every_scenario_is_shipped():
    names = {p.stem for p in SHIPPED}
    required = {"paper_box", "stomach", "narrow_gap", "fixture_in_path", "detour", "arm_links"}
    assert required <= names


@pytest.mark.parametrize("path", SHIPPED, ids=[p.stem for p in SHIPPED])
def test_shipped_scene_compiles_and_steps_without_warnings(path):
    scenario = load_scenario(path)
    robot = RobotModel(scenario.robot)
    scene, built = build_scene(scenario, robot, scenario.seed)
    # A mesh fixture is a group: every convex piece is a geom of its own.
    fixtures = {p.name for b in built.values() for p in fixture_pieces(b.fixture)}
    assert set(scene.fixture_geom_ids) == fixtures
    assert {n.split("/")[0] for n in fixtures} == {f.name for f in scenario.fixtures}
    assert scene.rcm_error() < 1e-9  # home puts the shaft through the trocar
    rng = np.random.default_rng(0)
    amplitude = rng.uniform(0.05, 0.2, size=scene.nq)
    for k in range(300):
        scene.begin_cycle()
        scene.end_cycle(amplitude * np.sin(2 * np.pi * k / 300), scenario.dt_s)
    scene.begin_cycle()
    assert _warnings(scene.data) == {}
    assert np.all(np.isfinite(scene.data.qpos))
    for name in fixtures:  # fixtures are hidden until shown, and never collide
        gid = scene.fixture_geom_ids[name]
        assert scene.model.geom_rgba[gid, 3] == 0.0
        scene.show_fixture(name)
        assert scene.model.geom_rgba[gid, 3] > 0.0
        assert scene.model.geom_contype[gid] == scene.model.geom_conaffinity[gid] == 0


def _scene(description, organs, **kwargs) -> Scene:
    scene = Scene(
        description, SceneConfig(organs=organs, trocar_in_base=description.trocar_in_base, **kwargs)
    )
    scene.set_q(description.home_q)
    return scene


def _distance(scene: Scene, capsule: str, organ: str) -> float:
    i = scene.capsule_geom_ids[scene.capsule_names.index(capsule)]
    return mujoco.mj_geomDistance(
        scene.model, scene.data, int(i), scene.organ_geom_ids[organ], 1.0, None
    )


def test_judge_distances_match_analytic_values(description):
    # At home the shaft is the vertical segment x = 0.45, y = 0, z in [0.12, 0.52].
    quarter_turn_y = rotation_from_quaternion([np.cos(np.pi / 4), 0, np.sin(np.pi / 4), 0])
    organs = (
        OrganDef("ball", Sphere(radius=0.02, center_in_base=[0.45, 0.05, 0.20])),
        OrganDef("slab", Box(half_extents=[0.05, 0.05, 0.025], center_in_base=[0.45, 0, 0.10])),
        OrganDef(
            "tube",
            Capsule(
                radius=0.01,
                half_length=0.03,
                center_in_base=[0.45, -0.06, 0.30],
                R_base_shape=quarter_turn_y,
            ),
        ),
        OrganDef("egg", Ellipsoid(radii=[0.02, 0.02, 0.02], center_in_base=[0.52, 0, 0.40])),
    )
    scene = _scene(description, organs)
    np.testing.assert_allclose(scene.tip_position(), [0.45, 0.0, 0.12], atol=1e-12)
    # Sphere beside the shaft: centre distance 0.05 minus both radii.
    assert _distance(scene, "shaft", "ball") == pytest.approx(0.05 - 0.02 - SHAFT_RADIUS, abs=1e-9)
    # Box (8-vertex mesh) whose top z = 0.125 swallows the tip (z = 0.12): the shallowest
    # way out is up by 0.125 - (0.12 - r), a negative signed distance.
    assert _distance(scene, "shaft", "slab") == pytest.approx(-(0.125 - 0.116), abs=1e-6)
    # Horizontal capsule along x at y = -0.06 crossing the shaft's line of sight.
    assert _distance(scene, "shaft", "tube") == pytest.approx(0.06 - 0.01 - SHAFT_RADIUS, abs=1e-6)
    # A spherical ellipsoid 0.07 from the shaft axis.
    assert _distance(scene, "shaft", "egg") == pytest.approx(0.07 - 0.02 - SHAFT_RADIUS, abs=1e-5)


def test_pair_judge_counts_a_contact_event_and_its_time(description):
    organs = (OrganDef("ball", Sphere(radius=0.01, center_in_base=[0.45, 0.0, 0.09])),)
    # exact joint integration
    scene = _scene(description, organs, sim=SimDef(actuation="kinematic"))
    robot = RobotModel(description)
    odometer = CapsuleOdometer(scene)
    judge = PairJudge(scene, odometer, scene.protected_geom_ids, ("ball",), band_m=0.005)
    dt = 1e-3
    for k in range(1200):  # the tip straight down at 5 cm/s for 0.6 s, then back up
        scene.begin_cycle()
        odometer.update()
        judge.measure(k * dt)
        robot.update(scene.data.qpos.copy())
        v = np.array([0.0, 0.0, -0.05 if k < 600 else 0.05, 0.0, 0.0])
        J = np.vstack([robot.tip_jacobian()[:3], robot.rcm(description.trocar_in_base)[1][:2]])
        scene.end_cycle(np.linalg.pinv(J) @ v, dt)
    report = judge.report()
    # The capsule's lowest point 0.12 - 0.004 - 0.05 t reaches the sphere's top 0.10 once.
    assert report.collisions == 1
    assert report.first_collision_time_s == pytest.approx((0.12 - 0.004 - 0.10) / 0.05, abs=3e-3)
    assert report.min_distance_m < -0.01
    assert report.min_pair == ("shaft", "ball")


@pytest.mark.parametrize("moving", [False, True])
def test_sparse_judge_matches_brute_force(description, moving):
    """Exactly brute force, with still organs and with organs that breathe and rock (the
    judge's bound then adds each organ's own motion)."""
    from vfix.scenarios.organ_motion import OrganMotionDef

    rng = np.random.default_rng(3)

    def motion(i):
        return OrganMotionDef(
            "breathing", direction=rng.normal(size=3), amplitude_m=0.02, frequency_hz=1.0 + i,
            axis=rng.normal(size=3), angle_rad=0.15, pivot_m=[0.45, 0.0, 0.3],
        )  # fmt: skip

    organs = tuple(
        OrganDef(
            f"box{i}",
            Box(
                half_extents=rng.uniform(0.02, 0.035, 3),
                # beside the home shaft (x = 0.45, y = 0, z in [0.12, 0.52])
                center_in_base=[
                    0.45 + 0.045 * np.cos(i * np.pi / 2),
                    0.045 * np.sin(i * np.pi / 2),
                    rng.uniform(0.15, 0.45),
                ],
            ),
            motion=motion(i) if moving else None,
        )
        for i in range(4)
    )
    scene = _scene(description, organs, sim=SimDef(actuation="kinematic"))
    odometer = CapsuleOdometer(scene)
    judge = PairJudge(
        scene, odometer, scene.protected_geom_ids, scene.protected_names, band_m=0.01,
        full_every=10_000, moving=[moving] * 4,
    )  # fmt: skip
    brute_min, brute_events, inside, worst = np.inf, 0, set(), 0.0
    freq = rng.uniform(0.5, 2.0, size=scene.nq)
    for k in range(2000):
        if moving:
            scene.move_organs(k * 1e-3)
        scene.begin_cycle()
        odometer.update()
        judged = judge.measure(k * 1e-3)
        cycle_min = np.inf
        for c, cid in enumerate(scene.capsule_geom_ids):
            for o, oid in enumerate(scene.protected_geom_ids):
                d = mujoco.mj_geomDistance(scene.model, scene.data, int(cid), int(oid), 1.0, None)
                cycle_min = min(cycle_min, d)
                if d <= 0 and (c, o) not in inside:
                    brute_events += 1
                    inside.add((c, o))
                elif d > 0:
                    inside.discard((c, o))
        brute_min, worst = min(brute_min, cycle_min), max(worst, abs(judged - cycle_min))
        scene.end_cycle(1.5 * np.sin(freq * k * 1e-3 * 2 * np.pi), 1e-3)
    report = judge.report()
    assert brute_events > 0  # the motion does hit something: the comparison means something
    assert report.collisions == brute_events
    assert report.min_distance_m == pytest.approx(brute_min, abs=1e-12)
    assert worst < 1e-12  # the per-cycle minimum is exact too, not just a bound
    assert report.checks < 0.5 * 2000 * report.pairs  # and it skipped most pairs


def test_scene_rejects_bad_config(description):
    with pytest.raises(SimulationError, match="actuation"):
        SceneConfig(organs=(), trocar_in_base=np.zeros(3), sim=SimDef(actuation="teleport"))
    with pytest.raises(SimulationError, match="SimDef"):
        SceneConfig(organs=(), trocar_in_base=np.zeros(3), sim={"actuation": "servo"})
    organ = OrganDef("a", Sphere(radius=0.01))
    with pytest.raises(SimulationError, match="unique"):
        SceneConfig(organs=(organ, organ), trocar_in_base=np.zeros(3))
    scene = _scene(description, ())
    with pytest.raises(SimulationError, match="not pre-allocated"):
        scene.show_fixture("nope")


@pytest.mark.parametrize("told", [True, False])
def test_the_judge_sees_an_organ_that_moves_into_a_still_arm(description, told):
    """The arm does not move; a still box stays 8 mm from the shaft (the closest pair,
    measured every cycle) while another breathes 35 mm into the shaft and out again: the
    sparse judge equals brute force only if it is told that organ moves (the capsule
    odometer alone never re-measures its pair)."""
    from vfix.scenarios.organ_motion import OrganMotionDef

    breath = OrganMotionDef("breathing", direction=[0, -1, 0], amplitude_m=0.035, frequency_hz=1)
    organs = (
        OrganDef("still", Box(half_extents=[0.02] * 3, center_in_base=[0.45, -0.03, 0.4])),
        OrganDef(
            "box", Box(half_extents=[0.02] * 3, center_in_base=[0.45, 0.045, 0.25]), motion=breath
        ),
    )
    scene = _scene(description, organs, sim=SimDef(actuation="kinematic"))
    odometer = CapsuleOdometer(scene)
    judge = PairJudge(
        scene, odometer, scene.protected_geom_ids, scene.protected_names, band_m=0.005,
        full_every=10_000, moving=[False, told],
    )  # fmt: skip
    model, data = scene.model, scene.data
    brute_min, brute_events, touching = np.inf, 0, False
    for k in range(1000):
        scene.move_organs(k * 1e-3)
        scene.begin_cycle()
        odometer.update()
        judge.measure(k * 1e-3)
        d = min(
            mujoco.mj_geomDistance(model, data, int(c), int(o), 1.0, None)
            for c in scene.capsule_geom_ids
            for o in scene.protected_geom_ids
        )
        brute_min = min(brute_min, d)
        brute_events += d <= 0 and not touching
        touching = d <= 0
        scene.end_cycle(np.zeros(scene.nq), 1e-3)
    report = judge.report()
    assert brute_events == 1 and brute_min < -0.005
    if told:
        assert report.collisions == 1
        assert report.min_distance_m == pytest.approx(brute_min, abs=1e-12)
    else:  # the bound without the organ's motion misses the contact: why it is there
        assert report.collisions == 0


@njit  # not cached: numba's cache would not see a change in vfix.sim.mujoco_c
def _compiled_distances(addresses, capsules, organs, out):  # pragma: no cover  (compiled)
    function, model, data = addresses
    for i in range(capsules.size):
        for j in range(organs.size):
            out[i, j] = geom_distance(function, model, data, capsules[i], organs[j], 1.0)


def test_the_judge_calls_mujoco_from_compiled_code_to_the_bit(description):
    """The judge's kernel calls ``mj_geomDistance`` in C (vfix.sim.mujoco_c): over random
    arm poses, every capsule against a sphere, a box, a capsule, an ellipsoid and a
    mesh, in contact and apart, it gives the binding's distances exactly."""
    rng = np.random.default_rng(7)
    organs = (
        OrganDef("ball", Sphere(radius=0.02, center_in_base=[0.45, 0.05, 0.20])),
        OrganDef("slab", Box(half_extents=[0.05, 0.04, 0.02], center_in_base=[0.45, 0, 0.10])),
        OrganDef("tube", Capsule(radius=0.01, half_length=0.03, center_in_base=[0.4, -0.06, 0.3])),
        OrganDef("egg", Ellipsoid(radii=[0.03, 0.02, 0.025], center_in_base=[0.52, 0, 0.40])),
        OrganDef("rock", ConvexMesh(vertices=rng.normal(size=(14, 3)) * 0.03,
                                    center_in_base=[0.3, 0.1, 0.5])),
    )  # fmt: skip
    scene = _scene(description, organs, sim=SimDef(actuation="kinematic"))
    capsules = np.asarray(scene.capsule_geom_ids, dtype=np.int64)
    targets = np.asarray(scene.protected_geom_ids, dtype=np.int64)
    compiled = np.empty((capsules.size, targets.size))
    signs = set()
    for _ in range(40):
        scene.set_q(description.home_q + rng.normal(scale=0.3, size=scene.nq))
        scene.begin_cycle()
        _compiled_distances(
            addresses(GEOM_DISTANCE, scene.model, scene.data), capsules, targets, compiled
        )
        binding = [
            [mujoco.mj_geomDistance(scene.model, scene.data, int(c), int(o), 1.0, None)
             for o in targets]
            for c in capsules
        ]  # fmt: skip
        np.testing.assert_array_equal(compiled, binding)
        signs |= set(np.sign(compiled).ravel())
    assert signs == {-1.0, 1.0}  # both sides of contact were compared


def test_the_judge_refuses_geoms_it_cannot_measure(description):
    scene = _scene(description, (OrganDef("ball", Sphere(radius=0.02)),))
    odometer = CapsuleOdometer(scene)
    with pytest.raises(SimulationError, match="not in the model"):
        PairJudge(scene, odometer, [scene.model.ngeom], ("nothing",))


@pytest.mark.parametrize("how", ["deepcopy", "pickle"])
def test_a_copied_scene_judge_and_hand_run_on_their_own_buffers(description, how):
    """Their compiled kernels are bound to their own buffers (vfix._bound_kernel): a copy
    binds its own, so it runs as the original did and leaves the original alone."""
    import copy
    import pickle

    from vfix.sim import Operator, OperatorParams
    from vfix.sim.operator import Goal

    duplicate = copy.deepcopy if how == "deepcopy" else lambda x: pickle.loads(pickle.dumps(x))
    organs = (OrganDef("ball", Sphere(radius=0.01, center_in_base=[0.45, 0.0, 0.09])),)
    scene = _scene(description, organs)
    odometer = CapsuleOdometer(scene)
    judge = PairJudge(scene, odometer, scene.protected_geom_ids, ("ball",), band_m=0.005)
    tip = scene.tip_position()
    hand = Operator(OperatorParams(), (Goal(tip + [0.0, 0.0, -0.04], 0.5),), tip, seed=1)
    world = (scene, odometer, judge, hand)

    def run(world, n):
        scene, odometer, judge, hand = world
        for k in range(n):
            scene.begin_cycle()
            odometer.update()
            judge.measure(k * 1e-3)
            v = hand.command(k * 1e-3, scene.tip_position())
            scene.end_cycle(np.concatenate([v, np.zeros(scene.nq - 3)]), 1e-3)
            hand.step(k * 1e-3, np.zeros(3), 1e-3)
        return judge.report(), scene.rcm_error(), hand.x.copy(), scene.data.qpos.copy()

    twin = duplicate(world)
    first = run(world, 300)
    assert first[0].cycles == 300 and np.abs(first[2]).max() > 1e-3  # the hand moved
    assert twin[2].report().cycles == 0 and not twin[3].x.any()  # the copy saw none of it
    second = run(twin, 300)
    assert second[0] == first[0] and second[1] == first[1]
    np.testing.assert_array_equal(second[2], first[2])
    np.testing.assert_array_equal(second[3], first[3])


def test_a_restored_state_runs_on_as_the_scene_it_was_taken_from(description):
    """Scene.state / Scene.restore: a second scene of the same model, put into the first's
    state mid-motion, runs the same commands to the same bits; a scene of another model
    refuses it."""
    organs = (OrganDef("ball", Sphere(radius=0.01, center_in_base=[0.45, 0.0, 0.09])),)
    first, second = _scene(description, organs), _scene(description, organs)
    rng = np.random.default_rng(4)
    commands = rng.normal(scale=0.3, size=(400, first.nq))

    def run(scene, rows):
        out = []
        for qdot in rows:
            scene.begin_cycle()
            scene.end_cycle(qdot, 1e-3)
            out.append(np.concatenate([scene.data.qpos, scene.data.qvel, scene.data.ctrl]))
        return np.array(out)

    run(first, commands[:200])
    state = first.state()
    run(second, commands[:50])  # elsewhere, with other servo memory
    second.restore(state)
    np.testing.assert_array_equal(run(second, commands[200:]), run(first, commands[200:]))
    other = _scene(
        description,
        (*organs, OrganDef("box", Box(half_extents=[0.01] * 3, center_in_base=[0.4, 0.1, 0.1]))),
    )
    with pytest.raises(SimulationError, match="same model"):
        other.restore(state)


def test_physics_substeps_of_the_control_period():
    from vfix.sim.scene_spec import physics_substeps

    assert [physics_substeps(dt) for dt in (1e-5, 1e-3, 0.0015, 0.002, 0.003, 0.007, 0.01)] == [
        1, 1, 2, 2, 3, 7, 10,
    ]  # fmt: skip


@pytest.mark.parametrize("dt", [0.001, 0.005, 0.01])
def test_servo_follows_rate_limited_commands_at_every_period(dt):
    """Each cycle the command changes by the QP filter's rate limit (15 rad/s^2 x dt) in a
    pattern that flips every 2 cycles, on every joint. With one 10 ms physics step a
    cycle the wrist's actuators (12 N m) saturated and the wrist missed its command by
    up to 1.4 rad/s; stepped at <= 1 ms it follows within the one cycle's change.
    """
    scenario = dataclasses.replace(load_scenario(SHIPPED[0]), dt_s=dt)
    scene, _ = build_scene(scenario, RobotModel(scenario.robot), scenario.seed)
    step, n = 15.0 * dt, round(0.3 / dt)
    qdot, worst, q_last = np.zeros(scene.nq), 0.0, None
    for k in range(n):
        scene.begin_cycle()
        q = scene.data.qpos.copy()
        if q_last is not None:  # what the last command did
            worst = max(worst, float(np.max(np.abs((q - q_last) / dt - qdot))))
        qdot = np.clip(qdot + step * (1.0 if (k // 2) % 2 == 0 else -0.5), -0.6, 0.6)
        scene.end_cycle(qdot, dt)
        q_last = q
    assert worst <= 1.1 * step
