"""The Go2 + ARX5 in MuJoCo: standing under PD, torque clips, motor delay, gripper, registration."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from pydantic import ValidationError

from core import geometry as geo
from core.capabilities import Capability
from core.values import JointCommand
from embodiments.go2_arx5 import pinocchio_model as pm
from embodiments.go2_arx5 import statics
from embodiments.go2_arx5.config import Go2Arx5Options
from embodiments.go2_arx5.embodiment import Go2Arx5
from embodiments.go2_arx5.floor import base_tilt, floor_scene

N = 18
STEPS_2S = 400  # 2 s at 200 Hz


def _hold(scene, torque=None, steps=STEPS_2S):
    q0 = scene.embodiment.default_joint_positions()
    tau = np.zeros(N) if torque is None else torque
    scene.actuator.set_command(JointCommand(scene.data.time, q0, np.zeros(N), tau, 0.05))
    heights = []
    base = scene.model.body("base").id
    tilt = 0.0
    for _ in range(steps):
        scene.step()
        heights.append(scene.data.xpos[base][2])
        tilt = max(tilt, base_tilt(scene.data, base))
    return np.array(heights), tilt


def test_stands_for_two_seconds_under_pd_alone():
    scene = floor_scene()
    heights, tilt = _hold(scene)
    nominal = scene.embodiment.nominal_base_height()
    assert np.all(np.isfinite(scene.data.qpos)) and np.all(np.isfinite(scene.data.qvel))
    # kp 40 on the legs sags under 18.9 kg: the base settles about 5 cm low but stays up
    assert heights.min() > nominal - 0.07
    assert abs(heights[-1] - heights[-50]) < 1e-3  # settled
    assert tilt < np.radians(10.0)


def test_stands_at_nominal_height_with_static_feedforward():
    scene = floor_scene()
    e = scene.embodiment
    model = e.pinocchio_model()
    q = pm.configuration(e.standing_base_transform(), e.default_joint_positions())
    tau_ff, f = statics.standing_torques(model, model.createData(), q, [model.getFrameId(n) for n in e.foot_frames])
    assert f.reshape(4, 3).sum(axis=0) == pytest.approx([0.0, 0.0, 18.877 * 9.81], abs=1e-6)
    heights, tilt = _hold(scene, tau_ff)
    assert abs(heights[-1] - e.nominal_base_height()) < 0.01
    state = scene.actuator.read_state(scene.data.time)
    assert np.abs(state.q - e.default_joint_positions()).max() < 0.02
    # MuJoCo's settled actuator torques are the static ones the model predicts
    assert np.abs(scene.actuator.last_torque - tau_ff).max() < 0.5
    assert state.T_base_tcp[:3, 3] == pytest.approx([0.39, 0.0, 0.44], abs=0.01)


def test_static_feedforward_on_a_diagonal_pair_carries_the_weight_and_balances_what_two_feet_can():
    """Two feet (a trot) cannot hold the moment about their line: the least-squares forces
    still carry the whole weight on those two feet, and the moments about the other axes."""
    e = Go2Arx5()
    model = e.pinocchio_model()
    data = model.createData()
    q = pm.configuration(e.standing_base_transform(), e.default_joint_positions())
    ids = [model.getFrameId(e.foot_frames[i]) for i in (0, 3)]  # FL, RR
    tau, f = statics.standing_torques(model, data, q, ids)
    assert np.all(np.isfinite(tau)) and np.all(np.isfinite(f))
    assert f.reshape(2, 3).sum(axis=0) == pytest.approx([0.0, 0.0, 18.877 * 9.81], abs=1e-4)
    feet = np.array([data.oMf[i].translation for i in ids])
    line = (feet[1] - feet[0]) / np.linalg.norm(feet[1] - feet[0])
    com = pin.centerOfMass(model, data, q)
    residual = sum(np.cross(p - com, fi) for p, fi in zip(feet, f.reshape(2, 3)))  # about the CoM [N m]
    assert np.linalg.norm(residual - (residual @ line) * line) < 1e-6  # balanced but along the line
    assert abs(residual @ line) > 0.5  # the default CoM is 2.6 cm off the diagonal: about 5 N m left


def test_static_feedforward_with_a_hand_force_balances_it_on_the_feet_and_only_the_named_joints():
    """A force on the hand: the feet's forces carry it too (base rows: weight and F), and with
    ``external_joints`` = the legs, the arm's torques stay the gravity-only ones."""
    e = Go2Arx5()
    model = e.pinocchio_model()
    data = model.createData()
    q = pm.configuration(e.standing_base_transform(), e.default_joint_positions())
    ids = [model.getFrameId(n) for n in e.foot_frames]
    tcp = model.getFrameId("tcp")
    force = np.array([-20.0, 5.0, 3.0])  # on the robot, world axes [N]
    tau0, _ = statics.standing_torques(model, data, q, ids)
    tau, f = statics.standing_torques(model, data, q, ids, (tcp, force))
    assert f.reshape(4, 3).sum(axis=0) + force == pytest.approx([0.0, 0.0, 18.877 * 9.81], abs=1e-6)
    g = pin.computeGeneralizedGravity(model, data, q)
    J_tcp = pin.getFrameJacobian(model, data, tcp, pin.LOCAL_WORLD_ALIGNED)[:3]
    Jc = statics.contact_jacobian(model, data, q, ids)
    np.testing.assert_allclose(J_tcp.T @ force + Jc.T @ f + np.r_[np.zeros(6), tau], g, atol=1e-6)  # static
    legs = slice(0, 12)
    tau_legs, f_legs = statics.standing_torques(model, data, q, ids, (tcp, force), legs)
    np.testing.assert_allclose(tau_legs[legs], tau[legs])
    np.testing.assert_allclose(f_legs, f)
    np.testing.assert_allclose(tau_legs[e.arm_joints], tau0[e.arm_joints], atol=1e-9)
    assert np.abs(tau[e.arm_joints] - tau0[e.arm_joints]).max() > 1.0  # the load does act on the arm


