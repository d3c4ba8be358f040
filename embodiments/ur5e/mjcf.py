"""The UR5e as a MuJoCo ``MjSpec``, built from :mod:`embodiments.ur5e.description`.

Structure: fixed body ``base`` (no free joint: the task attaches it, on a table or pedestal)
-> ``shoulder_link`` ... ``wrist_3_link`` on hinge joints ``shoulder_pan`` ... ``wrist_3``
(axis z of each body, see the description's per-joint origins) -> the UMI gripper, whose body
``gripper`` (site ``tcp``, camera ``wrist_camera``) sits at ``T_WRIST3_TCP``.

Collision geometry is primitives only: a cylinder for the base housing, one capsule per link on
its DH segment, housing cylinders about the shoulder-lift and elbow axes, and a mount cylinder
from the flange to the gripper palm. Every geom is massless; each link carries the explicit
inertial of the description.

Actuation: one position actuator per joint, named like the joint, with ``kp`` / ``kv`` from
``SERVO_KP`` / ``SERVO_KV``, its force clipped to the datasheet effort. Like the UR controller,
the arm compensates its own weight and the gripper's (MuJoCo ``gravcomp`` routed through the
actuators, so gravity compensation plus servo force together stay inside the effort limits).
"""

from __future__ import annotations

import mujoco
import numpy as np

from core import geometry as geo
from embodiments.umi_gripper.geometry import add_umi_gripper
from embodiments.ur5e import description as ur

ARM_RGBA = (0.62, 0.66, 0.70, 1.0)
JOINT_RGBA = (0.15, 0.35, 0.60, 1.0)
GRIPPER_BODIES = ("gripper", "finger_left", "finger_right")


def build_spec(*, gravity_compensation: bool = True) -> mujoco.MjSpec:
    """A fresh spec of the UR5e with the UMI gripper; root body ``base``.

    ``gravity_compensation``: when True (the UR's own behaviour) the links and the gripper are
    weightless to the servos (their weight is cancelled through the actuators).
    """
    spec = mujoco.MjSpec()
    spec.modelname = "ur5e"
    spec.compiler.degree = False  # every angle below is in radians
    base = spec.worldbody.add_body(name="base")
    base.add_geom(
        name="base_housing", type=mujoco.mjtGeom.mjGEOM_CYLINDER, size=[ur.BASE_RADIUS, ur.BASE_HEIGHT / 2, 0.0],
        pos=[0.0, 0.0, ur.BASE_HEIGHT / 2], rgba=JOINT_RGBA, mass=0.0,
    )
    parent = base
    for i, link in enumerate(ur.LINKS):
        parent = _add_link(spec, parent, i, link, gravity_compensation)
    wrist_3 = parent
    add_umi_gripper(spec, wrist_3, ur.T_WRIST3_TCP)
    # the base is welded to the world, so MuJoCo's parent-child filter does not cover this pair
    spec.add_exclude(bodyname1="base", bodyname2=ur.LINKS[0].link)
    # mount: flange -> back face of the gripper palm (read from the gripper's own geometry), its
    # radius the palm's half depth: the wrist camera sits above the palm, and a wider mount would
    # stand out above the palm's back edge in its view, a robot-only feature the hand-held
    # demonstrations never show (a 35 mm radius did, and sent the policy elsewhere)
    palm = spec.geom("gripper_palm")
    palm_back_to_tcp = -(palm.pos[2] - palm.size[2])
    mount_len = ur.TCP_OFFSET - palm_back_to_tcp
    wrist_3.add_geom(
        name="gripper_mount", type=mujoco.mjtGeom.mjGEOM_CYLINDER, size=[palm.size[1], mount_len / 2, 0.0],
        pos=ur.T_WRIST3_FLANGE[:3, 3] + np.array([0.0, 0.0, mount_len / 2]), rgba=JOINT_RGBA, mass=0.0,
    )
    for name in GRIPPER_BODIES:
        spec.body(name).gravcomp = 1.0 if gravity_compensation else 0.0
    for name in ("finger_left", "finger_right"):
        spec.joint(name).actgravcomp = gravity_compensation
    return spec


def _add_link(
    spec: mujoco.MjSpec, parent: mujoco.MjsBody, i: int, link: ur.LinkSpec, gravity_compensation: bool
) -> mujoco.MjsBody:
    pos, quat = geo.transform_to_pose(ur.joint_origin(i))
    body = parent.add_body(name=link.link, pos=pos, quat=quat)
    body.explicitinertial = True
    body.mass = link.mass
    body.ipos = ur.link_com(link)
    inertia = ur.link_inertia(link)
    body.fullinertia = [inertia[0, 0], inertia[1, 1], inertia[2, 2], inertia[0, 1], inertia[0, 2], inertia[1, 2]]
    body.gravcomp = 1.0 if gravity_compensation else 0.0
    body.add_joint(
        name=link.joint, type=mujoco.mjtJoint.mjJNT_HINGE, axis=[0.0, 0.0, 1.0],
        range=[-ur.JOINT_RANGE, ur.JOINT_RANGE], limited=mujoco.mjtLimited.mjLIMITED_TRUE,
        armature=ur.ARMATURE, actgravcomp=gravity_compensation,
        actfrcrange=[-link.effort, link.effort], actfrclimited=mujoco.mjtLimited.mjLIMITED_TRUE,
    )
    start, end = ur.link_tube(i)
    body.add_geom(
        name=f"{link.link}_tube", type=mujoco.mjtGeom.mjGEOM_CAPSULE, size=[link.radius, 0.0, 0.0],
        fromto=np.concatenate([start, end]), rgba=ARM_RGBA, mass=0.0,
    )
    if link.housing_radius > 0.0:  # joint housing about the joint axis, from the origin to the tube
        offset = ur.tube_offset(link)
        half = (abs(offset) + link.housing_radius) / 2
        body.add_geom(
            name=f"{link.link}_housing", type=mujoco.mjtGeom.mjGEOM_CYLINDER, size=[link.housing_radius, half, 0.0],
            pos=[0.0, 0.0, offset / 2], rgba=JOINT_RGBA, mass=0.0,
        )
    k = ur.SERVO_KP[i]
    spec.add_actuator(
        name=link.joint, target=link.joint, trntype=mujoco.mjtTrn.mjTRN_JOINT,
        gaintype=mujoco.mjtGain.mjGAIN_FIXED, gainprm=[k] + [0.0] * 9,
        biastype=mujoco.mjtBias.mjBIAS_AFFINE, biasprm=[0.0, -k, -ur.SERVO_KV[i]] + [0.0] * 7,
        ctrllimited=mujoco.mjtLimited.mjLIMITED_FALSE,
        forcerange=[-link.effort, link.effort], forcelimited=mujoco.mjtLimited.mjLIMITED_TRUE,
    )
    return body
