"""The ``ik`` controller: holding, frames, limits, gripper, and the registry factory."""

import numpy as np
import pytest

from core import geometry as geo
from core.errors import CompatibilityError
from core.registry import BuildContext
from core.values import OdometryReading, PreviewTargets, RobotState
from embodiments.umi_gripper.embodiment import UmiGripper
from embodiments.ur5e import description as ur
from embodiments.ur5e.embodiment import UR5e
from embodiments.ur5e.ik.config import IKOptions
from embodiments.ur5e.ik.controller import IKController, build_ik_controller


@pytest.fixture()
def ur5e():
    return UR5e()


@pytest.fixture()
def controller(ur5e):
    return build_ik_controller(IKOptions(), BuildContext(embodiment=ur5e))


def state_at(controller, q, t=0.0, width=0.04):
    return RobotState(t, np.asarray(q, float), np.zeros(6), np.zeros(6), controller.solver.forward(q), width)


def preview(T_task_tcp, t=0.0, width=0.04, offset=0.01):
    return PreviewTargets(t, np.array([t + offset]), np.asarray(T_task_tcp)[None], np.array([width]))


def test_holds_while_there_is_no_trajectory(controller):
    q = ur.HOME_Q + 0.1
    controller.reset(state_at(controller, q))
    odo = OdometryReading(0.0, np.eye(4), True)
    for k in range(3):
        cmd = controller.step(state_at(controller, q + 0.01 * k, t=0.02 * k), odo, None)
        np.testing.assert_array_equal(cmd.position, q)
        np.testing.assert_array_equal(cmd.velocity, np.zeros(6))
        assert cmd.hold and cmd.gripper_width == pytest.approx(0.04)


def test_uses_odometry_to_bring_the_target_into_the_base_frame(controller):
    """Base placed anywhere in the task frame: the TCP reaches inv(T_task_base) @ T_task_tcp."""
    T_task_base = geo.make_transform(geo.rotvec_to_matrix(np.array([0.0, 0.0, 1.2])), np.array([1.0, -2.0, 0.7]))
    odo = OdometryReading(0.0, T_task_base, True)
    controller.reset(state_at(controller, ur.HOME_Q))
    T_base_goal = controller.solver.forward(ur.HOME_Q + np.array([0.1, -0.1, 0.1, 0.1, -0.1, 0.1]))
    T_task_goal = T_task_base @ T_base_goal
    for k in range(50):
        cmd = controller.step(state_at(controller, ur.HOME_Q, t=0.02 * k), odo, preview(T_task_goal, t=0.02 * k))
    T_reached = controller.solver.forward(cmd.position)
    assert np.linalg.norm(T_reached[:3, 3] - T_base_goal[:3, 3]) < 1e-3
    assert geo.geodesic_angle(T_reached[:3, :3], T_base_goal[:3, :3]) < np.deg2rad(0.1)


def test_holds_when_odometry_is_invalid(controller):
    controller.reset(state_at(controller, ur.HOME_Q))
    far = controller.solver.forward(ur.HOME_Q + 0.3)
    cmd = controller.step(state_at(controller, ur.HOME_Q), OdometryReading(0.0, np.eye(4), False), preview(far))
    assert cmd.hold
    np.testing.assert_array_equal(cmd.position, ur.HOME_Q)


@pytest.mark.parametrize("rate", [50.0, 125.0])
def test_joint_speed_stays_within_the_limits(ur5e, rate):
    controller = IKController(ur5e.arm_kinematics(), IKOptions(rate_hz=rate), ur5e.gripper_range)
    controller.reset(state_at(controller, ur.HOME_Q))
    odo = OdometryReading(0.0, np.eye(4), True)
    far = controller.solver.forward(ur.HOME_Q + np.array([2.0, -1.0, 1.0, 1.5, 1.0, -2.0]))
    q_prev = ur.HOME_Q
    for k in range(20):
        cmd = controller.step(state_at(controller, q_prev, t=k / rate), odo, preview(far, t=k / rate))
        assert np.all(np.abs(cmd.position - q_prev) <= ur.VELOCITY_LIMIT / rate + 1e-12)
        np.testing.assert_allclose(cmd.velocity, (cmd.position - q_prev) * rate)
        assert np.all(np.abs(cmd.velocity) <= ur.VELOCITY_LIMIT + 1e-9)
        q_prev = cmd.position
    assert not cmd.hold and controller.rate_hz == rate


