"""The Go2 + ARX5 as a MuJoCo ``MjSpec``, built from :mod:`.description`.

* Root body ``base`` on the free joint ``base_freejoint``; one body per link, named as the
  link; hinge joints named as in the description (``FL_hip_joint`` ... ``joint6``) with
  armature :data:`ARMATURE` and damping :data:`DAMPING`; fixed links are jointless bodies.
* Actuators: one torque motor per joint, named as the joint, ``ctrl`` in N m limited to the
  joint's ``torque_clip``; the PD loop runs in :mod:`.actuator`. The UMI gripper's position
  actuator ``gripper`` comes with the shared gripper geometry.
* Sites ``FL_foot`` ... at the foot sphere centres; ``tcp`` and camera ``wrist_camera`` from
  :func:`embodiments.umi_gripper.geometry.add_umi_gripper`, attached at the end_effector frame.
* Collision: robot primitives have ``contype=2, conaffinity=1``: they touch the floor and
  objects (MuJoCo's default 1/1) but not each other (no self-collision). The gripper's own
  geoms (default 1/1) are excluded against ``link5`` / ``link6``.
* Inertias are explicit per body (the description's), so geom sizes do not change masses.
"""

from __future__ import annotations

import mujoco
import numpy as np

from core import geometry as geo
from embodiments.go2_arx5 import description as desc
from embodiments.go2_arx5.description import Geom, Link
from embodiments.umi_gripper.geometry import add_umi_gripper

ARMATURE = 0.01  # kg m^2, reflected rotor inertia of every joint
DAMPING = 0.05  # N m s/rad, passive joint damping
FOOT_FRICTION = (1.0, 0.02, 0.0001)  # sliding, torsional, rolling
ROBOT_CONTYPE, ROBOT_CONAFFINITY = 2, 1
FREE_JOINT = "base_freejoint"

_GEOM_TYPES = {
    "box": mujoco.mjtGeom.mjGEOM_BOX,
    "sphere": mujoco.mjtGeom.mjGEOM_SPHERE,
    "capsule": mujoco.mjtGeom.mjGEOM_CAPSULE,
    "cylinder": mujoco.mjtGeom.mjGEOM_CYLINDER,
}
# rotation that turns a cylinder's local z into link axis x / y / z
_AXIS_QUAT = {
    0: geo.matrix_to_quat(geo.rotvec_to_matrix([0.0, np.pi / 2, 0.0])),
    1: geo.matrix_to_quat(geo.rotvec_to_matrix([-np.pi / 2, 0.0, 0.0])),
    2: np.array([1.0, 0.0, 0.0, 0.0]),
}


def build_spec(*, damping: float = DAMPING, armature: float = ARMATURE) -> mujoco.MjSpec:
    """A fresh spec of the robot alone (see the module docstring)."""
    spec = mujoco.MjSpec()
    spec.modelname = "go2_arx5"
    spec.compiler.degree = False  # joint ranges in rad (kept when attached into a scene)
    bodies: dict[str, mujoco.MjsBody] = {}
    for link in desc.robot_links():
        if link.gripper:
            add_umi_gripper(spec, bodies[link.parent], link.T_parent_link)
            continue
        parent = spec.worldbody if link.parent is None else bodies[link.parent]
        p, q = geo.transform_to_pose(link.T_parent_link)
        body = parent.add_body(name=link.name, pos=p, quat=q)
        _set_inertial(body, link)
        if link.parent is None:
            body.add_freejoint(name=FREE_JOINT)
        elif link.joint is not None:
            j = link.joint
            body.add_joint(
                name=j.name, type=mujoco.mjtJoint.mjJNT_HINGE, axis=list(j.axis), range=[j.lower, j.upper],
                limited=mujoco.mjtLimited.mjLIMITED_TRUE, armature=armature, damping=damping,
            )  # fmt: skip
        for g in link.geoms:
            _add_geom(body, g)
        if link.name.endswith("_foot"):
            body.add_site(name=link.name, size=[0.005, 0.005, 0.005])
        bodies[link.name] = body
    for j in desc.joints():
        spec.add_actuator(
            name=j.name, target=j.name, trntype=mujoco.mjtTrn.mjTRN_JOINT,
            ctrlrange=[-j.torque_clip, j.torque_clip], ctrllimited=mujoco.mjtLimited.mjLIMITED_TRUE,
        )  # fmt: skip
    for arm_link in ("link5", "link6"):
        for gripper_body in ("gripper", "finger_left", "finger_right"):
            spec.add_exclude(bodyname1=arm_link, bodyname2=gripper_body)
    return spec


def _set_inertial(body: mujoco.MjsBody, link: Link) -> None:
    moments, axes = link.inertial.principal()
    body.explicitinertial = True
    body.mass = link.inertial.mass
    body.ipos = link.inertial.com
    body.iquat = geo.matrix_to_quat(axes)
    body.inertia = np.maximum(moments, 1e-9)


def _add_geom(body: mujoco.MjsBody, g: Geom) -> None:
    kwargs = dict(
        name=g.name, type=_GEOM_TYPES[g.kind], contype=ROBOT_CONTYPE, conaffinity=ROBOT_CONAFFINITY,
        mass=0.0, rgba=[0.35, 0.35, 0.4, 1.0],
    )  # fmt: skip
    if g.kind == "capsule":
        kwargs["fromto"] = list(g.fromto)
        kwargs["size"] = [g.size[0], 0.0, 0.0]
    elif g.kind == "cylinder":
        kwargs["pos"] = list(g.pos)
        kwargs["quat"] = _AXIS_QUAT[g.axis]
        kwargs["size"] = [g.size[0], g.size[1], 0.0]
    else:
        kwargs["pos"] = list(g.pos)
        kwargs["size"] = list(g.size) + [0.0] * (3 - len(g.size))
    if g.kind == "sphere":  # feet
        kwargs["friction"] = list(FOOT_FRICTION)
        kwargs["condim"] = 3
    body.add_geom(**kwargs)
