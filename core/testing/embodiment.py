"""Contract checks for embodiments (see :mod:`core.interfaces.embodiment` for the invariants)."""

from __future__ import annotations

import mujoco
import numpy as np

from core import geometry as geo
from core.capabilities import Capability
from core.testing.checks import check
from core.testing.scenes import floor_scene
from core.umi import R_OPTICAL_MJCAMERA, T_CAMERA_TCP

HOLD_SECONDS = 1.0


@check("embodiments")
def check_joint_names_unique(subject) -> None:
    names = subject.instance.joint_names
    assert len(names) > 0, "an embodiment needs at least one joint"
    assert len(set(names)) == len(names), f"joint names must be unique, got {names}"


@check("embodiments")
def check_capabilities_match_registration(subject) -> None:
    got, declared = frozenset(subject.instance.capabilities), subject.entry.capabilities
    assert got == declared, f"the instance has capabilities {sorted(got)} but registered {sorted(declared)}"


@check("embodiments")
def check_build_spec_is_fresh(subject) -> None:
    a, b = subject.instance.build_spec(), subject.instance.build_spec()
    assert a is not b, "build_spec() must return a new MjSpec each call"
    assert a.body(subject.instance.base_body) is not None, f"no base body {subject.instance.base_body!r}"


@check("embodiments")
def check_compiles_in_a_scene(subject) -> None:
    model, _ = floor_scene(subject.instance)
    emb = subject.instance
    assert mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, emb.tcp_site) >= 0, f"no TCP site {emb.tcp_site!r}"
    assert mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, emb.base_body) >= 0, f"no base body {emb.base_body!r}"


@check("embodiments", when=Capability.WRIST_CAMERA)
def check_camera_to_tcp_transform(subject) -> None:
    """The compiled camera must sit where the embodiment promises, and that is UMI's geometry."""
    emb = subject.instance
    model, data = floor_scene(emb)
    mujoco.mj_forward(model, data)
    cam = model.camera(emb.wrist_camera).id
    tcp = model.site(emb.tcp_site).id
    T_world_mjcam = geo.make_transform(data.cam_xmat[cam].reshape(3, 3), data.cam_xpos[cam])
    T_world_optical = T_world_mjcam @ geo.make_transform(R_OPTICAL_MJCAMERA.T)
    T_world_tcp = geo.make_transform(data.site_xmat[tcp].reshape(3, 3), data.site_xpos[tcp])
    measured = geo.relative_transform(T_world_optical, T_world_tcp)
    np.testing.assert_allclose(measured, emb.T_camera_tcp, atol=1e-6, err_msg="camera-to-TCP in the model")
    np.testing.assert_allclose(emb.T_camera_tcp, T_CAMERA_TCP, atol=1e-9, err_msg="must equal UMI's camera-to-TCP")


@check("embodiments")
def check_default_pose_within_limits(subject) -> None:
    emb = subject.instance
    q = emb.default_joint_positions()
    lo, hi = emb.joint_limits()
    assert q.shape == (emb.num_joints,), f"default pose shape {q.shape}, expected ({emb.num_joints},)"
    assert np.all(lo <= q) and np.all(q <= hi), f"default pose {q} outside limits [{lo}, {hi}]"
    v = emb.joint_velocity_limits()
    assert v.shape == (emb.num_joints,) and np.all(v > 0), "velocity limits must be positive, one per joint"


@check("embodiments")
def check_holds_default_pose(subject) -> None:
    """Reset to the default pose and hold it for 1 s: finite state of the right shapes, not fallen."""
    emb = subject.instance
    model, data = floor_scene(emb)
    act = emb.make_actuator(model, data)
    q0 = emb.default_joint_positions()
    act.set_joint_positions(q0, emb.gripper_range[1])
    act.reset(q0, emb.gripper_range[1])
    for _ in range(int(HOLD_SECONDS / model.opt.timestep)):
        act.apply()
        mujoco.mj_step(model, data)
    state = act.read_state(data.time)
    n = emb.num_joints
    for name in ("q", "qd", "tau"):
        arr = getattr(state, name)
        assert arr.shape == (n,), f"state.{name} has shape {arr.shape}, expected ({n},)"
        assert np.all(np.isfinite(arr)), f"state.{name} is not finite after holding"
    assert geo.is_rigid(state.T_base_tcp), "T_base_tcp must be a rigid transform"
    reason = emb.fall_reason(act.T_world_base())
    assert reason == "", f"fall_reason says the robot fell while it holds its default pose: {reason!r}"


