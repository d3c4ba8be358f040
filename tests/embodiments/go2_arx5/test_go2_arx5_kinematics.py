"""Cross-checks of the Go2 + ARX5 models: MuJoCo vs pinocchio vs URDF, all from one description."""

from __future__ import annotations

import mujoco
import numpy as np
import pinocchio as pin
import placo
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from core import geometry as geo
from embodiments.go2_arx5 import description as desc
from embodiments.go2_arx5 import pinocchio_model as pm
from embodiments.go2_arx5.embodiment import Go2Arx5
from embodiments.go2_arx5.mjcf import FREE_JOINT
from embodiments.umi_gripper.geometry import T_CAMERA_TCP

EXPECTED_JOINTS = (
    *(f"{leg}_{part}_joint" for leg in ("FL", "FR", "RL", "RR") for part in ("hip", "thigh", "calf")),
    "joint1", "joint2", "joint3", "joint4", "joint5", "joint6",
)  # fmt: skip
FRAMES = ("tcp", "FL_foot", "FR_foot", "RL_foot", "RR_foot")
E = Go2Arx5()
MJ_MODEL = E.build_spec().compile()
PIN_MODEL = E.pinocchio_model()


def _mujoco_frames(T_world_base: np.ndarray, q: np.ndarray) -> dict[str, np.ndarray]:
    data = mujoco.MjData(MJ_MODEL)
    adr = MJ_MODEL.joint(FREE_JOINT).qposadr[0]
    p, quat = geo.transform_to_pose(T_world_base)
    data.qpos[adr : adr + 3] = p
    data.qpos[adr + 3 : adr + 7] = quat
    for name, value in zip(E.joint_names, q):
        data.qpos[MJ_MODEL.joint(name).qposadr[0]] = value
    mujoco.mj_kinematics(MJ_MODEL, data)
    out = {}
    for f in FRAMES:
        s = MJ_MODEL.site(f).id
        out[f] = geo.make_transform(data.site_xmat[s].reshape(3, 3), data.site_xpos[s])
    return out


def _pin_frames(model: pin.Model, T_world_base: np.ndarray, q: np.ndarray) -> dict[str, np.ndarray]:
    data = model.createData()
    pin.framesForwardKinematics(model, data, pm.configuration(T_world_base, q))
    return {f: pm.frame_transform(model, data, f) for f in FRAMES}


joint_configs = st.lists(st.floats(0.0, 1.0), min_size=18, max_size=18).map(
    lambda u: desc.joint_array("lower") + np.array(u) * (desc.joint_array("upper") - desc.joint_array("lower"))
)
base_poses = st.tuples(
    st.lists(st.floats(-2.0, 2.0), min_size=3, max_size=3),
    st.lists(st.floats(-1.0, 1.0), min_size=4, max_size=4).filter(lambda v: np.linalg.norm(v) > 0.1),
).map(lambda pq: geo.pose_to_transform(np.array(pq[0]), np.array(pq[1]) / np.linalg.norm(pq[1])))


@settings(max_examples=60, deadline=None)
@given(q=joint_configs, T_world_base=base_poses)
def test_pinocchio_and_mujoco_agree_on_tcp_and_feet(q, T_world_base):
    mj = _mujoco_frames(T_world_base, q)
    pn = _pin_frames(PIN_MODEL, T_world_base, q)
    for f in FRAMES:
        assert np.linalg.norm(mj[f][:3, 3] - pn[f][:3, 3]) < 1e-3, f
        assert np.degrees(geo.geodesic_angle(mj[f][:3, :3], pn[f][:3, :3])) < 0.1, f


@settings(max_examples=20, deadline=None)
@given(q=joint_configs, T_world_base=base_poses)
def test_urdf_model_matches_programmatic_model(q, T_world_base):
    urdf_model = pin.buildModelFromXML(E.urdf_string(), pin.JointModelFreeFlyer())
    a = _pin_frames(urdf_model, T_world_base, q)
    b = _pin_frames(PIN_MODEL, T_world_base, q)
    for f in FRAMES:
        np.testing.assert_allclose(a[f], b[f], atol=1e-9)
    assert pin.computeTotalMass(urdf_model) == pytest.approx(pin.computeTotalMass(PIN_MODEL), abs=1e-9)


