"""placo_wbc in closed loop on the floor scene: tracking, planted feet, limits, delay compensation."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from core import geometry as geo
from embodiments.go2_arx5.floor import floor_scene
from embodiments.go2_arx5.placo_wbc.config import PlacoWbcOptions
from embodiments.go2_arx5.placo_wbc.controller import PlacoWbc
from embodiments.go2_arx5.placo_wbc.floor_run import converged_ik, push_walk, run

CONTROL_HZ = 50


def _run(target_offset, duration_s, options=None, target_rotvec=None):
    """The start TCP pose moved by ``target_offset(t)`` [m] (world) and turned by
    ``target_rotvec(t)`` [rad] (world axes, optional)."""
    scene = floor_scene()
    controller = PlacoWbc(options, embodiment=scene.embodiment)
    T0 = scene.actuator.T_world_tcp()

    def target(t):
        T = T0.copy()
        T[:3, 3] += target_offset(t)
        if target_rotvec is not None:
            T[:3, :3] = geo.rotvec_to_matrix(target_rotvec(t)) @ T0[:3, :3]
        return T

    return scene, controller, run(scene, controller, target, duration_s)


def _circle_xz(radius=0.1, period=4.0):
    w = 2.0 * np.pi / period
    return lambda t: np.array([radius * (1.0 - np.cos(w * t)), 0.0, radius * np.sin(w * t)])


def _foot_slide(log) -> float:
    feet = np.array(log.feet)
    return float(np.linalg.norm(feet - feet[0], axis=2).max())


def _assert_within_limits(scene, log):
    lo, hi = scene.embodiment.joint_limits()
    cmd = np.array([c.position for c in log.commands])
    assert np.all(cmd >= lo - 1e-9) and np.all(cmd <= hi + 1e-9)
    q = np.array(log.q)
    assert np.all(q >= lo - 0.01) and np.all(q <= hi + 0.01)  # MuJoCo limits are soft: 10 mrad
    for c in log.commands:
        assert np.all(np.isfinite(c.position)) and np.all(np.isfinite(c.velocity)) and np.all(np.isfinite(c.torque))


def test_static_target_10_cm_ahead():
    scene, controller, log = _run(lambda t: np.array([0.10, 0.0, 0.0]), 3.0)
    pos, orn = log.position_errors(), np.degrees(log.orientation_errors())
    assert not any(c.hold for c in log.commands), controller.last_hold_reason
    assert pos[-25:].max() < 0.01  # last 0.5 s within 1 cm (measured about 0.3 cm)
    assert orn[-25:].max() < 2.0
    assert _foot_slide(log) < 0.01
    assert min(log.base_height) > 0.25
    _assert_within_limits(scene, log)


def test_slow_circle():
    scene, controller, log = _run(_circle_xz(), 5.0)
    pos, orn = log.position_errors()[CONTROL_HZ:], np.degrees(log.orientation_errors())[CONTROL_HZ:]
    assert not any(c.hold for c in log.commands), controller.last_hold_reason
    assert pos.mean() < 0.01 and pos.max() < 0.02  # measured about 0.34 / 0.71 cm
    assert orn.mean() < 1.5 and orn.max() < 3.0
    assert _foot_slide(log) < 0.01
    _assert_within_limits(scene, log)


def test_previewing_the_motor_delay_reduces_the_tracking_error():
    errors = {}
    for delay in (0.0, 0.02):
        _, _, log = _run(_circle_xz(), 5.0, PlacoWbcOptions(motor_delay_s=delay))
        errors[delay] = log.position_errors()[CONTROL_HZ:].mean()
    assert errors[0.02] < 0.8 * errors[0.0], errors


def _swing(options, amplitude_m=0.1, pitch_rad=0.8, period_s=1.0, duration_s=3.0):
    """A forward swing that also pitches the gripper by 0.8 rad: too fast for the arm to follow
    both (the pitch alone needs 5 rad/s of wrist speed). Mean position [m] and orientation [deg]
    errors after the first second."""
    w = 2.0 * np.pi / period_s
    _, _, log = _run(lambda t: np.array([amplitude_m * np.sin(w * t), 0.0, 0.0]), duration_s, options,
                     target_rotvec=lambda t: np.array([0.0, pitch_rad * np.sin(w * t), 0.0]))  # fmt: skip
    return log.position_errors()[CONTROL_HZ:].mean(), np.degrees(log.orientation_errors())[CONTROL_HZ:].mean()


def test_a_low_orientation_weight_lets_the_position_go_first_in_a_fast_swing():
    """Why the default orientation weight is 0.1: where the arm cannot follow both, the TCP's
    position is kept closer (measured 6.9 against 11.9 cm) and its orientation less (13.9
    against 9.7 deg)."""
    pos_low, orn_low = _swing(PlacoWbcOptions(tcp_orientation_weight=0.1))
    pos_high, orn_high = _swing(PlacoWbcOptions(tcp_orientation_weight=0.3))
    assert pos_low < 0.8 * pos_high, (pos_low, pos_high)
    assert orn_low > orn_high, (orn_low, orn_high)


def _held_against_a_push(options, force_n=(-20.0, 0.0, 0.0), duration_s=4.0, controller_out=None):
    """Mean TCP position error [m] over the last second, the target 10 cm ahead and a steady
    force ``force_n`` [N] (world) on the gripper, as a kettlebell pushes back on the hand. The
    feet get non-creeping friction (elliptic cones, ``impratio`` 100): with MuJoCo's defaults
    they creep backwards under a steady load and the robot is pushed away whatever the arm does."""
    scene = floor_scene()
    scene.model.opt.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    scene.model.opt.impratio = 100.0
    controller = PlacoWbc(options, embodiment=scene.embodiment)
    if controller_out is not None:
        controller_out.append(controller)
    T0 = scene.actuator.T_world_tcp()
    T0[0, 3] += 0.10
    scene.data.xfrc_applied[scene.model.body("gripper").id, :3] = force_n
    log = run(scene, controller, lambda t: T0, duration_s)
    assert not any(c.hold for c in log.commands), controller.last_hold_reason
    _assert_within_limits(scene, log)
    return float(log.position_errors()[-CONTROL_HZ:].mean())


def test_arm_integral_action_holds_the_hand_against_a_steady_push():
    """The PD arm gives under a 20 N push (its wrist: kp 20 N m/rad); integral action on the
    arm joints brings the hand most of the way back (measured 16.8 cm without it, 7.9 cm with
    5 / s; the rest is the legs and body giving)."""
    without = _held_against_a_push(PlacoWbcOptions())
    with_integral = _held_against_a_push(PlacoWbcOptions(arm_integral_gain_1_s=5.0))
    assert without > 0.10, without
    assert with_integral < 0.6 * without, (with_integral, without)


def test_the_hand_force_estimate_reads_a_steady_push_and_the_legs_then_hold_it():
    """The arm's torques give the 20 N on the gripper (measured -19.7, 0, -0.4 N), and with the
    legs' static torques holding it the body no longer gives way: the hand stays 1.0 cm off its
    target instead of 7.9 cm (arm integral 5 / s in both)."""
    controllers = []
    without = _held_against_a_push(PlacoWbcOptions(arm_integral_gain_1_s=5.0))
    held = _held_against_a_push(PlacoWbcOptions(arm_integral_gain_1_s=5.0, hand_force_feedforward=True),
                                controller_out=controllers)  # fmt: skip
    np.testing.assert_allclose(controllers[0].hand_force.force, [-20.0, 0.0, 0.0], atol=2.0)
    assert held < 0.3 * without, (held, without)


def test_the_hand_force_estimate_is_near_zero_without_a_load():
    scene = floor_scene()
    controller = PlacoWbc(PlacoWbcOptions(hand_force_feedforward=True), embodiment=scene.embodiment)
    T0 = scene.actuator.T_world_tcp()
    run(scene, controller, lambda t: T0, 2.0)
    assert np.linalg.norm(controller.hand_force.force) < 2.0, controller.hand_force.force


def test_the_arm_integral_is_capped_frozen_in_a_hold_and_leaves_the_legs_alone():
    scene = floor_scene()
    controller = PlacoWbc(PlacoWbcOptions(arm_integral_gain_1_s=5.0, arm_integral_limit_rad=0.1),
                          embodiment=scene.embodiment)  # fmt: skip
    controller.reset(scene.actuator.read_state(0.0))
    q_ik = scene.embodiment.default_joint_positions()
    q_measured = q_ik - 0.5  # every joint 0.5 rad short of the IK
    out = controller._with_arm_integral(q_ik, q_measured, frozen=False)
    arm = scene.embodiment.arm_joints
    np.testing.assert_allclose(out[:12], q_ik[:12])
    np.testing.assert_allclose(controller._arm_integral, 5.0 * controller.dt * 0.5)  # gain x dt x error [rad]
    np.testing.assert_allclose(out[arm], np.clip(q_ik[arm] + 0.05, *(b[arm] for b in scene.embodiment.joint_limits())))
    for _ in range(20):
        out = controller._with_arm_integral(q_ik, q_measured, frozen=False)
    np.testing.assert_allclose(controller._arm_integral, 0.1)
    held = controller._with_arm_integral(q_ik, q_measured + 1.0, frozen=True)
    np.testing.assert_allclose(controller._arm_integral, 0.1)
    lo, hi = scene.embodiment.joint_limits()
    assert np.all(held[arm] >= lo[arm]) and np.all(held[arm] <= hi[arm])


def test_feedforward_and_velocity_targets_are_sent():
    scene, controller, log = _run(_circle_xz(), 1.0)
    cmd = log.commands[-1]
    assert np.abs(cmd.torque[:12]).max() > 1.0  # static leg torques [N m]
    assert np.abs(cmd.velocity[12:]).max() > 0.01  # the arm moves along the circle [rad/s]
    assert controller.preview_offsets[-1] == pytest.approx(0.02)


def _ik_reach_error(T_target, iterations=300):
    """The IK alone, solved to convergence on the default stance: how far the TCP stays off."""
    _, controller = converged_ik(T_target, iterations)
    return float(np.linalg.norm(controller.ik.frame("tcp")[:3, 3] - T_target[:3, 3]))


def test_the_push_pose_is_in_reach_pointing_down_and_out_of_reach_level():
    """Why the scripted push points the gripper down: finger tips 2.5 cm above the floor, 0.45 m
    ahead of the base, the ARX5 on the Go2 reaches them with the gripper pointing straight down
    but not level."""
    from policies.scripted.poses import tcp_forward
    from policies.scripted.push import PUSH_HEIGHT_M, PUSH_PITCH_RAD

    p = [0.45, 0.0, PUSH_HEIGHT_M]  # the floor scene's world: base above the origin
    assert _ik_reach_error(tcp_forward(0.0, p, PUSH_PITCH_RAD)) < 0.005
    assert _ik_reach_error(tcp_forward(0.0, p)) > 0.04


def _yaw_after_a_loaded_trot(walking_yaw_deadband_rad, force_n=15.0, speed_m_s=0.1, distance_m=0.8):
    """Final base yaw [rad] after the hand, at the push's pose, is carried ``distance_m`` straight
    ahead (+x) while ``force_n`` [N] pushes the gripper back, as the kettlebell does."""
    options = PlacoWbcOptions(stepping=True, gait="trot", arm_integral_gain_1_s=3.0,
                              walking_yaw_deadband_rad=walking_yaw_deadband_rad)  # fmt: skip
    w = push_walk(options, speed_m_s, distance_m, force_n, after_s=1.0)
    assert not w.controller.last_hold_reason.startswith("fallen"), w.controller.last_hold_reason
    T = w.scene.actuator.T_world_base()
    return float(np.arctan2(T[1, 0], T[0, 0]))


def test_a_trot_under_a_hand_load_keeps_facing_its_target():
    """Trotting with 15 N pushing the hand back, the feet slip the body round. When it turned
    back only beyond the 0.35 rad that starts a turn, it ended 0.93 rad (53 deg) off the walking
    direction, the arm reaching sideways (on the push, that is how the hand lost the bell);
    facing the target while walking (``walking_yaw_deadband_rad`` 0, the default) keeps it
    straight (measured 0.04 rad)."""
    assert abs(_yaw_after_a_loaded_trot(0.0)) < 0.2
    assert abs(_yaw_after_a_loaded_trot(0.35)) > 0.5


def test_walking_with_a_heading_share_the_body_comes_to_face_where_the_gripper_faces():
    """The hand carried 0.6 m straight ahead with the gripper facing 0.6 rad (34 deg) to the
    left of that: facing the target (``walking_heading_share`` 0) the body ends straight. With
    a share, each goal yaw turns part of the way to the gripper's heading (a push's line) and
    the base goal lies behind the hand along it, so the walk ends facing the heading
    (measured 0.56 rad with 0.5)."""

    def final_yaw(share):
        options = PlacoWbcOptions(stepping=True, gait="trot", walking_heading_share=share)
        w = push_walk(options, 0.1, 0.6, heading_rad=0.6, after_s=1.0)
        assert not w.controller.last_hold_reason.startswith("fallen"), w.controller.last_hold_reason
        T = w.scene.actuator.T_world_base()
        return float(np.arctan2(T[1, 0], T[0, 0]))

    assert abs(final_yaw(0.0)) < 0.15
    assert abs(final_yaw(0.5) - 0.6) < 0.15
