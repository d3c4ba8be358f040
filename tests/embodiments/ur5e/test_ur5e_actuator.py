"""The UR5e actuator: what it writes into MuJoCo, its motor delay, servo stability."""

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from core.sim.scene import compile_scene
from core.values import JointCommand
from embodiments.ur5e import description as ur
from embodiments.ur5e.config import UR5eOptions
from embodiments.ur5e.demo_scene import PedestalScene
from embodiments.ur5e.embodiment import UR5e


def setup(options=None):
    emb = UR5e(options)
    model, data = compile_scene(PedestalScene(), emb)
    act = emb.make_actuator(model, data)
    act.set_joint_positions(ur.HOME_Q, 0.04)
    act.reset(ur.HOME_Q, 0.04)
    return emb, model, data, act


def test_writes_position_targets_with_feed_forward():
    _, model, data, act = setup()
    q = ur.HOME_Q + 0.1
    qd = np.array([0.5, -0.5, 0.2, 1.0, -1.0, 0.3])
    tau = np.array([10.0, -5.0, 2.0, 1.0, -1.0, 0.5])
    act.set_command(JointCommand(data.time, q, qd, tau, 0.06))
    act.apply()
    ids = [model.actuator(n).id for n in ur.JOINT_NAMES]
    np.testing.assert_allclose(data.ctrl[ids], q + ur.SERVO_KV / ur.SERVO_KP * qd + tau / ur.SERVO_KP)
    assert data.ctrl[model.actuator("gripper").id] == pytest.approx(0.06)
    # the servo force this gives at the current state: kp (q* - q) + kv (qd* - qd) + tau
    mujoco.mj_forward(model, data)
    expected = ur.SERVO_KP * (q - ur.HOME_Q) + ur.SERVO_KV * qd + tau
    np.testing.assert_allclose(data.actuator_force[ids], np.clip(expected, -ur.EFFORT_LIMIT, ur.EFFORT_LIMIT), rtol=1e-9)


def test_targets_beyond_the_limits_are_clipped():
    _, model, data, act = setup()
    act.set_command(JointCommand(data.time, np.full(6, 10.0), np.full(6, 10.0), np.zeros(6), 0.04))
    act.apply()
    ids = [model.actuator(n).id for n in ur.JOINT_NAMES]
    np.testing.assert_allclose(data.ctrl[ids], 2 * np.pi + ur.SERVO_KV / ur.SERVO_KP * np.pi)


def test_motor_delay_postpones_commands():
    _, model, data, act = setup(UR5eOptions(motor_delay_s=0.05))
    ids = [model.actuator(n).id for n in ur.JOINT_NAMES]
    act.set_command(JointCommand(data.time, ur.HOME_Q + 0.2, np.zeros(6), np.zeros(6), 0.04))
    applied = []
    for _ in range(20):  # 0.1 s
        act.apply()
        applied.append(data.ctrl[ids[0]])
        mujoco.mj_step(model, data)
    applied = np.array(applied)
    assert np.all(applied[:10] == pytest.approx(ur.HOME_Q[0]))  # t = 0 .. 0.045 s: the old target
    assert np.all(applied[10:] == pytest.approx(ur.HOME_Q[0] + 0.2))  # from t = 0.05 s


@pytest.mark.parametrize("integrator", [mujoco.mjtIntegrator.mjINT_EULER, mujoco.mjtIntegrator.mjINT_IMPLICITFAST])
def test_servo_settles_after_a_step(integrator):
    """A 0.2 rad step on every joint: stable under explicit Euler at 5 ms, settled within 1 s."""
    _, model, data, act = setup()
    model.opt.integrator = integrator
    q_goal = ur.HOME_Q + 0.2
    act.set_command(JointCommand(data.time, q_goal, np.zeros(6), np.zeros(6), 0.04))
    for _ in range(200):
        act.apply()
        mujoco.mj_step(model, data)
    state = act.read_state(data.time)
    assert np.all(np.isfinite(state.q))
    assert np.abs(state.q - q_goal).max() < 1e-3 and np.abs(state.qd).max() < 1e-2


def test_state_reads_the_tcp_in_the_base_frame():
    emb, model, data, act = setup()
    state = act.read_state(data.time)
    np.testing.assert_allclose(state.q, ur.HOME_Q, atol=1e-12)
    kin = emb.arm_kinematics()
    data_pin = kin.model.createData()
    pin.framesForwardKinematics(kin.model, data_pin, ur.HOME_Q)
    np.testing.assert_allclose(state.T_base_tcp, data_pin.oMf[kin.model.getFrameId("tcp")].homogeneous, atol=1e-9)
    assert state.gripper_width == pytest.approx(0.04)
