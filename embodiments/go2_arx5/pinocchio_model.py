"""The Go2 + ARX5 as a pinocchio model, built programmatically from :mod:`.description`.

The root joint is a free flyer named ``root_joint``; its configuration is position ``(3,)`` [m]
and quaternion in pinocchio's **xyzw** order (converted here from the project's wxyz), its
velocity is the body-frame twist (linear, angular). Then come the 18 revolute joints in the
controller order, so ``q[7:]`` and ``v[6:]`` are the controller's joint vectors.

Frames: a body frame per link (``base``, ``FL_hip`` ... ``link6``) and fixed frames for the
feet (``FL_foot`` ..., sphere centres), ``arm_base`` and ``tcp`` (the UMI TCP). Fixed links'
masses are appended to their parent joint's body, as a URDF parser would.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from core import geometry as geo
from embodiments.go2_arx5 import description as desc
from embodiments.go2_arx5.inertia import Inertial

ROOT_JOINT = "root_joint"
NQ_BASE = 7  # free-flyer configuration size
NV_BASE = 6  # free-flyer velocity size

_UNIT_AXIS_JOINTS = {
    (1.0, 0.0, 0.0): pin.JointModelRX,
    (0.0, 1.0, 0.0): pin.JointModelRY,
    (0.0, 0.0, 1.0): pin.JointModelRZ,
}


def _se3(T: np.ndarray) -> pin.SE3:
    return pin.SE3(np.ascontiguousarray(T[:3, :3]), np.ascontiguousarray(T[:3, 3]))


def _pin_inertia(inertial: Inertial) -> pin.Inertia:
    return pin.Inertia(inertial.mass, inertial.com, inertial.inertia)


def build_model() -> pin.Model:
    """A fresh pinocchio model of the robot (see the module docstring)."""
    model = pin.Model()
    model.name = "go2_arx5"
    # link name -> (pinocchio joint id, frame id of the link, T_joint_link)
    placed: dict[str, tuple[int, int, np.ndarray]] = {}
    for link in desc.robot_links():
        if link.parent is None:
            jid = model.addJoint(0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), ROOT_JOINT)
            model.appendBodyToJoint(jid, _pin_inertia(link.inertial), pin.SE3.Identity())
            joint_fid = model.addJointFrame(jid, 0)
            fid = model.addBodyFrame(link.name, jid, pin.SE3.Identity(), joint_fid)
            placed[link.name] = (jid, fid, np.eye(4))
            continue
        parent_jid, parent_fid, T_joint_parent = placed[link.parent]
        T_joint_link = T_joint_parent @ link.T_parent_link
        if link.joint is None:  # fixed link: a frame plus its mass on the parent body
            frame = pin.Frame(link.name, parent_jid, parent_fid, _se3(T_joint_link), pin.FrameType.FIXED_JOINT)
            fid = model.addFrame(frame)
            model.appendBodyToJoint(parent_jid, _pin_inertia(link.inertial.transformed(T_joint_link)), pin.SE3.Identity())
            placed[link.name] = (parent_jid, fid, T_joint_link)
            continue
        j = link.joint
        joint_model = _UNIT_AXIS_JOINTS[tuple(float(a) for a in j.axis)]()
        jid = model.addJoint(
            parent_jid, joint_model, _se3(T_joint_link), j.name,
            np.array([j.effort]), np.array([j.velocity]), np.array([j.lower]), np.array([j.upper]),
        )  # fmt: skip
        model.appendBodyToJoint(jid, _pin_inertia(link.inertial), pin.SE3.Identity())
        joint_fid = model.addJointFrame(jid, parent_fid)
        fid = model.addBodyFrame(link.name, jid, pin.SE3.Identity(), joint_fid)
        placed[link.name] = (jid, fid, np.eye(4))
    return model


def configuration(T_world_base: np.ndarray, q_joints: np.ndarray) -> np.ndarray:
    """Pinocchio configuration ``(25,)`` from a base pose ``(4, 4)`` and joint angles ``(18,)``."""
    p, q_wxyz = geo.transform_to_pose(T_world_base)
    return np.concatenate([p, geo.quat_to_xyzw(q_wxyz), np.asarray(q_joints, float)])


def base_transform(q: np.ndarray) -> np.ndarray:
    """``T_world_base`` ``(4, 4)`` of a pinocchio configuration ``(25,)``."""
    return geo.pose_to_transform(q[:3], geo.quat_from_xyzw(q[3:7]))


def frame_transform(model: pin.Model, data: pin.Data, frame: str) -> np.ndarray:
    """``T_world_frame`` ``(4, 4)`` after :func:`pinocchio.framesForwardKinematics`."""
    return data.oMf[model.getFrameId(frame)].homogeneous.copy()
