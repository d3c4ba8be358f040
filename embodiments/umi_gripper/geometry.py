"""The UMI gripper geometry, shared by every embodiment that carries it.

Frames and the camera-to-TCP transform are UMI's conventions, defined once in :mod:`core.umi`.

:func:`add_umi_gripper` adds the palm, the two parallel fingers (0-0.085 m opening, one
position actuator), the TCP site and the wrist camera under a parent body, so that the TCP
sits at ``T_parent_tcp``. Collision geometry is boxes only.
"""

from __future__ import annotations

import mujoco
import numpy as np

from core import geometry as geo
from core.umi import CAMERA_TO_TCP_TRANSLATION, GRIPPER_MAX_WIDTH, R_OPTICAL_MJCAMERA, T_CAMERA_TCP

__all__ = ["CAMERA_TO_TCP_TRANSLATION", "GRIPPER_MAX_WIDTH", "R_OPTICAL_MJCAMERA", "T_CAMERA_TCP", "add_umi_gripper"]
FINGER_LENGTH = 0.08  # m, along the TCP z
PAD_HALF_WIDTH = 0.012  # m, half the finger pads' width, along the TCP y
FINGER_MASS = 0.03  # kg each
PALM_MASS = 0.35  # kg (palm, camera, mount)
WRIST_CAMERA_FOVY = 70.0  # deg; GoPro fisheye cropped to the 224 px policy input
GRIPPER_KP = 400.0  # N/m position gain of the finger actuator


def add_umi_gripper(
    spec: mujoco.MjSpec,
    parent: mujoco.MjsBody,
    T_parent_tcp: np.ndarray,
    *,
    with_actuator: bool = True,
) -> mujoco.MjsBody:
    """Add the gripper under ``parent`` with its TCP at ``T_parent_tcp`` ``(4, 4)``.

    Creates body ``gripper`` (palm + camera housing), bodies ``finger_left`` / ``finger_right``
    on slide joints ``finger_left`` / ``finger_right`` (each 0 to 0.0425 m, coupled by an
    equality so the opening is symmetric), site ``tcp``, camera ``wrist_camera`` and, with
    ``with_actuator``, the position actuator ``gripper`` whose control is the finger-tip
    opening [m] (0-0.085). Returns the ``gripper`` body, whose frame is the TCP frame.
    """
    p, q = geo.transform_to_pose(T_parent_tcp)
    body = parent.add_body(name="gripper", pos=p, quat=q)
    # palm: behind the fingers (-z in the TCP frame), camera above it (-y)
    body.add_geom(
        name="gripper_palm", type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.06, 0.02, 0.03],
        pos=[0.0, 0.0, -FINGER_LENGTH - 0.03], mass=PALM_MASS, rgba=[0.2, 0.2, 0.22, 1],
    )
    cam_in_tcp = geo.transform_points(geo.invert_transform(T_CAMERA_TCP), np.zeros(3))
    body.add_geom(
        name="gripper_camera_housing", type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.03, 0.02, 0.02],
        pos=cam_in_tcp - np.array([0.0, 0.0, 0.02]), mass=0.05, rgba=[0.1, 0.1, 0.1, 1],
        contype=0, conaffinity=0,
    )
    body.add_site(name="tcp", pos=[0, 0, 0], size=[0.005, 0.005, 0.005], rgba=[1, 0, 0, 1])
    body.add_camera(
        name="wrist_camera", pos=cam_in_tcp, quat=geo.matrix_to_quat(R_OPTICAL_MJCAMERA),
        fovy=WRIST_CAMERA_FOVY,
    )
    half = GRIPPER_MAX_WIDTH / 2.0
    for side, sign in (("left", -1.0), ("right", 1.0)):
        finger = body.add_body(name=f"finger_{side}", pos=[0.0, 0.0, 0.0])
        finger.add_joint(
            name=f"finger_{side}", type=mujoco.mjtJoint.mjJNT_SLIDE, axis=[sign, 0.0, 0.0],
            range=[0.0, half], damping=5.0, armature=0.01,
        )
        finger.add_geom(
            name=f"finger_{side}_pad", type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.006, PAD_HALF_WIDTH, FINGER_LENGTH / 2],
            pos=[sign * 0.006, 0.0, -FINGER_LENGTH / 2], mass=FINGER_MASS,
            friction=[1.5, 0.02, 0.001], condim=4, solref=[0.01, 1.0], solimp=[0.95, 0.99, 0.001, 0.5, 2.0],
            rgba=[0.9, 0.9, 0.9, 1], priority=1,
        )
    # the pads touch at width 0: no permanent self-contact between the fingers
    spec.add_exclude(bodyname1="finger_left", bodyname2="finger_right")
    spec.add_equality(
        type=mujoco.mjtEq.mjEQ_JOINT, name1="finger_left", name2="finger_right",
        objtype=mujoco.mjtObj.mjOBJ_JOINT, data=[0, 1, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0],
    )
    if with_actuator:
        # control = full opening [m]; each finger moves half of it
        spec.add_actuator(
            name="gripper", target="finger_left", trntype=mujoco.mjtTrn.mjTRN_JOINT,
            gaintype=mujoco.mjtGain.mjGAIN_FIXED, gainprm=[GRIPPER_KP * 0.5] + [0] * 9,
            biastype=mujoco.mjtBias.mjBIAS_AFFINE, biasprm=[0, -GRIPPER_KP, -20.0] + [0] * 7,
            ctrlrange=[0.0, GRIPPER_MAX_WIDTH], ctrllimited=True, forcerange=[-80, 80], forcelimited=True,
        )
    return body


def gripper_width(model: mujoco.MjModel, data: mujoco.MjData) -> float:
    """Current finger-tip opening [m] (sum of both slide joints)."""
    left = model.joint("finger_left")
    right = model.joint("finger_right")
    return float(data.qpos[left.qposadr[0]] + data.qpos[right.qposadr[0]])