def test_total_mass_and_com_agree():
    q = E.default_joint_positions()
    T = E.standing_base_transform()
    data = mujoco.MjData(MJ_MODEL)
    adr = MJ_MODEL.joint(FREE_JOINT).qposadr[0]
    p, quat = geo.transform_to_pose(T)
    data.qpos[adr : adr + 3], data.qpos[adr + 3 : adr + 7] = p, quat
    for name, value in zip(E.joint_names, q):
        data.qpos[MJ_MODEL.joint(name).qposadr[0]] = value
    mujoco.mj_forward(MJ_MODEL, data)
    mj_mass = float(MJ_MODEL.body_subtreemass[0])
    pin_data = PIN_MODEL.createData()
    pin_com = pin.centerOfMass(PIN_MODEL, pin_data, pm.configuration(T, q))
    assert mj_mass == pytest.approx(pin.computeTotalMass(PIN_MODEL), abs=1e-9)
    assert mj_mass == pytest.approx(18.877, abs=1e-6)  # facts: about 18.9 kg
    np.testing.assert_allclose(data.subtree_com[0], pin_com, atol=1e-6)


def test_arm_mass_is_published_value():
    arm = [link for link in desc.robot_links() if link.name in ("arm_base", "tcp") or link.name.startswith("link")]
    assert sum(link.inertial.mass for link in arm) == pytest.approx(3.86, abs=1e-9)


def test_tcp_at_default_pose_matches_facts():
    tcp = _pin_frames(PIN_MODEL, np.eye(4), E.default_joint_positions())["tcp"]
    np.testing.assert_allclose(tcp[:3, 3], [0.39, 0.0, 0.44], atol=0.005)  # facts: about (0.39, 0, 0.44)
    # UMI convention at the default pose: z forward (slightly down), x to the robot's right
    assert tcp[0, 2] > 0.95 and tcp[1, 0] < -0.99


def test_flange_to_tcp_rotation_is_the_published_one():
    data = PIN_MODEL.createData()
    pin.framesForwardKinematics(PIN_MODEL, data, pm.configuration(np.eye(4), E.default_joint_positions()))
    T_link6_tcp = geo.relative_transform(pm.frame_transform(PIN_MODEL, data, "link6"), pm.frame_transform(PIN_MODEL, data, "tcp"))
    np.testing.assert_allclose(T_link6_tcp[:3, :3], [[0, 0, 1], [-1, 0, 0], [0, -1, 0]], atol=1e-12)
    np.testing.assert_allclose(T_link6_tcp[:3, 3], [0.22, 0.0, 0.0], atol=1e-12)


def test_joint_order_is_the_controller_order_everywhere():
    assert E.joint_names == EXPECTED_JOINTS
    assert tuple(PIN_MODEL.names[2:]) == EXPECTED_JOINTS
    urdf_model = pin.buildModelFromXML(E.urdf_string(), pin.JointModelFreeFlyer())
    assert tuple(urdf_model.names[2:]) == EXPECTED_JOINTS
    robot = placo.RobotWrapper("", placo.Flags.ignore_collisions, E.urdf_string())
    assert tuple(robot.model.names[2:]) == EXPECTED_JOINTS
    motors = [MJ_MODEL.actuator(i).name for i in range(MJ_MODEL.nu) if MJ_MODEL.actuator(i).name != "gripper"]
    assert tuple(motors) == EXPECTED_JOINTS
    # pinocchio q[7:] is the joint vector in the same order
    assert [PIN_MODEL.joints[PIN_MODEL.getJointId(n)].idx_q for n in EXPECTED_JOINTS] == list(range(7, 25))


def test_published_gains_limits_and_default_pose():
    np.testing.assert_allclose(E.kp, [40.0] * 12 + [100, 100, 100, 20, 20, 5])
    np.testing.assert_allclose(E.kd, [1.0] * 12 + [3, 3, 3, 2, 1, 0.5])
    np.testing.assert_allclose(E.torque_clip, [35.278, 35.278, 44.4] * 4 + [20, 20, 15, 7, 5, 5])
    np.testing.assert_allclose(
        E.default_joint_positions(),
        [0.1, 0.8, -1.5, -0.1, 0.8, -1.5, 0.1, 1.0, -1.5, -0.1, 1.0, -1.5, 0, 0.3, 0.5, 0, 0, 0],
    )
    lo, hi = E.joint_limits()
    assert np.all((lo <= E.default_joint_positions()) & (E.default_joint_positions() <= hi))
    np.testing.assert_allclose(MJ_MODEL.jnt_range[[MJ_MODEL.joint(n).id for n in EXPECTED_JOINTS]], np.c_[lo, hi])


