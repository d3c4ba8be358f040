"""Closed loop in MuJoCo: pedestal scene, 200 Hz physics, the IK at 50 Hz writing position targets."""

import mujoco
import numpy as np
import pytest

from core import geometry as geo
from core.sim.scene import compile_scene
from core.values import OdometryReading, PreviewTargets
from embodiments.ur5e.config import UR5eOptions
from embodiments.ur5e.demo_scene import PedestalScene
from embodiments.ur5e.embodiment import UR5e
from embodiments.ur5e.ik.config import IKOptions
from embodiments.ur5e.ik.controller import IKController


def moving_target(T0: np.ndarray, t: float) -> np.ndarray:
    """A 0.1 m circle at 0.25 Hz (0.16 m/s) with a 0.05 m bob and a +-0.3 rad roll about the tool axis."""
    w = 2.0 * np.pi * 0.25
    p = T0[:3, 3] + np.array([0.1 * np.sin(w * t), 0.1 * (1.0 - np.cos(w * t)), 0.05 * np.sin(2 * w * t)])
    R = T0[:3, :3] @ geo.rotvec_to_matrix(np.array([0.0, 0.0, 0.3 * np.sin(w * t)]))
    return geo.make_transform(R, p)


def run(embodiment, options, duration, target_fn, integrator=None, task=None, on_step=None):
    """Simulate (in ``task``, default the bare pedestal; ``on_step(model, data)`` after every
    physics step); returns (times, TCP position errors [m], rotation errors [rad]) in the task frame."""
    task = PedestalScene() if task is None else task
    model, data = compile_scene(task, embodiment)
    assert model.opt.timestep == pytest.approx(0.005)
    if integrator is not None:
        model.opt.integrator = integrator
    act = embodiment.make_actuator(model, data)
    q0 = embodiment.default_joint_positions()
    act.set_joint_positions(q0, 0.04)
    act.reset(q0, 0.04)
    ctrl = IKController(embodiment.arm_kinematics(), options, embodiment.gripper_range)
    odometry = OdometryReading(0.0, task.robot_placement(embodiment), True)
    state = act.read_state(data.time)
    ctrl.reset(state)
    T0 = odometry.T_task_base @ state.T_base_tcp
    decimation = round(1.0 / ctrl.rate_hz / model.opt.timestep)
    times, pos_err, rot_err = [], [], []
    for k in range(int(round(duration / model.opt.timestep))):
        if k % decimation == 0:
            state = act.read_state(data.time)
            t_prev = data.time + ctrl.preview_offsets
            pv = PreviewTargets(data.time, t_prev, np.stack([target_fn(T0, t) for t in t_prev]), np.full(t_prev.size, 0.04))
            act.set_command(ctrl.step(state, odometry, pv))
        act.apply()
        mujoco.mj_step(model, data)
        if on_step is not None:
            on_step(model, data)
        T_task_tcp = odometry.T_task_base @ act.read_state(data.time).T_base_tcp
        T_goal = target_fn(T0, data.time)
        times.append(data.time)
        pos_err.append(np.linalg.norm(T_task_tcp[:3, 3] - T_goal[:3, 3]))
        rot_err.append(geo.geodesic_angle(T_task_tcp[:3, :3], T_goal[:3, :3]))
    return np.array(times), np.array(pos_err), np.array(rot_err)


@pytest.mark.parametrize("integrator", [mujoco.mjtIntegrator.mjINT_EULER, mujoco.mjtIntegrator.mjINT_IMPLICITFAST])
def test_tracks_a_moving_target(integrator, capsys):
    t, pos, rot = run(UR5e(), IKOptions(), 6.0, moving_target, integrator)
    steady = t > 1.0  # after the start-up transient
    with capsys.disabled():
        print(f"\n[ur5e ik closed loop, {integrator.name}] TCP error after 1 s: position mean {pos[steady].mean() * 1e3:.2f} mm, "
              f"max {pos[steady].max() * 1e3:.2f} mm; rotation mean {np.rad2deg(rot[steady].mean()):.3f} deg, "
              f"max {np.rad2deg(rot[steady].max()):.3f} deg")
    assert pos[steady].mean() < 2e-3 and pos[steady].max() < 3e-3
    assert np.rad2deg(rot[steady].max()) < 0.5


