"""MuJoCo model vs pinocchio model of the UR5e: forward kinematics, Jacobian, inertia, camera."""

import mujoco
import numpy as np
import pinocchio as pin
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from core import geometry as geo
from core.sim.scene import compile_scene
from embodiments.umi_gripper.geometry import R_OPTICAL_MJCAMERA, T_CAMERA_TCP
from embodiments.ur5e import description as ur
from embodiments.ur5e.demo_scene import PedestalScene
from embodiments.ur5e.embodiment import UR5e
from embodiments.ur5e.ik.config import IKOptions
from embodiments.ur5e.ik.solver import DLSSolver
from embodiments.ur5e.pinocchio_model import build_model

joint_vectors = arrays(np.float64, 6, elements=st.floats(-2 * np.pi, 2 * np.pi, allow_nan=False))


@pytest.fixture(scope="module")
def scene():
    """The arm on a 0.7 m pedestal, composed the way every task composes it."""
    emb, task = UR5e(), PedestalScene()
    model, data = compile_scene(task, emb)
    return emb, task, model, data


@pytest.fixture(scope="module")
def solver():
    return DLSSolver(UR5e().arm_kinematics(), IKOptions())


def mj_T_base_tcp(model, data, q):
    data.qpos[[model.joint(n).qposadr[0] for n in ur.JOINT_NAMES]] = q
    mujoco.mj_kinematics(model, data)
    base, tcp = model.body("base").id, model.site("tcp").id
    T_wb = geo.make_transform(data.xmat[base].reshape(3, 3), data.xpos[base])
    T_wt = geo.make_transform(data.site_xmat[tcp].reshape(3, 3), data.site_xpos[tcp])
    return geo.relative_transform(T_wb, T_wt)


@settings(max_examples=100, deadline=None)
@given(joint_vectors)
def test_pinocchio_and_mujoco_tcp_agree(scene, solver, q):
    _, _, model, data = scene
    T_mj = mj_T_base_tcp(model, data, q)
    T_pin = solver.forward(q)
    assert np.linalg.norm(T_mj[:3, 3] - T_pin[:3, 3]) < 1e-3  # 1 mm
    assert np.rad2deg(geo.geodesic_angle(T_mj[:3, :3], T_pin[:3, :3])) < 0.1  # 0.1 deg
    np.testing.assert_allclose(T_mj, T_pin, atol=1e-9)  # in fact they agree to rounding


@settings(max_examples=50, deadline=None)
@given(joint_vectors)
def test_tcp_jacobian_matches_finite_differences(solver, q):
    """Column j: log6(T(q)^-1 T(q + h e_j)) / h, a body twist in the TCP frame (central differences)."""
    J = solver.jacobian(q)
    h = 1e-6
    M0 = pin.SE3(solver.forward(q))
    for j in range(6):
        dq = np.zeros(6)
        dq[j] = h
        plus = pin.log6(M0.actInv(pin.SE3(solver.forward(q + dq)))).vector
        minus = pin.log6(M0.actInv(pin.SE3(solver.forward(q - dq)))).vector
        np.testing.assert_allclose(J[:, j], (plus - minus) / (2 * h), atol=1e-6)


def test_structure_of_the_compiled_arm(scene):
    emb, _, model, _ = scene
    base = model.body("base").id
    assert model.body_jntnum[base] == 0, "the base must be fixed (the task attaches it)"
    for name, link in zip(ur.JOINT_NAMES, ur.LINKS):
        j = model.joint(name)
        assert j.type[0] == mujoco.mjtJoint.mjJNT_HINGE
        np.testing.assert_allclose(j.range, [-2 * np.pi, 2 * np.pi])  # radians survive the attach
        assert j.armature[0] == pytest.approx(0.01)
        a = model.actuator(name)
        np.testing.assert_allclose(a.forcerange, [-link.effort, link.effort])
        assert model.body(link.link).mass[0] == pytest.approx(link.mass)
    types = {int(model.geom_type[g]) for g in range(model.ngeom) if model.geom_bodyid[g] != 0}
    allowed = {int(mujoco.mjtGeom.mjGEOM_CAPSULE), int(mujoco.mjtGeom.mjGEOM_CYLINDER), int(mujoco.mjtGeom.mjGEOM_BOX)}
    assert types <= allowed, "collision geometry must be primitives"


def test_mujoco_and_pinocchio_inertials_agree(scene):
    _, _, model, _ = scene
    pmodel = build_model()
    for link in ur.LINKS:
        body = model.body(link.link)
        inertia = pmodel.inertias[pmodel.getJointId(link.joint)]
        assert body.mass[0] == pytest.approx(inertia.mass)
        np.testing.assert_allclose(body.ipos, inertia.lever, atol=1e-12)
        np.testing.assert_allclose(np.sort(body.inertia), np.sort(np.linalg.eigvalsh(inertia.inertia)), rtol=1e-9)


def test_home_pose_is_free_of_contacts(scene):
    emb, _, model, data = scene
    act = emb.make_actuator(model, data)
    act.set_joint_positions(emb.default_joint_positions(), 0.04)
    names = [(model.geom(c.geom1).name, model.geom(c.geom2).name) for c in data.contact[: data.ncon]]
    assert names == []


def test_camera_to_tcp_in_the_compiled_model(scene):
    emb, _, model, data = scene
    rng = np.random.default_rng(3)
    cam, tcp = model.camera("wrist_camera").id, model.site("tcp").id
    for _ in range(5):  # anywhere in the workspace
        data.qpos[[model.joint(n).qposadr[0] for n in ur.JOINT_NAMES]] = rng.uniform(-np.pi, np.pi, 6)
        mujoco.mj_forward(model, data)  # also places the cameras
        T_world_optical = geo.make_transform(data.cam_xmat[cam].reshape(3, 3), data.cam_xpos[cam]) @ geo.make_transform(
            R_OPTICAL_MJCAMERA.T
        )
        T_world_tcp = geo.make_transform(data.site_xmat[tcp].reshape(3, 3), data.site_xpos[tcp])
        np.testing.assert_allclose(geo.relative_transform(T_world_optical, T_world_tcp), T_CAMERA_TCP, atol=1e-9)
    np.testing.assert_allclose(emb.T_camera_tcp, T_CAMERA_TCP)
    np.testing.assert_allclose(T_CAMERA_TCP[:3, 3], [0.0, 0.086, 0.21965])


def test_the_wrist_camera_sees_no_part_of_the_mount(scene):
    """The camera sits above the palm; a mount wider than the palm is deep shows at the bottom of
    its view, a feature no hand-held demonstration has. Segmentation of the wrist view, at
    several arm postures (the mount is rigid with the camera, so none may show it)."""
    _, _, model, data = scene
    mount = model.geom("gripper_mount").id
    renderer = mujoco.Renderer(model, 96, 96)
    renderer.enable_segmentation_rendering()
    rng = np.random.default_rng(0)
    try:
        for q in [ur.HOME_Q, *rng.uniform(-np.pi, np.pi, (3, 6))]:
            data.qpos[[model.joint(n).qposadr[0] for n in ur.JOINT_NAMES]] = q
            mujoco.mj_forward(model, data)
            renderer.update_scene(data, camera="wrist_camera")
            seg = renderer.render()
            is_mount = (seg[..., 1] == mujoco.mjtObj.mjOBJ_GEOM) & (seg[..., 0] == mount)
            assert not is_mount.any(), f"{int(is_mount.sum())} wrist-camera pixels show the mount"
        assert model.geom_size[mount][0] == pytest.approx(model.geom("gripper_palm").size[1])
    finally:
        renderer.close()
