"""The building blocks of placo_wbc: reference governor, support polygon, leg odometry, IK."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import placo
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from core import geometry as geo
from embodiments.go2_arx5 import pinocchio_model as pm
from embodiments.go2_arx5.embodiment import Go2Arx5
from embodiments.go2_arx5.placo_wbc.collision_spheres import _bounding_sphere
from embodiments.go2_arx5.placo_wbc.config import PlacoWbcOptions
from embodiments.go2_arx5.placo_wbc.estimator import LegOdometry, level_rotation, task_in_world
from embodiments.go2_arx5.placo_wbc.gait import feet_frame
from embodiments.go2_arx5.placo_wbc.hand_force import HandForceEstimator
from embodiments.go2_arx5.placo_wbc.ik import SELF_COLLISION_PAIRS, WholeBodyIK, clockwise
from embodiments.go2_arx5.placo_wbc.reference import rate_limited
from embodiments.go2_arx5.statics import contact_jacobian

E = Go2Arx5()

vectors = st.lists(st.floats(-1.0, 1.0), min_size=3, max_size=3).map(np.array)
poses = st.tuples(vectors, vectors).map(lambda pv: geo.make_transform(geo.rotvec_to_matrix(pv[1] * 3.0), pv[0]))
#: a standing base: any heading, tilted by at most 0.4 rad
base_poses = st.tuples(vectors, st.floats(-np.pi, np.pi), st.floats(-0.4, 0.4), st.floats(-0.4, 0.4)).map(
    lambda v: geo.make_transform(geo.yaw_rotation(v[1]) @ geo.rotvec_to_matrix([v[2], v[3], 0.0]), v[0])
)


@given(a=poses, b=poses, step=st.floats(0.001, 0.5), turn=st.floats(0.001, 1.0))
def test_rate_limited_reference_moves_at_most_one_step_towards_the_target(a, b, step, turn):
    T = rate_limited(a, b, step, turn)
    assert geo.is_rigid(T)
    dist = np.linalg.norm(b[:3, 3] - a[:3, 3])
    moved = np.linalg.norm(T[:3, 3] - a[:3, 3])
    assert moved <= step + 1e-9
    assert np.linalg.norm(b[:3, 3] - T[:3, 3]) <= max(dist - step, 0.0) + 1e-9  # straight towards it
    assert geo.geodesic_angle(a[:3, :3], T[:3, :3]) <= turn + 1e-6
    if dist <= step and geo.geodesic_angle(a[:3, :3], b[:3, :3]) <= turn:
        np.testing.assert_allclose(T, b, atol=1e-12)


@given(points=st.lists(st.tuples(st.floats(-1, 1), st.floats(-1, 1)), min_size=3, max_size=4, unique=True))
def test_support_polygon_is_sorted_clockwise(points):
    p = np.array(points)
    if np.linalg.matrix_rank(p[1:] - p[0]) < 2:
        return  # collinear: no polygon
    poly = np.array(clockwise(p))
    c = p.mean(axis=0)
    angles = np.unwrap(np.arctan2(poly[:, 1] - c[1], poly[:, 0] - c[0]))
    assert np.all(np.diff(angles) <= 1e-12)  # decreasing angle = clockwise
    assert sorted(map(tuple, poly)) == sorted(map(tuple, p))


joint_configs = st.lists(st.floats(-0.15, 0.15), min_size=18, max_size=18).map(
    lambda d: E.default_joint_positions() + np.array(d)
)


@settings(max_examples=30)
@given(T_W_base=poses, q=joint_configs, drop=st.integers(-1, 3))
def test_leg_odometry_recovers_the_base_pose_from_the_stance_feet(T_W_base, q, drop):
    model = E.pinocchio_model()
    data = model.createData()
    pin.framesForwardKinematics(model, data, pm.configuration(T_W_base, q))
    anchors = np.array([data.oMf[model.getFrameId(f)].translation for f in E.foot_frames])
    stance = np.ones(4, dtype=bool)
    if drop >= 0:
        stance[drop] = False  # one foot swinging: three points still fix the pose
        anchors[drop] += 0.3
    odo = LegOdometry(model, E.foot_frames)
    T = odo.update(1.0, q, anchors, stance)
    np.testing.assert_allclose(T, T_W_base, atol=1e-9)
    np.testing.assert_allclose(odo.at(0.9), T)


@settings(max_examples=30)
@given(T_W_base=base_poses, q=joint_configs, pair=st.sampled_from([(0, 3), (1, 2)]))
def test_leg_odometry_on_two_feet_takes_the_tilt_of_the_imu_and_the_rest_from_the_feet(T_W_base, q, pair):
    """A trot stands on a diagonal pair: the IMU's tilt and the two feet give the exact pose;
    without an IMU it is refused (the roll about the feet's line is open)."""
    model, anchors = _feet_anchors(T_W_base, q)
    stance = np.zeros(4, dtype=bool)
    stance[list(pair)] = True
    anchors[~stance] += 0.2  # the swinging pair's anchors are not used
    odo = LegOdometry(model, E.foot_frames, imu_time_constant_s=0.15)
    np.testing.assert_allclose(odo.update(1.0, q, anchors, stance, _down(T_W_base[:3, :3])), T_W_base, atol=1e-9)
    with pytest.raises(ValueError, match="IMU"):
        odo.update(1.02, q, anchors, stance)


def _feet_anchors(T_W_base, q):
    model = E.pinocchio_model()
    data = model.createData()
    pin.framesForwardKinematics(model, data, pm.configuration(T_W_base, q))
    return model, np.array([data.oMf[model.getFrameId(f)].translation for f in E.foot_frames])


def _down(R):
    return R.T @ [0.0, 0.0, -1.0]  # gravity as an IMU on a base at R sees it


@settings(max_examples=30)
@given(T_W_base=base_poses, q=joint_configs, tilt=st.tuples(st.floats(-0.3, 0.3), st.floats(-0.3, 0.3)))
def test_leg_odometry_takes_the_tilt_of_the_imu_with_time_constant_zero(T_W_base, q, tilt):
    """Feet on their anchors and a consistent IMU: the exact pose. An IMU that reports another
    tilt: that tilt, reached by the smallest tilt of the feet fit (about a horizontal axis),
    with the stance feet's centroid on the anchors'."""
    model, anchors = _feet_anchors(T_W_base, q)
    stance = np.ones(4, dtype=bool)
    odo = LegOdometry(model, E.foot_frames, imu_time_constant_s=0.0)
    np.testing.assert_allclose(odo.update(1.0, q, anchors, stance, _down(T_W_base[:3, :3])), T_W_base, atol=1e-9)
    R_imu = geo.rotvec_to_matrix([tilt[0], tilt[1], 0.0]) @ T_W_base[:3, :3]
    T = odo.update(1.02, q, anchors, stance, _down(R_imu))
    np.testing.assert_allclose(_down(T[:3, :3]), _down(R_imu), atol=1e-9)
    correction = geo.matrix_to_rotvec(T[:3, :3] @ T_W_base[:3, :3].T)  # applied to the feet fit, in W
    assert abs(correction[2]) < 1e-9  # a tilt about a horizontal axis: no turn of the heading
    feet = geo.transform_points(T, odo.feet_in_base(q))
    np.testing.assert_allclose(feet.mean(axis=0), anchors.mean(axis=0), atol=1e-9)


def test_leg_odometry_high_passes_the_imu_correction():
    """A tilt difference that appears at once is corrected at once; one that lasts fades with
    the time constant (first order), back to the feet fit; reset forgets it."""
    q = E.default_joint_positions()
    T_W_base = E.standing_base_transform()
    model, anchors = _feet_anchors(T_W_base, q)
    stance = np.ones(4, dtype=bool)
    odo = LegOdometry(model, E.foot_frames, imu_time_constant_s=0.5)
    R_imu = geo.rotvec_to_matrix([0.1, 0.0, 0.0]) @ T_W_base[:3, :3]

    def tilt_error(T):  # angle between the estimate's down and the feet fit's (= T_W_base's)
        return float(np.arccos(np.clip(_down(T[:3, :3]) @ _down(T_W_base[:3, :3]), -1, 1)))

    odo.update(0.0, q, anchors, stance, _down(T_W_base[:3, :3]))
    first = odo.update(0.02, q, anchors, stance, _down(R_imu))
    np.testing.assert_allclose(tilt_error(first), 0.1 * (1 - 0.02 / 0.5), rtol=1e-6)
    for k in range(2, 51):
        T = odo.update(0.02 * k, q, anchors, stance, _down(R_imu))
    np.testing.assert_allclose(tilt_error(T), 0.1 * (1 - 0.02 / 0.5) ** 50, rtol=1e-3)  # 1 s: 13 %
    odo.reset()
    np.testing.assert_allclose(tilt_error(odo.update(2.0, q, anchors, stance, _down(R_imu))), 0.1, rtol=1e-6)
    with pytest.raises(ValueError, match="imu_time_constant_s"):
        LegOdometry(model, E.foot_frames, imu_time_constant_s=-1.0)


@given(T_W_base=poses, T_task_base=poses)
def test_task_frame_maps_targets_consistently(T_W_base, T_task_base):
    T_W_task = task_in_world(T_W_base, T_task_base)
    np.testing.assert_allclose(T_W_task @ T_task_base, T_W_base, atol=1e-12)


@given(v=vectors.filter(lambda v: np.linalg.norm(v[:2]) < 0.9 and v[2] > 0.1))
def test_level_rotation_matches_the_measured_gravity(v):
    g = -v / np.linalg.norm(v)  # gravity seen in the base frame
    R = level_rotation(g)
    np.testing.assert_allclose(R.T @ [0.0, 0.0, -1.0], g, atol=1e-12)


def test_feet_frame_of_the_default_stance():
    T = E.standing_base_transform()
    model = E.pinocchio_model()
    data = model.createData()
    pin.framesForwardKinematics(model, data, pm.configuration(T, E.default_joint_positions()))
    feet = np.array([data.oMf[model.getFrameId(f)].translation for f in E.foot_frames])
    c, yaw = feet_frame(feet)
    assert abs(yaw) < 1e-9 and abs(c[1]) < 1e-3 and -0.06 < c[0] < -0.03


def _standing_ik(options: PlacoWbcOptions) -> tuple[WholeBodyIK, np.ndarray]:
    """The IK at the standing pose with its feet, support polygon and base reference there;
    returns it and the feet ``(4, 3)`` [m]."""
    ik = WholeBodyIK(E, options)
    ik.set_configuration(pm.configuration(E.standing_base_transform(), E.default_joint_positions()))
    feet = np.array([ik.frame(f)[:3, 3] for f in E.foot_frames])
    ik.set_feet(feet)
    ik.set_support(feet[:, :2], ik.com_world()[:2])
    ik.set_base_reference(ik.frame("base"))
    return ik, feet


def test_ik_keeps_feet_and_com_and_reaches_with_the_whole_body():
    options = PlacoWbcOptions()
    ik, feet = _standing_ik(options)
    target = ik.frame("tcp")
    target[:3, 3] += [0.1, 0.05, -0.05]
    ik.set_tcp_target(target)
    lo, hi = E.joint_limits()
    for _ in range(100):
        q = ik.solve()
        assert np.all(q[7:] >= lo - 1e-6) and np.all(q[7:] <= hi + 1e-6)
    assert np.linalg.norm(ik.frame("tcp")[:3, 3] - target[:3, 3]) < 2e-3
    assert geo.geodesic_angle(ik.frame("tcp")[:3, :3], target[:3, :3]) < np.radians(1.0)
    for f, p in zip(E.foot_frames, feet):
        np.testing.assert_allclose(ik.frame(f)[:3, 3], p, atol=1e-6)
    # the CoM stays inside the support rectangle by at least the margin
    c = ik.com_world()
    assert feet[2:, 0].max() + options.com_margin_m <= c[0] <= feet[:2, 0].min() - options.com_margin_m
    assert feet[[1, 3], 1].max() + options.com_margin_m <= c[1] <= feet[[0, 2], 1].min() - options.com_margin_m


def test_ik_com_constraint_is_hard():
    ik = WholeBodyIK(E, PlacoWbcOptions(com_dcm=False, com_centering_weight=0.0))
    ik.set_configuration(pm.configuration(E.standing_base_transform(), E.default_joint_positions()))
    feet = np.array([ik.frame(f)[:3, 3] for f in E.foot_frames])
    ik.set_feet(feet)
    square = np.array([[-0.05, -0.05], [0.05, -0.05], [0.05, 0.05], [-0.05, 0.05]])
    ik.set_support(square, np.zeros(2))
    ik.set_base_reference(ik.frame("base"))
    target = ik.frame("tcp")
    target[0, 3] += 0.6  # pulls the CoM forward
    ik.set_tcp_target(target)
    for _ in range(100):
        ik.solve()
    assert ik.com_world()[0] <= 0.05 - 0.03 + 1e-6  # front edge minus the margin


def test_ik_outside_its_com_polygon_steps_back_inside_instead_of_failing():
    """A shove leaves the CoM outside the support polygon: the hard QP is infeasible, the
    relaxed re-solve moves the CoM towards the polygon, and the feet stay put."""
    ik = WholeBodyIK(E, PlacoWbcOptions(com_dcm=False, com_centering_weight=0.0))
    ik.set_configuration(pm.configuration(E.standing_base_transform(), E.default_joint_positions()))
    feet = np.array([ik.frame(f)[:3, 3] for f in E.foot_frames])
    ik.set_feet(feet)
    c0 = ik.com_world()[:2]
    square = c0 + np.array([[-0.05, -0.05], [0.05, -0.05], [0.05, 0.05], [-0.05, 0.05]]) + [0.12, 0.0]
    ik.set_support(square, c0)  # the CoM 12 cm behind the middle: 4 cm outside the back edge
    ik.set_base_reference(ik.frame("base"))
    ik.set_tcp_target(ik.frame("tcp"))
    with pytest.raises(RuntimeError):  # the hard problem alone has no solution
        ik.solver.solve(True)
    ik.set_configuration(pm.configuration(E.standing_base_transform(), E.default_joint_positions()))
    for _ in range(20):
        ik.solve()
    assert ik.relaxed_solves >= 1
    assert ik.com_world()[0] > c0[0] + 0.01  # moved towards the polygon
    for f, p in zip(E.foot_frames, feet):
        np.testing.assert_allclose(ik.frame(f)[:3, 3], p, atol=1e-4)


def _hand_clearance(q: np.ndarray) -> float:
    """Closest distance [m] of the gripper and link6 to the trunk and front legs at ``q``."""
    moving, obstacles = SELF_COLLISION_PAIRS
    robot = placo.RobotWrapper("", 0, E.urdf_string((*moving, *obstacles)))
    robot.state.q = q
    robot.update_kinematics()
    link = [o.name.rsplit("_", 1)[0] for o in robot.collision_model.geometryObjects]
    return min(d.min_distance for d in robot.distances() if {link[d.objA], link[d.objB]} & set(moving)
               and {link[d.objA], link[d.objB]} & set(obstacles))  # fmt: skip


@pytest.mark.parametrize("self_collision", [True, False])
def test_ik_keeps_the_hand_off_the_body(self_collision):
    """A TCP target on the front right hip: with the constraint the gripper stops at the
    margin; without it the IK drives the gripper into the hip (with the orientation task at 0.3:
    at the default 0.1 the unconstrained IK stalls 9 cm above the hip, which would prove nothing)."""
    options = PlacoWbcOptions(self_collision=self_collision, tcp_orientation_weight=0.3)
    ik, _ = _standing_ik(options)
    target = ik.frame("tcp")
    target[:3, 3] = ik.frame("FR_hip")[:3, 3]
    ik.set_tcp_target(target)
    for _ in range(150):
        ik.solve()
    clearance = _hand_clearance(ik.q)
    if self_collision:
        assert clearance >= options.self_collision_margin_m - 1e-3
    else:
        assert clearance < 0.0


wide_joint_configs = st.lists(st.floats(-1.2, 1.2), min_size=18, max_size=18).map(
    lambda d: np.clip(E.default_joint_positions() + np.array(d), *E.joint_limits())
)


@settings(max_examples=40, deadline=None)
@given(q_joints=wide_joint_configs)
def test_collision_spheres_never_overstate_the_clearance(q_joints):
    """For any joint angles (the arm swung up to 1.2 rad from the default, into the body too),
    each pair's sphere bound is at most its exact distance (hpp-fcl's), and within the spheres'
    looseness of it (a misplaced sphere would be off by more)."""
    ik = WholeBodyIK(E, PlacoWbcOptions())  # the IK's robot: its collision pairs
    ik.set_configuration(pm.configuration(E.standing_base_transform(), q_joints))
    spheres = ik.collision_spheres
    exact = {(d.objA, d.objB): d.min_distance for d in ik.robot.distances()}
    pairs = [(p.first, p.second) for p in ik.robot.collision_model.collisionPairs]
    exact = np.array([exact[p] for p in pairs])
    bound = spheres.pair_clearances(ik.robot)
    assert np.all(bound <= exact + 1e-9)
    looseness = spheres.radii[0] + spheres.radii[1]  # the centres lie in their (symmetric) primitives
    assert np.all(exact - bound <= looseness + 1e-9)


@settings(max_examples=20, deadline=None)
@given(q_joints=wide_joint_configs)
def test_collision_sphere_levers_bound_how_far_a_joint_moves_the_spheres(q_joints):
    """In any configuration each sphere's farthest point is within its joints' levers of each
    joint between it and the trunk (so turning a joint by dq moves it at most |dq| lever);
    the rear legs and the base carry no lever."""
    ik = WholeBodyIK(E, PlacoWbcOptions())
    model, geometries = ik.robot.model, ik.robot.collision_model
    data = model.createData()
    pin.forwardKinematics(model, data, pm.configuration(E.standing_base_transform(), q_joints))
    levers = ik.collision_spheres.levers
    checked = set()
    for g in {g for p in geometries.collisionPairs for g in (p.first, p.second)}:
        obj = geometries.geometryObjects[g]
        centre, radius = _bounding_sphere(obj)
        centre_world = data.oMi[obj.parentJoint].act(centre)
        k = obj.parentJoint
        while model.parents[k] > 0:
            assert np.linalg.norm(centre_world - data.oMi[k].translation) + radius <= levers[model.idx_qs[k]] + 1e-12
            checked.add(model.names[k])
            k = model.parents[k]
    assert len(checked) == 12  # the arm's 6 and the front legs' 6
    assert not np.any(levers[:7]) and not np.any(levers[[model.idx_qs[model.getJointId(n)] for n in E.joint_names[6:12]]])


def test_collision_spheres_clear_the_default_stance_and_cover_the_ik_pairs():
    """Standing in the default pose the hand is provably clear of the trigger (so the IK's QP
    runs without the distance queries), and the spheres bound exactly the IK's 66 pairs."""
    ik, _ = _standing_ik(PlacoWbcOptions())
    moving, obstacles = SELF_COLLISION_PAIRS
    spheres = ik.collision_spheres
    assert len(spheres._a) == len(ik.robot.collision_model.collisionPairs) == 66
    assert len(spheres.frame_names) == 8  # the hand's joint, the trunk and the front legs' six
    assert spheres.clearance(ik.robot) > 0.1
    assert spheres.clear_of(ik.robot, PlacoWbcOptions().self_collision_trigger_m)
    ik.solve()
    assert not ik.self_collision_in_qp


def test_ik_with_the_collision_broad_phase_solves_the_same_steps():
    """The hand driven onto the front right hip: the IK that leaves the self-collision
    constraint out while the spheres are clear takes exactly the steps of one that keeps it in
    the QP every step, and it does put the constraint back in once the hand comes near."""
    options = PlacoWbcOptions(tcp_orientation_weight=0.3)
    gated, _ = _standing_ik(options)
    always, _ = _standing_ik(options)
    always.collision_spheres.clear_of = lambda robot, distance_m: False
    target = gated.frame("tcp")
    target[:3, 3] = gated.frame("FR_hip")[:3, 3]
    in_qp = []
    for ik in (gated, always):
        ik.set_tcp_target(target)
    for _ in range(150):
        q = gated.solve()
        in_qp.append(gated.self_collision_in_qp)
        np.testing.assert_array_equal(q, always.solve())
    assert not in_qp[0] and in_qp[-1]  # clear at first, needed at the hip
    assert _hand_clearance(gated.q) >= options.self_collision_margin_m - 1e-3


@settings(max_examples=20, deadline=None)
@given(force=vectors, arm=st.lists(st.floats(-1.0, 1.0), min_size=6, max_size=6).map(np.array))
def test_hand_force_estimate_inverts_the_arm_statics(force, arm):
    """For any arm pose and hand force (up to 17 N per axis), the arm torques that hold it
    statically (``g - J^T F``) give back ``F``; the filter converges to it and the cap holds."""
    model = E.pinocchio_model()
    data = model.createData()
    q_joints = E.default_joint_positions()
    q_joints[E.arm_joints] += 0.5 * arm
    q = pm.configuration(E.standing_base_transform(), q_joints)
    force = 10.0 * force
    g = pin.computeGeneralizedGravity(model, data, q)
    J = contact_jacobian(model, data, q, [model.getFrameId("tcp")])
    tau = (g - J.T @ force)[6:][E.arm_joints]
    estimator = HandForceEstimator(model, "tcp", E.arm_joints, time_constant_s=0.2, max_force_n=40.0)
    np.testing.assert_allclose(estimator.measure(q, tau), force, atol=1e-6)
    for _ in range(100):  # 2 s at 50 Hz: ten time constants
        estimator.update(q, tau, 0.02)
    np.testing.assert_allclose(estimator.force, force, atol=1e-3)
    capped = HandForceEstimator(model, "tcp", E.arm_joints, time_constant_s=0.0, max_force_n=5.0)
    assert np.linalg.norm(capped.update(q, tau, 0.02)) <= 5.0 + 1e-9