def test_contact_force_solve_gives_numpys_numbers_and_names_a_singular_system():
    """The statics' direct LAPACK solve returns exactly ``np.linalg.solve``'s result (the same
    routine) and refuses a singular system with an error that says what it is."""
    rng = np.random.default_rng(0)
    for _ in range(200):
        A = rng.normal(size=(6, 12))
        M = (A * rng.uniform(0.1, 1.0, 12)) @ A.T
        b = rng.normal(size=6) * 100.0
        np.testing.assert_array_equal(statics._solve(M, b), np.linalg.solve(M, b))
    with pytest.raises(np.linalg.LinAlgError, match="singular contact force system"):
        statics._solve(np.ones((6, 6)), np.ones(6))


@pytest.mark.parametrize("shape", [(6, 6), (6, 3), (3, 6)])
def test_contact_force_least_squares_gives_numpys_numbers(shape):
    """The two-feet statics' direct LAPACK least squares returns exactly ``np.linalg.lstsq``'s
    minimum-norm solution (same routine and cut-off), rank-deficient systems included."""
    rng = np.random.default_rng(1)
    for _ in range(100):
        M = rng.normal(size=shape) * np.array([1e6] * 3 + [1.0] * (shape[0] - 3))[:, None]
        M[-1] = 0.3 * M[0] + 0.7 * M[1] if shape[0] > 3 else M[-1]  # rank-deficient, as on two feet
        b = rng.normal(size=shape[0]) * 100.0
        np.testing.assert_array_equal(statics._least_squares(M, b), np.linalg.lstsq(M, b, rcond=None)[0])


def test_torques_are_clipped_to_the_published_limits():
    scene = floor_scene(Go2Arx5(Go2Arx5Options(motor_delay_s=0.0)))
    e = scene.embodiment
    hi = e.joint_limits()[1]
    scene.actuator.set_command(JointCommand(0.0, hi, np.full(N, 50.0), np.full(N, 100.0), 0.05))
    for _ in range(40):
        scene.step()
        tau = scene.data.ctrl[scene.actuator.ctrl_adr]
        assert np.all(np.abs(tau) <= e.torque_clip + 1e-12)
        np.testing.assert_allclose(np.abs(scene.actuator.last_torque), e.torque_clip)  # saturated
        np.testing.assert_allclose(scene.data.qfrc_actuator[scene.actuator.dof_adr], tau, atol=1e-9)