@check("embodiments", when=Capability.GRIPPER)
def check_gripper_reaches_width(subject) -> None:
    from core.values import JointCommand

    emb = subject.instance
    model, data = floor_scene(emb)
    act = emb.make_actuator(model, data)
    q0 = emb.default_joint_positions()
    lo, hi = emb.gripper_range
    assert 0.0 <= lo < hi, f"gripper range {emb.gripper_range} must be increasing and non-negative"
    act.set_joint_positions(q0, hi)
    act.reset(q0, hi)
    target = lo + 0.4 * (hi - lo)
    n = emb.num_joints
    act.set_command(JointCommand(data.time, q0, np.zeros(n), np.zeros(n), target))
    for _ in range(int(HOLD_SECONDS / model.opt.timestep)):
        act.apply()
        mujoco.mj_step(model, data)
    width = act.read_state(data.time).gripper_width
    assert abs(width - target) < 0.005, f"gripper width {width:.4f} m after 1 s, commanded {target:.4f} m"


@check("embodiments")
def check_tcp_response_is_none_or_a_response(subject) -> None:
    from core.tcp_response import TcpResponse

    response = subject.instance.tcp_response()
    assert response is None or isinstance(response, TcpResponse), (
        f"tcp_response() must return a core.tcp_response.TcpResponse or None (stiff), got {type(response).__name__}"
    )


def declared_response_gaps(emb, step: np.ndarray, seconds: float = 0.4) -> tuple[np.ndarray, np.ndarray]:
    """``(position gaps (n,) [m], angle gaps (n,) [rad])``, one per physics step, between a
    floating body given the TCP target ``step`` (4, 4) in its base frame from rest and its
    declared :meth:`tcp_response` run on the same held target."""
    from core.tcp_response import TcpResponseFilter
    from core.values import JointCommand, PreviewTargets

    model, data = floor_scene(emb)
    act = emb.make_actuator(model, data)
    q0 = emb.default_joint_positions()
    width = emb.gripper_range[1]
    act.set_joint_positions(q0, width)
    act.reset(q0, width)
    T0 = act.read_state(0.0).T_base_tcp
    target = T0 @ step
    p, quat = geo.transform_to_pose(target)
    n = emb.num_joints
    act.set_command(JointCommand(0.0, np.concatenate([p, quat]), np.zeros(n), np.zeros(n), width))
    response = TcpResponseFilter(emb.tcp_response(), model.opt.timestep)
    response.start(T0)
    preview = PreviewTargets(now=0.0, times=np.zeros(1), T_task_tcp=target[None], gripper_width=np.array([width]))
    gaps = []
    for _ in range(int(seconds / model.opt.timestep)):
        act.apply()
        mujoco.mj_step(model, data)
        T_body = act.read_state(data.time).T_base_tcp
        T_model = response.step(preview).T_task_tcp[0]
        gaps.append((np.linalg.norm(T_body[:3, 3] - T_model[:3, 3]), geo.geodesic_angle(T_body[:3, :3], T_model[:3, :3])))
    return tuple(np.array(gaps).T)


#: the steps the declared response is checked on (TCP frame): a move and a turn about the fingers
RESPONSE_STEP_M = np.array([0.02, -0.01, 0.015])
RESPONSE_TURN_RAD = 0.15


@check("embodiments", when=Capability.FLOATING, only_if=lambda s: s.instance.tcp_response() is not None)
def check_declared_tcp_response_is_followed(subject) -> None:
    """A floating body (its joints are the TCP pose, ``x y z qw qx qy qz``) that declares a
    response moves as it says: a 2.7 cm step within 8 % of it, a 0.15 rad turn within 12 %
    (each alone: a step of both also tilts a body whose force acts away from its centre of mass)."""
    emb = subject.instance
    position_gap, _ = declared_response_gaps(emb, geo.make_transform(np.eye(3), RESPONSE_STEP_M))
    step = float(np.linalg.norm(RESPONSE_STEP_M))
    assert position_gap.max() < 0.08 * step, (
        f"after a {100 * step:.1f} cm step target the TCP is up to {100 * position_gap.max():.2f} cm from where "
        f"its declared response {emb.tcp_response()} puts it: declare the response it has"
    )
    _, angle_gap = declared_response_gaps(emb, geo.make_transform(geo.rotvec_to_matrix(np.array([0, 0, RESPONSE_TURN_RAD]))))
    assert angle_gap.max() < 0.12 * RESPONSE_TURN_RAD, (
        f"after a {RESPONSE_TURN_RAD} rad turn target the TCP is up to {angle_gap.max():.3f} rad from its declared "
        f"response {emb.tcp_response()}: declare the response it has"
    )
