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