@pytest.mark.parametrize("delay", [0.02, 0.0])
def test_commands_take_effect_after_the_motor_delay(delay):
    e = Go2Arx5(Go2Arx5Options(motor_delay_s=delay))
    scene = floor_scene(e)
    q0 = e.default_joint_positions()
    scene.actuator.set_command(JointCommand(scene.data.time, q0, np.zeros(N), np.zeros(N), 0.05))
    scene.step()
    ff = np.zeros(N)
    ff[0] = 3.0  # N m on FL hip
    t_cmd = scene.data.time
    scene.actuator.set_command(JointCommand(t_cmd, q0, np.zeros(N), ff, 0.05))
    applied = []
    for _ in range(8):
        q = scene.data.qpos[scene.actuator.qpos_adr]
        qd = scene.data.qvel[scene.actuator.dof_adr]
        pd = e.kp[0] * (q0[0] - q[0]) - e.kd[0] * qd[0]
        t = scene.data.time
        scene.step()
        applied.append((t - t_cmd, scene.actuator.last_torque[0] - pd))
    for dt, extra in applied:
        assert extra == pytest.approx(3.0 if dt >= delay - 1e-9 else 0.0, abs=1e-9), dt


def test_gripper_follows_the_width_command():
    scene = floor_scene(gripper_width=0.02)
    q0 = scene.embodiment.default_joint_positions()
    scene.actuator.set_command(JointCommand(0.0, q0, np.zeros(N), np.zeros(N), 0.08))
    for _ in range(200):
        scene.step()
    assert scene.actuator.read_state(scene.data.time).gripper_width == pytest.approx(0.08, abs=0.005)


def test_state_readout_of_the_floating_base():
    scene = floor_scene()
    state = scene.actuator.read_state(0.0)
    T = scene.embodiment.standing_base_transform()
    assert state.base_height == pytest.approx(T[2, 3], abs=1e-9)
    np.testing.assert_allclose(state.gravity_base, T[:3, :3].T @ [0.0, 0.0, -1.0], atol=1e-9)
    assert geo.is_rigid(state.T_base_tcp)


def test_options_forbid_unknown_fields_and_override_gains():
    with pytest.raises(ValidationError):
        Go2Arx5Options(motor_delay=0.02)
    e = Go2Arx5(Go2Arx5Options(leg_kp=30.0, arm_kd=(1, 1, 1, 1, 1, 0.3)))
    assert np.all(e.kp[:12] == 30.0) and e.kp[12] == 100.0 and e.kd[17] == 0.3


def test_registers_as_go2_arx5():
    from embodiments import go2_arx5

    entries = []
    go2_arx5.register_embodiments(register=lambda **kw: entries.append(kw))
    (entry,) = entries
    assert entry["name"] == "go2_arx5" and entry["options"] is Go2Arx5Options
    module, attr = entry["factory"].split(":")
    cls = getattr(__import__(module, fromlist=[attr]), attr)
    robot = cls(Go2Arx5Options(), None)
    assert robot.capabilities == entry["capabilities"]
    assert {Capability.LEGGED, Capability.MOBILE_BASE, Capability.GRIPPER, Capability.WRIST_CAMERA} <= robot.capabilities
    assert robot.default_controller == "placo_wbc"


@pytest.mark.parametrize(
    ("height_m", "tilt_rad", "fallen"),
    [(0.30, 0.0, ""), (0.30, 0.9, ""), (0.14, 0.0, "fell: base 0.14 m"), (0.30, 1.1, "fell: base tilted 63 deg")],
)
def test_fall_reason_from_the_base_height_and_tilt(height_m, tilt_rad, fallen):
    T = geo.make_transform(geo.rotvec_to_matrix(np.array([tilt_rad, 0.0, 0.0])), np.array([0.5, -0.2, height_m]))
    reason = Go2Arx5().fall_reason(T)
    assert reason.startswith(fallen) and bool(reason) == bool(fallen), reason


def test_an_episode_ends_when_the_robot_falls(tmp_path):
    """The runtime asks the embodiment: a Go2 shoved over sideways ends its episode."""
    from core.config import load_config, resolve
    from core.registry import default_registry
    from core.runtime.run import run_episodes

    cfg = load_config("configs/cup_go2_arx5.toml")
    cfg = cfg.with_run(log_mcap=False, episode_length_s=4.0)
    resolved = resolve(cfg, default_registry(), "cup")

    def shove(episode):  # 400 N sideways on the base for 0.3 s, from t = 0.5 s
        base = episode.model.body("base").id
        episode.data.xfrc_applied[base, 1] = 400.0 if 0.5 <= episode.data.time < 0.8 else 0.0

    result = run_episodes(resolved, 1, None, tmp_path, on_start=lambda k, ep: ep.step_hooks.append(shove)).results[0]
    assert not result.survived and result.termination.startswith("fell: base"), result.termination
    assert result.duration_s < 4.0