def test_preview_offset_defaults_to_half_a_period(ur5e):
    def offset(**options):
        return IKController(ur5e.arm_kinematics(), IKOptions(**options), ur5e.gripper_range).preview_offsets[0]

    assert offset(rate_hz=50.0) == pytest.approx(0.01)
    assert offset(rate_hz=125.0) == pytest.approx(0.004)
    assert offset(lookahead_s=0.1) == pytest.approx(0.1)


def test_gripper_width_is_clipped_to_the_range(controller):
    controller.reset(state_at(controller, ur.HOME_Q))
    odo = OdometryReading(0.0, np.eye(4), True)
    T = controller.solver.forward(ur.HOME_Q)
    assert controller.step(state_at(controller, ur.HOME_Q), odo, preview(T, width=0.2)).gripper_width == 0.085
    assert controller.step(state_at(controller, ur.HOME_Q), odo, preview(T, width=-0.1)).gripper_width == 0.0


def test_factory_refuses_an_embodiment_without_a_kinematic_model():
    with pytest.raises(CompatibilityError, match="pinocchio model"):
        build_ik_controller(IKOptions(), BuildContext(embodiment=UmiGripper()))


def test_options_forbid_unknown_fields():
    from pydantic import ValidationError

    with pytest.raises(ValidationError):
        IKOptions(rate=50.0)


def test_the_acceleration_limit_bounds_joint_acceleration_and_still_reaches_the_target(ur5e):
    """A TCP target 0.2 rad per joint away, a jump: unlimited, the first step moves at the
    velocity limit at once; with 4 rad/s², no step changes a joint velocity by more than
    4 * dt, and the TCP still gets there."""
    odo = OdometryReading(0.0, np.eye(4), True)
    goal_q = ur.HOME_Q + np.array([0.2, -0.2, 0.2, 0.2, -0.2, 0.2])
    for limit in (None, 4.0):
        controller = IKController(ur5e.arm_kinematics(), IKOptions(acceleration_limit=limit), ur5e.gripper_range)
        controller.reset(state_at(controller, ur.HOME_Q))
        T_goal = controller.solver.forward(goal_q)
        velocity = np.zeros(6)
        dv = []
        for k in range(150):
            cmd = controller.step(state_at(controller, ur.HOME_Q, t=k / 50.0), odo, preview(T_goal, t=k / 50.0))
            dv.append(np.abs(cmd.velocity - velocity).max())
            velocity = cmd.velocity
        reached = controller.solver.forward(cmd.position)
        assert np.linalg.norm(reached[:3, 3] - T_goal[:3, 3]) < 1e-3
        if limit is None:
            assert dv[0] > 10 * 4.0 / 50.0
        else:
            assert max(dv) <= limit / 50.0 + 1e-9


def test_a_blocked_arm_commands_at_most_max_tcp_error_past_where_it_is(ur5e):
    """The measured TCP stays put (an obstacle), the target is 5 cm and 0.5 rad beyond it:
    without the limit the joint target runs all the way there; with max_tcp_error_m = 1 cm
    (0.2 rad) the commanded TCP stays within 1 cm / 0.2 rad of the measured one, on the way."""
    odo = OdometryReading(0.0, np.eye(4), True)
    blocked = ur.HOME_Q
    for limit in (None, 0.01):
        controller = IKController(
            ur5e.arm_kinematics(), IKOptions(max_tcp_error_m=limit, max_tcp_error_rad=0.2), ur5e.gripper_range
        )
        state = state_at(controller, blocked)
        turn = geo.rotvec_to_matrix(np.array([0.0, 0.5, 0.0]))
        T_goal = state.T_base_tcp @ geo.make_transform(turn, np.array([0.0, 0.0, 0.05]))
        controller.reset(state)
        for k in range(50):
            cmd = controller.step(state_at(controller, blocked, t=k / 50.0), odo, preview(T_goal, t=k / 50.0))
        T_cmd = controller.solver.forward(cmd.position)
        distance = np.linalg.norm(T_cmd[:3, 3] - state.T_base_tcp[:3, 3])
        angle = geo.geodesic_angle(T_cmd[:3, :3], state.T_base_tcp[:3, :3])
        if limit is None:
            assert distance == pytest.approx(0.05, abs=1e-3) and angle == pytest.approx(0.5, abs=1e-3)
        else:
            assert distance == pytest.approx(0.01, abs=1e-4) and angle == pytest.approx(0.2, abs=1e-3)
            towards = (T_cmd[:3, 3] - state.T_base_tcp[:3, 3]) @ (T_goal[:3, 3] - state.T_base_tcp[:3, 3])
            assert towards / (distance * 0.05) > 0.999


def test_max_tcp_error_needs_a_positive_length():
    with pytest.raises(ValueError, match="max_tcp_error_m"):
        IKOptions(max_tcp_error_m=0.0)
