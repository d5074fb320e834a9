"""The distance engine's broad phase: exact where it measures, a valid lower bound where
it culls; the QP filter with it on a piece scene matches the filter without it."""

import numpy as np
import pytest

from vfix.bench.controller_bench import bench_fixtures
from vfix.bench.piece_fixtures import bench_pieces
from vfix.distance import DistanceEngine
from vfix.distance.broad_phase import CULLED
from vfix.errors import InvalidInputError


@pytest.fixture(scope="module")
def pieces():
    return bench_pieces(bench_fixtures())


def test_culled_pairs_are_lower_bounds_and_the_rest_is_exact(pieces):
    exact, culled = DistanceEngine(pieces), DistanceEngine(pieces, cull_distance_m=0.05)
    rng = np.random.default_rng(4)
    seen = 0
    for _ in range(200):
        a = rng.uniform([0.35, -0.1, -0.02], [0.6, 0.1, 0.25])
        seg = np.array([[a, a + rng.normal(size=3) * 0.05]] * 2)
        seg[1] += 0.003 * rng.normal(size=(2, 3))
        radii = np.array([0.004, 0.02])
        e = exact.query(seg, radii)
        d_exact, t_exact = e.distance.copy(), e.feature_type.copy()
        c = culled.query(seg, radii)
        cut = c.feature_type == CULLED
        seen += int(cut.sum())
        assert np.all(c.distance[cut] > 0.05) and np.all(c.distance[cut] <= d_exact[cut] + 1e-12)
        np.testing.assert_allclose(c.distance[~cut], d_exact[~cut], atol=1e-12)
        assert np.array_equal(c.feature_type[~cut], t_exact[~cut])
    assert seen > 1000  # most pairs are far


def test_cull_distance_is_validated(pieces):
    with pytest.raises(InvalidInputError):
        DistanceEngine(pieces, backend="coal", cull_distance_m=0.1)
    with pytest.raises(InvalidInputError):
        DistanceEngine(pieces, cull_distance_m=-1.0)


def test_the_filter_with_a_broad_phase_commands_what_the_exact_one_does(pieces):
    # Along the bench path into the pieces: far pairs never made a row, so culling them
    # must not change a bit of the command.
    from vfix.bench.closed_loop import tip_path
    from vfix.control import QPFilter, QPFilterParams
    from vfix.robot import RobotModel, panda_lap_description

    robot = RobotModel(panda_lap_description())
    trocar = robot.description.trocar_in_base
    commands = []
    for broad_phase in (None, 0.08):
        qp = QPFilter(robot, pieces, trocar, params=QPFilterParams(broad_phase_m=broad_phase))
        q = robot.home_q.copy()
        robot.update(q)
        p0, out = robot.tip_position(), []
        for k in range(1500):
            goal, v_goal = tip_path(k * 1e-3, p0)
            robot.update(q)
            step = qp.step(q, v_goal + 20.0 * (goal - robot.tip_position()), 1e-3)
            q = q + step.qdot * 1e-3
            out.append(step.qdot.copy())
        commands.append(np.array(out))
        culled = qp.damper.engine.query(robot.capsule_segments(), robot.capsule_radii)
    assert np.array_equal(commands[0], commands[1])
    assert np.count_nonzero(culled.feature_type == CULLED) > 100  # the phase did cull
    with pytest.raises(InvalidInputError):
        QPFilterParams(broad_phase_m=0.01)  # below the activation distance
