"""The safety layer's checks in isolation, on the UMI gripper embodiment."""

from __future__ import annotations

import numpy as np
import pytest

from core import geometry as geo
from core.runtime.safety import SafetyConfig, SafetyLayer
from core.values import JointCommand, OdometryReading, PreviewTargets, RobotState
from embodiments.umi_gripper.embodiment import UmiGripper, pose_to_q

T_TCP = geo.make_transform(np.diag([1.0, -1.0, -1.0]), np.array([0.4, 0.0, 0.3]))


def state(t=0.0, T=T_TCP, width=0.05):
    q = pose_to_q(T)
    return RobotState(t, q, np.zeros(7), np.zeros(7), T, width)


def odom(t=0.0, valid=True, age=0.0, T=None):
    return OdometryReading(t - age, np.eye(4) if T is None else T, valid, age)


def preview(t, T, width=0.05):
    return PreviewTargets(t, np.array([t]), T[None], np.array([width]))


def offset(dx=0.0, dy=0.0, dz=0.0):
    return geo.make_transform(np.eye(3), np.array([dx, dy, dz])) @ T_TCP


@pytest.fixture
def layer():
    return SafetyLayer(SafetyConfig(), UmiGripper())


def test_start_gate_holds_until_near(layer):
    d = layer.check(state(), odom(), preview(0.0, offset(dx=0.2)))
    assert d.hold and d.reason.startswith("start gate")
    d = layer.check(state(0.02), odom(0.02), preview(0.02, offset(dx=0.05)))
    assert not d.hold and layer.started


def test_stale_and_invalid_odometry_hold(layer):
    assert layer.check(state(), odom(valid=False), preview(0.0, T_TCP)).reason.startswith("odometry invalid")
    d = layer.check(state(1.0), odom(1.0, age=0.31), preview(1.0, T_TCP))
    assert d.hold and "stale odometry" in d.reason


def test_target_jump_latches_an_emergency_hold(layer):
    assert not layer.check(state(), odom(), preview(0.0, T_TCP)).hold
    d = layer.check(state(0.02), odom(0.02), preview(0.02, offset(dx=0.6)))
    assert d.hold and "emergency hold" in d.reason
    # latched: even a good target later keeps holding
    assert layer.check(state(0.04), odom(0.04), preview(0.04, T_TCP)).hold


def test_non_finite_target_holds(layer):
    bad = T_TCP.copy()
    bad[0, 3] = np.nan
    assert layer.check(state(), odom(), preview(0.0, bad)).reason == "non-finite target"


def test_relative_target_is_clipped_per_axis():
    layer = SafetyLayer(SafetyConfig(start_gate=False, max_relative_target_m=(0.05, 0.05, 0.05)), UmiGripper())
    d = layer.check(state(), odom(), preview(0.0, offset(dx=0.3, dy=-0.02)))
    assert not d.hold
    np.testing.assert_allclose(d.preview.T_task_tcp[0][:3, 3], T_TCP[:3, 3] + [0.05, -0.02, 0.0])


def test_odometry_jump_holds_then_settles(layer):
    layer.check(state(), odom(), preview(0.0, T_TCP))
    jumped = geo.make_transform(np.eye(3), np.array([0.1, 0.0, 0.0]))
    d = layer.check(state(0.02), odom(0.02, T=jumped), preview(0.02, T_TCP))
    assert d.hold and d.reason.startswith("odometry jumped")
    assert layer.check(state(0.3), odom(0.3, T=jumped), preview(0.3, T_TCP)).hold  # still settling
    assert not layer.check(state(0.6), odom(0.6, T=jumped), preview(0.6, T_TCP)).hold


def test_watchdog_holds_when_the_policy_goes_quiet(layer):
    layer.trajectory_received(0.0)
    assert not layer.check(state(0.5), odom(0.5), preview(0.5, T_TCP)).hold
    d = layer.check(state(1.2), odom(1.2), preview(1.2, T_TCP))
    assert d.hold and d.reason.startswith("policy watchdog")


def test_limit_clips_joints_velocity_and_gripper():
    class Limited(UmiGripper):
        gripper_max_speed = 0.1  # m/s, as the ARX5

        def joint_velocity_limits(self):
            return np.full(7, 1.0)

    layer = SafetyLayer(SafetyConfig(), Limited())
    s = state()
    target = s.q.copy()
    target[0] += 1.0  # 1 m in one step
    out = layer.limit(JointCommand(0.0, target, np.zeros(7), np.zeros(7), 0.0), s)
    assert out.position[0] == pytest.approx(s.q[0] + 0.02)  # 1 m/s * 0.02 s
    assert out.gripper_width == pytest.approx(0.05 - 0.002)  # 0.1 m/s * 0.02 s
    far = s.q.copy()
    far[1] = 100.0
    layer2 = SafetyLayer(SafetyConfig(), UmiGripper())
    assert layer2.limit(JointCommand(0.0, far, np.zeros(7), np.zeros(7), 0.05), s).position[1] == 5.0


def test_non_finite_command_becomes_a_hold(layer):
    s = state()
    bad = s.q.copy()
    bad[2] = np.inf
    out = layer.limit(JointCommand(0.0, bad, np.zeros(7), np.zeros(7), 0.05), s)
    assert out.hold and np.allclose(out.position, s.q)
