"""The controller bench's interleaved rounds time exactly the trajectory of one pass."""

import numpy as np

from vfix.bench.closed_loop import ClosedLoop, Judge, time_in_rounds
from vfix.bench.controller_bench import bench_fixtures
from vfix.control.registry import make_controller


def _loops(robot, fixtures):
    judge = Judge(robot, fixtures)
    loops = []
    for name in ("qp", "apf"):
        controller = make_controller(name, robot, fixtures, robot.description.trocar_in_base)
        loops.append(
            ClosedLoop(
                name,
                robot,
                lambda q, v, c=controller: c.step(q, v, 1e-3).qdot,
                lambda c=controller: c.reset(robot.home_q),
                judge,
            )
        )
    return loops


def test_rounds_resume_each_loop_where_it_stopped(robot):
    fixtures = bench_fixtures()
    ends, verdicts = [], []
    for rounds in (1, 7):
        loops = _loops(robot, fixtures)
        times = time_in_rounds(loops, 600, 20, rounds, judged=False)
        assert [t.size for t in times] == [600, 600]
        ends.append([loop.q.copy() for loop in loops])
        for loop in loops:  # the judged pass from the start reaches the same point
            before = loop.q.copy()
            loop.restart()
            loop.run(600, judged=True)
            np.testing.assert_array_equal(loop.q, before)
        verdicts.append([(loop.min_distance_m, loop.max_rcm_error_m) for loop in loops])
    for one, interleaved in zip(*ends, strict=True):
        np.testing.assert_array_equal(one, interleaved)
    assert verdicts[0] == verdicts[1]
    # The path runs into the fixtures: the judge saw both controllers come near them.
    assert all(d < 0.02 for d, _ in verdicts[0])