def test_holds_a_still_target_under_gravity():
    """A still target at home: the arm stays put (gravity is compensated, the servo is stable)."""
    _, pos, rot = run(UR5e(), IKOptions(), 2.0, lambda T0, t: T0)
    assert pos.max() < 1e-4 and rot.max() < 1e-3


def test_holds_home_without_gravity_compensation():
    """Without compensation the stiff servo alone holds the arm: it sags (about 15 mm) and settles."""
    _, pos, _ = run(UR5e(UR5eOptions(gravity_compensation=False)), IKOptions(), 2.0, lambda T0, t: T0)
    assert 1e-3 < pos[-1] < 0.025
    assert np.ptp(pos[-100:]) < 1e-4, "settled: no oscillation over the last 0.5 s"


def test_the_tcp_error_limit_leaves_free_motion_tracking_as_it_was():
    """A 1 cm limit on the target's distance from the measured TCP: the moving target is
    tracked as closely as without it (it never lags 1 cm, so the limit never acts)."""
    t, pos, rot = run(UR5e(), IKOptions(max_tcp_error_m=0.01), 6.0, moving_target)
    _, pos_free, _ = run(UR5e(), IKOptions(), 6.0, moving_target)
    steady = t > 1.0
    assert pos[steady].max() < 3e-3 and np.rad2deg(rot[steady].max()) < 0.5
    np.testing.assert_allclose(pos, pos_free, atol=1e-9)


class BlockScene(PedestalScene):
    """The pedestal scene with a fixed 20 cm block whose top face is 2 cm below the TCP at home."""

    TOP_BELOW_HOME_TCP = 0.02  # m

    def __init__(self, T_task_tcp_home: np.ndarray) -> None:
        super().__init__()
        self.top = T_task_tcp_home[:3, 3] - np.array([0.0, 0.0, self.TOP_BELOW_HOME_TCP])

    def build_scene(self) -> mujoco.MjSpec:
        spec = super().build_scene()
        spec.worldbody.add_geom(
            name="block", type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.1, 0.1, 0.05], pos=self.top - np.array([0.0, 0.0, 0.05])
        )
        return spec


def test_the_tcp_error_limit_bounds_the_force_of_a_blocked_arm(capsys):
    """The target goes 5 cm straight down from home, 3 cm into a block: the stiff servo alone
    walks its joint target into the block and presses with about 90 N; with
    ``max_tcp_error_m = 0.005`` the target stays 5 mm past the touching TCP and the force
    drops by more than a factor of 4 (to about 17 N, the servo's stiffness at that error)."""
    embodiment = UR5e()
    model, data = compile_scene(PedestalScene(), embodiment)
    act = embodiment.make_actuator(model, data)
    act.set_joint_positions(embodiment.default_joint_positions(), 0.04)
    T_home = PedestalScene().robot_placement(embodiment) @ act.read_state(0.0).T_base_tcp
    task = BlockScene(T_home)

    def down(T0, t):
        return geo.make_transform(T0[:3, :3], T0[:3, 3] - np.array([0.0, 0.0, min(0.05, 0.05 * t)]))

    forces = {}
    for limit in (None, 0.005):
        samples = []

        def on_step(model, data, samples=samples):
            if data.time < 2.0:
                return
            block = model.geom("block").id
            wrench = np.zeros(6)
            total = 0.0
            for i, contact in enumerate(data.contact[: data.ncon]):
                if block in (contact.geom1, contact.geom2):
                    mujoco.mj_contactForce(model, data, i, wrench)
                    total += wrench[0]  # normal force [N]
            samples.append(total)

        run(embodiment, IKOptions(max_tcp_error_m=limit), 3.0, down, task=task, on_step=on_step)
        forces[limit] = float(np.mean(samples))
    with capsys.disabled():
        print(f"\n[ur5e ik, TCP 3 cm into a block] contact force without a limit {forces[None]:.0f} N, "
              f"with max_tcp_error_m = 5 mm {forces[0.005]:.0f} N")
    assert forces[None] > 60.0
    assert 1.0 < forces[0.005] < forces[None] / 4.0