def test_camera_to_tcp_promise_holds_in_the_compiled_model():
    assert np.array_equal(E.T_camera_tcp, T_CAMERA_TCP)
    data = mujoco.MjData(MJ_MODEL)
    mujoco.mj_forward(MJ_MODEL, data)
    cam = MJ_MODEL.camera("wrist_camera").id
    R_optical = data.cam_xmat[cam].reshape(3, 3) @ np.diag([1.0, -1.0, -1.0])
    T_world_optical = geo.make_transform(R_optical, data.cam_xpos[cam])
    s = MJ_MODEL.site("tcp").id
    T_world_tcp = geo.make_transform(data.site_xmat[s].reshape(3, 3), data.site_xpos[s])
    np.testing.assert_allclose(geo.relative_transform(T_world_optical, T_world_tcp), T_CAMERA_TCP, atol=1e-9)


def test_nominal_base_height_puts_every_foot_on_the_floor():
    T = E.standing_base_transform()
    feet = _pin_frames(PIN_MODEL, T, E.default_joint_positions())
    for f in FRAMES[1:]:
        assert feet[f][2, 3] == pytest.approx(desc.FOOT_RADIUS, abs=1e-4), f
    assert E.nominal_base_height() == pytest.approx(T[2, 3])
    assert 0.30 < E.nominal_base_height() < 0.36


COLLISION_LINKS = ("tcp", "link6", "base", "FR_hip", "FL_thigh", "FR_calf")
_MJ_BODIES = {"tcp": ("gripper", "finger_left", "finger_right")}


def _mujoco_link_distance(data: mujoco.MjData, a: str, b: str) -> float:
    def geoms(link):
        bodies = {MJ_MODEL.body(n).id for n in _MJ_BODIES.get(link, (link,))}
        return [g for g in range(MJ_MODEL.ngeom) if MJ_MODEL.geom_bodyid[g] in bodies
                and (MJ_MODEL.geom_contype[g] or MJ_MODEL.geom_conaffinity[g])]  # fmt: skip

    return min(mujoco.mj_geomDistance(MJ_MODEL, data, i, j, 10.0, None) for i in geoms(a) for j in geoms(b))


@settings(max_examples=25, deadline=None)
@given(q=joint_configs, T_world_base=base_poses)
def test_urdf_collision_primitives_are_mujocos_geoms(q, T_world_base):
    """placo's distances (hpp-fcl on the URDF's collision elements) equal MuJoCo's own
    geom distances on the simulated robot, fingers open, for every pair of links."""
    robot = placo.RobotWrapper("", 0, E.urdf_string(COLLISION_LINKS))
    robot.state.q = pm.configuration(T_world_base, q)
    robot.update_kinematics()
    names = [o.name.rsplit("_", 1)[0] for o in robot.collision_model.geometryObjects]
    placo_min: dict[tuple[str, str], float] = {}
    for d in robot.distances():
        key = tuple(sorted((names[d.objA], names[d.objB])))
        placo_min[key] = min(placo_min.get(key, np.inf), d.min_distance)
    data = mujoco.MjData(MJ_MODEL)
    adr = MJ_MODEL.joint(FREE_JOINT).qposadr[0]
    data.qpos[adr : adr + 3], data.qpos[adr + 3 : adr + 7] = geo.transform_to_pose(T_world_base)
    for name, value in zip(E.joint_names, q):
        data.qpos[MJ_MODEL.joint(name).qposadr[0]] = value
    for finger in ("finger_left", "finger_right"):
        data.qpos[MJ_MODEL.joint(finger).qposadr[0]] = MJ_MODEL.jnt_range[MJ_MODEL.joint(finger).id, 1]
    mujoco.mj_forward(MJ_MODEL, data)
    checked = 0
    for a in ("tcp", "link6"):
        for b in ("base", "FR_hip", "FL_thigh", "FR_calf"):
            mj = _mujoco_link_distance(data, a, b)
            if mj > 0.0:  # separated: both report the same closest distance
                assert placo_min[tuple(sorted((a, b)))] == pytest.approx(mj, abs=1e-3), (a, b)
            else:  # penetrating: both report a contact (depths are computed differently)
                assert placo_min[tuple(sorted((a, b)))] < 1e-3, (a, b)
            checked += 1
    assert checked == 8


def test_urdf_refuses_unknown_collision_links():
    with pytest.raises(ValueError, match="no links \\['hand'\\]"):
        E.urdf_string(("tcp", "hand"))


@settings(max_examples=100, deadline=None)
@given(rpy=st.tuples(st.floats(-3.1, 3.1), st.floats(-1.55, 1.55), st.floats(-3.1, 3.1)))
def test_matrix_to_rpy_inverts_rpy_to_matrix(rpy):
    R = desc.rpy_to_matrix(rpy)
    np.testing.assert_allclose(desc.rpy_to_matrix(desc.matrix_to_rpy(R)), R, atol=1e-9)
    np.testing.assert_allclose(desc.matrix_to_rpy(R), rpy, atol=1e-6)
