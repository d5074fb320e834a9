"""The QP filter at the seams of a convex decomposition: the tip slides along the inside of
the duodenum's C, pushed into its wall, across the seams between pieces; rows must not
flip-flop and the command must stay smooth."""

import numpy as np
import pytest

from vfix.control import QPFilter, QPFilterParams
from vfix.fixtures import FixtureSet
from vfix.fixtures.fixture_group import FixtureGroup
from vfix.geometry import TriangleMesh
from vfix.robot import RobotModel, panda_lap_description, solve_tip_ik

CENTRE = np.array([0.47, 0.0, 0.03])


def slide(max_rows: int):
    """3 s of sliding at 3 cm/s with a 2 cm/s push into the wall; per cycle the set of
    distance rows, the tip's commanded velocity and the status, and the angle swept [deg].
    """
    robot = RobotModel(panda_lap_description())
    trocar = robot.description.trocar_in_base
    mesh = TriangleMesh.from_file("scenarios/meshes/duodenum.obj", center_in_base=CENTRE)
    group = FixtureGroup.from_mesh(mesh, name="duodenum", margin=0.002,
                                   cache_dirs=["scenarios/meshes/cache"])  # fmt: skip
    qp = QPFilter(robot, FixtureSet(groups=[group]), trocar,
                  params=QPFilterParams(max_distance_rows=max_rows))  # fmt: skip
    q = solve_tip_ik(robot, CENTRE + [-0.012, 0.0, 0.0], trocar, robot.home_q).q
    qp.reset(q)
    rows, v_tip, status, d_min, pieces = [], [], [], np.inf, set()
    for _ in range(3000):
        robot.update(q)
        r = robot.tip_position() - CENTRE
        u = np.array([r[0], r[1], 0.0]) / np.hypot(r[0], r[1])
        v = 0.03 * np.array([-u[1], u[0], 0.0]) + 0.02 * u + [0.0, 0.0, -5.0 * r[2]]
        out = qp.step(q, v, 1e-3)
        q = q + out.qdot * 1e-3
        labels = set(qp.damper.labels(qp.damper.safety_rows))
        rows.append(labels)
        v_tip.append(robot.tip_linear_jacobian @ out.qdot)
        status.append(out.status)
        d_min = min(d_min, out.diagnostics.min_distance_m)
        if labels:  # the closest piece of the shaft this cycle
            res = qp.damper.engine.query(robot.capsule_segments()[-1:], robot.capsule_radii[-1:])
            pieces.add(int(np.argmin(res.distance[0])))
    robot.update(q)
    end = robot.tip_position() - CENTRE
    swept = (np.degrees(np.arctan2(end[1], end[0])) - 180.0) % 360.0
    return rows, np.array(v_tip), status, d_min, swept, pieces


def flip_flops(rows, window: int = 20) -> int:
    """Row on-off-on (or off-on-off) changes of one pair within ``window`` cycles."""
    count = 0
    for pair in set().union(*rows):
        on = np.array([pair in r for r in rows], dtype=int)
        changes = np.flatnonzero(np.diff(on))
        count += int(np.sum(np.diff(changes) < window))
    return count


@pytest.fixture(scope="module")
def sliding():
    return slide(24)


def test_sliding_across_seams_keeps_rows_and_command_smooth(sliding):
    rows, v_tip, status, d_min, swept, pieces = sliding
    assert swept > 150.0 and len(pieces) >= 3  # went around the C, across >= 2 seams
    assert d_min < 0.004  # pressed into the wall, rows binding
    assert not any(s.is_fallback for s in status)
    assert flip_flops(rows) == 0
    accel = np.linalg.norm(np.diff(v_tip, axis=0), axis=1) / 1e-3
    assert accel.max() < 1.6  # m/s^2: the shipped scenes' bound (README)


def test_flip_flop_count_counts_each_quick_return():
    a, b = "closest[shaft,p0]", "closest[shaft,p1]"
    assert flip_flops([{a}] * 30) == 0
    assert flip_flops([{a}] * 30 + [set()] * 30 + [{a}] * 30) == 0  # slower than the window
    assert flip_flops([{a}] * 5 + [{b}] * 5 + [{a}] * 5 + [{b}] * 5) == 4  # turns of two


def test_a_row_budget_of_3_no_longer_starves_the_pieces_safety_rows():
    """With room for 3 rows the closest pieces used to take turns at the rows (the metric
    counted their flip-flops); every piece in reach now keeps its closest-point row, and
    the budget only bounds the comfort rows.
    """
    rows, _, status, d_min, swept, pieces = slide(3)
    assert swept > 150.0 and len(pieces) >= 3 and d_min < 0.004
    assert max(len(r) for r in rows) > 3  # more safety rows than the budget
    assert flip_flops(rows) == 0 and not any(s.is_fallback for s in status)
