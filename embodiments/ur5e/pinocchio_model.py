"""The UR5e as a ``pinocchio.Model``, built from :mod:`embodiments.ur5e.description`.

Same frames as the MuJoCo model: the universe is the ``base`` frame (DH frame 0), joint ``i``
(a revolute joint about its local z, named like the MuJoCo joint) sits at
``description.joint_origin(i)`` in its parent, each link's body frame carries its inertial, and
joint frames are named like the joints, body frames like the links, and two operational frames
hang on ``wrist_3``: ``flange`` (DH frame 6, ``tool0``) and ``tcp``
(the UMI TCP, ``T_FLANGE_TCP`` further). Configuration order = ``JOINT_NAMES``; ``nq = nv = 6``.

Dynamics cover the arm's links only (the gripper's 0.41 kg is left out); the kinematics are
exact. Joint limits, velocity limits and efforts are those of the description.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from embodiments.ur5e import description as ur

TCP_FRAME = "tcp"
FLANGE_FRAME = "flange"


def build_model() -> pin.Model:
    """A fresh pinocchio model of the arm with frames ``flange`` and ``tcp``."""
    model = pin.Model()
    model.name = "ur5e"
    parent = 0  # the universe: the base frame
    parent_frame = 0
    for i, link in enumerate(ur.LINKS):
        parent = model.addJoint(
            parent, pin.JointModelRZ(), pin.SE3(ur.joint_origin(i)), link.joint,
            np.array([link.effort]), np.array([link.velocity]),
            np.array([-ur.JOINT_RANGE]), np.array([ur.JOINT_RANGE]),
        )
        inertia = pin.Inertia(link.mass, ur.link_com(link), ur.link_inertia(link))
        model.appendBodyToJoint(parent, inertia, pin.SE3.Identity())
        joint_frame = model.addJointFrame(parent, parent_frame)
        parent_frame = model.addBodyFrame(link.link, parent, pin.SE3.Identity(), joint_frame)
    model.armature = np.full(model.nv, ur.ARMATURE)
    flange = pin.Frame(FLANGE_FRAME, parent, parent_frame, pin.SE3(ur.T_WRIST3_FLANGE), pin.FrameType.OP_FRAME)
    flange_id = model.addFrame(flange, False)
    model.addFrame(pin.Frame(TCP_FRAME, parent, flange_id, pin.SE3(ur.T_WRIST3_TCP), pin.FrameType.OP_FRAME), False)
    return model
