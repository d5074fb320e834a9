"""The judge sees a concave organ as it is: its fine decomposition in MuJoCo agrees with the
exact distance to the true mesh, where the organ's hull as one MuJoCo geom (what MuJoCo
would collide a single mesh geom as) reports collisions in the concavity."""

import numpy as np
import pytest

from vfix.geometry import ConvexMesh, TriangleMesh
from vfix.robot import RobotModel, panda_lap_description, solve_tip_ik
from vfix.scenarios.schema import OrganDef
from vfix.sim.judge import CapsuleOdometer, PairJudge
from vfix.sim.scene import Scene, SceneConfig

CENTRE = np.array([0.47, 0.0, 0.03])
#: The judge's pieces bulge out of the true surface by less than this [m] (measured 0.76-0.97
#: mm on the shipped organs) ...
BULGE_M = 1e-3
#: ... and contain it up to CoACD's round-off (measured 4-5.3 µm on 20000 surface samples).
CONTAIN_M = 1e-5


@pytest.fixture(scope="module")
def robot():
    return RobotModel(panda_lap_description())


def _judge(robot, shape, q):
    organ = OrganDef("organ", shape)
    scene = Scene(robot.description, SceneConfig((organ,), robot.description.trocar_in_base))
    scene.set_q(q)
    judge = PairJudge(
        scene, CapsuleOdometer(scene), scene.protected_geom_ids, scene.protected_names
    )
    return judge.measure(0.0)


def _exact(robot, mesh, q):
    robot.update(q)
    seg = robot.capsule_segments()
    return min(
        mesh.capsule_distance(a, b, r) for (a, b), r in zip(seg, robot.capsule_radii, strict=True)
    )


@pytest.mark.parametrize("name", ["duodenum", "kidney", "stomach_tube"])
def test_judge_matches_the_true_mesh_where_the_hull_would_not(robot, name):
    mesh = TriangleMesh.from_file(f"scenarios/meshes/{name}.obj", center_in_base=CENTRE)
    hull = ConvexMesh(vertices=mesh.vertices, center_in_base=CENTRE)
    trocar, q0 = robot.description.trocar_in_base, robot.home_q
    rng = np.random.default_rng(0)
    # Tips at the concavity's centre, around it, on and inside the organ's wall.
    surface = mesh.sample_surface(4, rng)
    normals_out = (
        surface + 0.004 * (surface - CENTRE) / np.linalg.norm(surface - CENTRE, axis=1)[:, None]
    )
    tips = np.vstack(
        [CENTRE, CENTRE + [0.004, 0.003, 0.0], CENTRE + [0, 0, 0.01], surface, normals_out]
    )
    concavity_seen = 0
    for tip in tips:
        ik = solve_tip_ik(robot, tip, trocar, q0, tolerance_m=1e-9)
        assert ik.converged
        exact, judged = _exact(robot, mesh, ik.q), _judge(robot, mesh, ik.q)
        if exact > 0.0:  # the pieces contain the organ: never optimistic, and tight
            assert -CONTAIN_M <= exact - judged < BULGE_M
        else:
            assert judged <= 0.0  # every contact with the true organ is a judged one
        if exact > 0.002 and _judge(robot, hull, ik.q) < 0.0:
            concavity_seen += 1  # clear of the organ, inside its hull: the hull is wrong
    assert concavity_seen >= 3
