"""Robot model: Pinocchio vs MuJoCo kinematics, Jacobians vs finite differences."""

from __future__ import annotations

import copy
import pickle

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from vfix.errors import InvalidInputError, RobotModelError
from vfix.robot import CapsuleSpec, RobotModel, solve_tip_ik


def _random_qs(robot: RobotModel, n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return rng.uniform(robot.q_lower, robot.q_upper, size=(n, robot.nq))


def test_pinocchio_and_mujoco_agree_on_tip_pose(robot: RobotModel) -> None:
    mj_model = mujoco.MjModel.from_xml_path(str(robot.description.urdf_path))
    mj_data = mujoco.MjData(mj_model)
    tip_body = mj_model.body(robot.description.tip_frame).id
    worst_m = worst_rad = 0.0
    for q in _random_qs(robot, 200, seed=0):
        robot.update(q)
        mj_data.qpos[:] = q
        mujoco.mj_kinematics(mj_model, mj_data)
        worst_m = max(worst_m, np.abs(robot.tip_position() - mj_data.xpos[tip_body]).max())
        R_err = robot.tip_rotation().T @ mj_data.xmat[tip_body].reshape(3, 3)
        # |sin(angle)| from the skew part: accurate for small angles, unlike arccos.
        skew = (R_err - R_err.T) / 2.0
        worst_rad = max(worst_rad, np.linalg.norm([skew[2, 1], skew[0, 2], skew[1, 0]]))
        assert np.trace(R_err) > 0.0  # rules out a half-turn, where sin is small too
    assert worst_m <= 1e-9
    assert worst_rad <= 1e-9
    assert mj_model.nq == robot.nq


def _central_difference(f, q: np.ndarray, h: float = 1e-6) -> np.ndarray:
    cols = []
    for j in range(q.size):
        dq = np.zeros_like(q)
        dq[j] = h
        cols.append((f(q + dq) - f(q - dq)) / (2 * h))
    return np.stack(cols, axis=-1)


def test_jacobians_match_finite_differences(robot: RobotModel) -> None:
    rng = np.random.default_rng(1)
    trocar = robot.description.trocar_in_base
    for q in _random_qs(robot, 20, seed=2):
        n_caps = len(robot.capsule_names)
        normals = rng.normal(size=(n_caps, 3))
        normals /= np.linalg.norm(normals, axis=1, keepdims=True)
        u = rng.uniform(size=n_caps)

        def witness(qq, u=u):
            robot.update(qq)
            seg = robot.capsule_segments()
            return seg[:, 0] + u[:, None] * (seg[:, 1] - seg[:, 0])

        robot.update(q)
        p = witness(q)
        robot.update(q)
        rows = robot.distance_rows(np.arange(n_caps), p, normals)
        tip_J = robot.tip_jacobian()
        _, rcm_J = robot.rcm(trocar)

        fd_points = _central_difference(witness, q)  # (S,3,nq)
        fd_rows = np.einsum("si,sij->sj", normals, fd_points)
        fd_tip = _central_difference(lambda qq: (robot.update(qq), robot.tip_position())[1], q)
        fd_rcm = _central_difference(lambda qq: (robot.update(qq), robot.rcm(trocar)[0])[1], q)
        assert np.abs(rows - fd_rows).max() < 1e-8
        assert np.abs(tip_J[:3] - fd_tip).max() < 1e-8
        assert np.abs(rcm_J - fd_rcm).max() < 1e-8


def test_home_configuration_puts_the_shaft_through_the_trocar(robot: RobotModel) -> None:
    robot.update(robot.home_q)
    r, _ = robot.rcm(robot.description.trocar_in_base)
    assert np.linalg.norm(r[:2]) < 1e-9
    assert 0.0 < r[2] < 0.40  # the trocar lies on the shaft, between base and tip


def test_ik_reaches_a_goal_with_the_rcm_held(robot: RobotModel) -> None:
    trocar = robot.description.trocar_in_base
    goal = trocar + np.array([0.05, -0.03, -0.2])
    result = solve_tip_ik(robot, goal, trocar, robot.home_q)
    assert result.converged
    robot.update(result.q)
    assert np.linalg.norm(robot.tip_position() - goal) < 1e-8
    assert np.all(result.q >= robot.q_lower) and np.all(result.q <= robot.q_upper)


def test_a_users_own_urdf_loads(tmp_path) -> None:
    urdf = tmp_path / "two_link.urdf"
    urdf.write_text(
        """<robot name="two"><link name="base"/><link name="l1"/><link name="l2"/>
        <link name="sb"/><link name="tip"/>
        <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/>
        <axis xyz="0 0 1"/><limit lower="-3" upper="3" velocity="1" effort="1"/></joint>
        <joint name="j2" type="revolute"><parent link="l1"/><child link="l2"/>
        <origin xyz="0 0 0.3"/><axis xyz="0 1 0"/>
        <limit lower="-2" upper="2" velocity="1" effort="1"/></joint>
        <joint name="f1" type="fixed"><parent link="l2"/><child link="sb"/>
        <origin xyz="0 0 0.1"/></joint>
        <joint name="f2" type="fixed"><parent link="sb"/><child link="tip"/>
        <origin xyz="0 0 0.2"/></joint></robot>"""
    )
    capsules = (
        CapsuleSpec("l1", "l1", np.zeros(3), np.array([0, 0, 0.3]), 0.03),
        CapsuleSpec("shaft", "sb", np.zeros(3), np.array([0, 0, 0.2]), 0.004),
    )
    robot = RobotModel.from_urdf(urdf, tip_frame="tip", shaft_base_frame="sb", capsules=capsules)
    robot.update(np.zeros(2))
    np.testing.assert_allclose(robot.tip_position(), [0, 0, 0.6], atol=1e-12)
    assert robot.capsule_segments().shape == (2, 2, 3)
    with pytest.raises(RobotModelError, match="frame 'nope'"):
        RobotModel.from_urdf(urdf, tip_frame="nope", shaft_base_frame="sb", capsules=capsules)
    with pytest.raises(RobotModelError, match="shaft"):
        RobotModel.from_urdf(urdf, tip_frame="tip", shaft_base_frame="sb", capsules=capsules[:1])


_ODD_URDF = """<robot name="odd"><link name="base"/><link name="l1"/><link name="l2"/>
<link name="l3"/><link name="sb"/><link name="tip"/>
<joint name="j1" type="revolute"><parent link="base"/><child link="l1"/>
<origin xyz="0.1 0 0.2" rpy="0.3 -0.2 0.5"/><axis xyz="0 0.6 0.8"/>
<limit lower="-3" upper="3" velocity="1" effort="1"/></joint>
<joint name="j2" type="prismatic"><parent link="l1"/><child link="l2"/>
<origin xyz="0 0.05 0.3" rpy="0 0.4 0"/><axis xyz="1 0 0"/>
<limit lower="-0.2" upper="0.2" velocity="1" effort="1"/></joint>
<joint name="j3" type="revolute"><parent link="l2"/><child link="l3"/>
<origin xyz="0 0 0.1"/><axis xyz="0 0 -1"/>
<limit lower="-2" upper="2" velocity="1" effort="1"/></joint>
<joint name="f1" type="fixed"><parent link="l3"/><child link="sb"/>
<origin xyz="0 0 0.1" rpy="0.1 0.2 0.3"/></joint>
<joint name="f2" type="fixed"><parent link="sb"/><child link="tip"/>
<origin xyz="0 0 0.2"/></joint></robot>"""


def test_compiled_kinematics_equal_pinocchios(robot: RobotModel, tmp_path) -> None:
    """The chain kernel against Pinocchio's own forward kinematics and WORLD Jacobians,
    on the Panda and on an arm with an unaligned revolute axis, a prismatic joint, a
    negative axis and fixed joints with rotations."""
    urdf = tmp_path / "odd.urdf"
    urdf.write_text(_ODD_URDF)
    odd = RobotModel.from_urdf(
        urdf, tip_frame="tip", shaft_base_frame="sb",
        capsules=(CapsuleSpec("shaft", "sb", np.zeros(3), np.array([0, 0, 0.2]), 0.004),),
    )  # fmt: skip
    for model in (robot, odd):
        m, d = model.model, model.model.createData()
        tip, shaft = model.tip_frame_id, model.shaft_frame_id
        for q in _random_qs(model, 50, seed=3):
            model.update(q)
            pin.computeJointJacobians(m, d, q)
            pin.updateFramePlacements(m, d)
            np.testing.assert_allclose(model.J_world, d.J, rtol=0, atol=1e-12)
            np.testing.assert_allclose(model.tip_position(), d.oMf[tip].translation, atol=1e-12)
            np.testing.assert_allclose(model.tip_rotation(), d.oMf[tip].rotation, atol=1e-12)
            R, p = model.shaft_pose()
            np.testing.assert_allclose(R, d.oMf[shaft].rotation, atol=1e-12)
            np.testing.assert_allclose(p, d.oMf[shaft].translation, atol=1e-12)
            J_tip = pin.getFrameJacobian(m, d, tip, pin.LOCAL_WORLD_ALIGNED)
            np.testing.assert_allclose(model.tip_jacobian(), J_tip, atol=1e-12)


def test_bad_inputs_raise_typed_errors(robot: RobotModel, tmp_path) -> None:
    with pytest.raises(RobotModelError, match="radius"):
        CapsuleSpec("c", "panda_link1", np.zeros(3), np.ones(3), -0.1)
    with pytest.raises(RobotModelError, match="finite"):
        CapsuleSpec("c", "panda_link1", np.array([np.nan, 0, 0]), np.ones(3), 0.1)
    with pytest.raises(InvalidInputError):
        robot.check_q(np.zeros(3))
    with pytest.raises(RobotModelError, match="not found"):
        RobotModel.from_toml(tmp_path / "missing.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text('urdf = "x.urdf"\n')
    with pytest.raises(RobotModelError, match="missing key"):
        RobotModel.from_toml(bad)


@pytest.mark.parametrize(
    "q", [np.zeros(3), np.zeros(8), np.full(7, np.nan), [0.0] * 6 + [np.inf], "q", None]
)
def test_update_rejects_a_bad_q_and_keeps_the_last_state(robot: RobotModel, q) -> None:
    # A wrong length used to reach the compiled chain, which read past the array.
    robot.update(robot.home_q)
    tip, segments = robot.tip_position(), robot.capsule_segments().copy()
    with pytest.raises(InvalidInputError, match="joint angles"):
        robot.update(q)
    assert np.array_equal(robot.tip_position(), tip)
    assert np.array_equal(robot.capsule_segments(), segments)


def test_queries_reject_bad_points_with_typed_errors(robot: RobotModel) -> None:
    robot.update(robot.home_q)
    for call in (
        lambda: robot.rcm([0.0, 0.0]),
        lambda: robot.shaft_inside_segment("trocar"),
        lambda: robot.point_velocity_jacobian([1.0, np.nan, 0.0]),
        lambda: robot.distance_rows([99], np.zeros((1, 3)), np.ones((1, 3))),
        lambda: robot.distance_rows([0], np.zeros((1, 3)), np.ones((2, 3))),
        lambda: robot.distance_rows([0.5], np.zeros((1, 3)), np.ones((1, 3))),
    ):
        with pytest.raises(InvalidInputError):
            call()
    rows = robot.distance_rows([0, 1], np.zeros((2, 3)), np.eye(3)[:2])
    assert rows.shape == (2, robot.nq) and np.all(np.isfinite(rows))
    # A list for q is accepted (checked and copied) and gives the array's answer.
    q = robot.home_q + 0.1
    robot.update(q)
    expected = robot.capsule_segments().copy()
    robot.update(robot.home_q)
    robot.update(q.tolist())
    assert np.array_equal(robot.capsule_segments(), expected)


def test_public_rcm_function_matches_the_model(robot: RobotModel) -> None:
    import pinocchio as pin

    from vfix.robot import rcm_error_and_jacobian

    trocar = robot.description.trocar_in_base
    for q in _random_qs(robot, 10, seed=3):
        robot.update(q)
        r_model, J_model = robot.rcm(trocar)
        m, d, f = robot.model, robot.data, robot.shaft_frame_id
        pin.computeJointJacobians(m, d, q)
        pin.updateFramePlacements(m, d)
        J_lwa = pin.getFrameJacobian(m, d, f, pin.LOCAL_WORLD_ALIGNED)
        r, J = rcm_error_and_jacobian(d.oMf[f].rotation, d.oMf[f].translation, J_lwa, trocar)
        np.testing.assert_allclose(r, r_model, atol=1e-14)
        np.testing.assert_allclose(J, J_model, atol=1e-13)


@pytest.mark.parametrize("how", ["pickle", "deepcopy"])
def test_a_copied_model_computes_on_its_own_buffers(robot: RobotModel, how) -> None:
    # The compiled chain is bound to the model's buffers: a copy must bind its own, or
    # updating it would write the original's (or, unpickled, not run at all).
    copied = pickle.loads(pickle.dumps(robot)) if how == "pickle" else copy.deepcopy(robot)
    q = robot.home_q + 0.1
    robot.update(robot.home_q)
    tip_home = robot.tip_position()
    copied.update(q)
    assert np.array_equal(robot.tip_position(), tip_home)
    robot.update(q)
    assert np.array_equal(copied.tip_position(), robot.tip_position())
    assert np.array_equal(copied.J_world, robot.J_world)


def test_a_complex_configuration_is_refused_not_truncated(robot: RobotModel) -> None:
    with pytest.raises(InvalidInputError):
        robot.check_q(robot.home_q + 0.1j)


def test_the_home_configuration_is_a_copy_no_one_can_write(robot: RobotModel) -> None:
    # `q = robot.home_q; q += dq` moved the description's home and the QP filter's
    # posture target with it.
    with pytest.raises(ValueError, match="read-only"):
        robot.home_q[0] += 0.1
    assert not np.shares_memory(robot.home_q, robot.description.home_q)
