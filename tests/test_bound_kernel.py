"""Kernels called through their bound entry points (vfix._bound_kernel) skip numba's type
check: every caller must hand them exactly the array layout they were compiled for, and
rebind them when a bound buffer is replaced. Both are checked here on the QP filter, whose
three kernels (fixed part, dampers, distance tracker) and the robot's run that way.
"""

from __future__ import annotations

import numpy as np
import pytest

from vfix import Fixture, FixtureSet
from vfix._bound_kernel import kernel_array
from vfix.control import QPFilter
from vfix.robot import RobotModel


def _box(name: str, lo, hi) -> Fixture:
    corners = np.array(
        [[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])]
    )
    return Fixture.from_points(corners, merge_radius=1e-4, inflation=1.0, name=name)


def _layouts(x: np.ndarray) -> dict[str, object]:
    """``x`` as the layouts a caller may pass: each reads as the same numbers."""
    strided = np.zeros(2 * x.size)[::2]
    strided[:] = x
    read_only = x.copy()
    read_only.flags.writeable = False
    unaligned = np.frombuffer(b"\0" + x.tobytes(), dtype=np.float64, offset=1)
    return {"list": x.tolist(), "strided": strided, "read-only": read_only, "unaligned": unaligned}


def test_kernel_array_passes_a_kernel_layout_through_and_copies_any_other() -> None:
    x = np.arange(7.0)
    assert kernel_array(x) is x
    for name, other in _layouts(x).items():
        out = kernel_array(other)
        assert out.flags.carray and out.dtype == np.float64, name
        assert np.array_equal(out, x), name
    assert kernel_array(np.arange(3)).dtype == np.float64


def test_every_input_layout_gives_the_same_command_to_the_bit(robot: RobotModel) -> None:
    trocar = robot.description.trocar_in_base
    fixtures = FixtureSet([_box("below", [0.40, -0.05, 0.0], [0.50, 0.05, 0.105])])
    rng = np.random.default_rng(3)
    q = robot.home_q + rng.uniform(-0.02, 0.02, robot.nq)
    v = np.array([0.0, 0.01, -0.05])
    reference = QPFilter(robot, fixtures, trocar).step(q, v, 1e-3)
    for name, q_as in _layouts(q).items():
        for v_name, v_as in (("v as array", v), ("v " + name, _layouts(v)[name])):
            out = QPFilter(robot, fixtures, trocar).step(q_as, v_as, 1e-3)
            assert out.status is reference.status, (name, v_name)
            assert np.array_equal(out.qdot, reference.qdot), (name, v_name)
    robot.update(_layouts(q)["strided"])
    strided_tip = robot.tip_position()
    robot.update(q)
    assert np.array_equal(strided_tip, robot.tip_position())


@pytest.mark.parametrize("change", ["add", "replace"])
def test_a_changed_fixture_set_rebinds_the_dampers_to_its_buffers(robot, change) -> None:
    # After the change the engine holds new result buffers; a damper still bound to the old
    # ones would read the old fixtures' last distances. A filter built on the new set is
    # the reference for the closest-point rows (the comfort rows and the bounds also read
    # the pair memory, which a replaced fixture keeps). Not to the bit: the fresh filter's
    # tracker warmed up at home, and a tracked pair's witness points differ from a full
    # search's in the last bits.
    trocar = robot.description.trocar_in_base
    fixtures = FixtureSet([_box("below", [0.40, -0.05, 0.0], [0.50, 0.05, 0.105])])
    qp = QPFilter(robot, fixtures, trocar)
    q, v = robot.home_q.copy(), np.array([0.0, 0.0, -0.05])
    for _ in range(20):
        q = q + qp.step(q, v, 1e-3).qdot * 1e-3
    side = _box("side", [0.40, 0.03, 0.0], [0.50, 0.13, 0.2])
    if change == "add":
        fixtures.add(side)
    else:
        fixtures.replace(_box("below", [0.40, -0.05, 0.0], [0.50, 0.05, 0.112]))
    fresh = QPFilter(robot, fixtures, trocar)
    fresh.qdot_prev[:] = qp.qdot_prev
    built, reference = qp.build(q, v, 1e-3), fresh.build(q, v, 1e-3)
    assert reference.G is not None and len(reference.h) > 0
    k = fresh.damper.safety_rows
    assert k > 0 and qp.damper.safety_rows == k
    assert qp.row_labels[:k] == fresh.row_labels[:k]
    assert any("side" in label for label in qp.row_labels[:k]) == (change == "add")
    assert np.allclose(built.G[:k], reference.G[:k], rtol=0, atol=1e-12)
    assert qp.damper.min_distance_m == pytest.approx(fresh.damper.min_distance_m, abs=1e-12)
