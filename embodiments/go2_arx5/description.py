"""The Go2 + ARX5 legged manipulator: the one description every model of it is built from.

:func:`robot_links` returns the kinematic tree as a tuple of :class:`Link` records, parents
before children, in the controller's joint order (facts: FL, FR, RL, RR legs, each hip, thigh,
calf; then arm ``joint1`` .. ``joint6``). The MuJoCo spec (:mod:`.mjcf`), the pinocchio model
(:mod:`.pinocchio_model`) and the URDF for placo (:mod:`.urdf`) are all generated from it, so
the numbers below exist exactly once.

Frames and names
----------------
* Every link frame sits at its parent joint; ``Link.xyz`` / ``Link.rpy`` place it in the parent
  link frame at zero joint angle (URDF ``origin``: ``R = Rz(yaw) Ry(pitch) Rx(roll)``).
* Links: ``base``; ``{leg}_hip``, ``{leg}_thigh``, ``{leg}_calf``, ``{leg}_foot`` (the foot
  sphere centre, 0.213 m below the calf joint); ``arm_base`` (the fixed arm mount),
  ``link1`` .. ``link6`` and ``tcp``: the ARX5 ``end_effector`` frame, 0.22 m from ``link6``,
  which is the UMI TCP (x right, y down, z forward along the fingers). In MuJoCo the TCP is the
  ``gripper`` body with the site ``tcp`` (see :mod:`embodiments.umi_gripper.geometry`).
* Joints: legs ``{leg}_{hip,thigh,calf}_joint`` (the Unitree naming; the ``_joint`` suffix keeps
  joint and link names distinct in URDF and pinocchio), arm ``joint1`` .. ``joint6``.

Numbers (facts section 3) and the choices made where the facts give none
------------------------------------------------------------------------
* Joint origins, axes, limits, efforts, velocities, masses, PD gains, torque clips and the
  default pose are the published ones. ``effort`` is the datasheet/URDF value; the simulator
  clips torques at ``torque_clip`` (the published clip used in training, larger for the legs).
* Inertias and centres of mass are **not published**: each link is a solid primitive of the
  published mass placed where the part is (boxes for the trunk and thighs, rods between the
  joint origins for the calves and arm links, spheres for the feet). The thighs carry the calf
  motor near the hip, so their centre of mass is 1/4 of the way down.
* ``link6``'s published 0.902 kg includes gripper, fingers and camera: the shared UMI gripper
  (:func:`embodiments.umi_gripper.geometry.add_umi_gripper`) brings its own masses, and
  ``link6`` keeps the remainder. The gripper's inertia for pinocchio is measured once from
  that same gripper geometry (:func:`gripper_inertial`, fingers closed; the opening moves the
  fingers symmetrically, so the centre of mass does not depend on it).
* ``hardware_velocity`` is the ARX5 SDK's joint velocity limit (3, 2, 2, 2, 3, 3) rad/s that the
  controllers respect; for the legs it is the URDF value.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import Literal

import mujoco
import numpy as np

from core import geometry as geo
from embodiments.go2_arx5 import inertia as inr
from embodiments.go2_arx5.inertia import Inertial
from embodiments.umi_gripper.geometry import add_umi_gripper

LEGS = ("FL", "FR", "RL", "RR")  #: controller leg order
ARM_JOINTS = tuple(f"joint{i}" for i in range(1, 7))

THIGH_LENGTH = 0.213  # m, thigh joint to calf joint
CALF_LENGTH = 0.213  # m, calf joint to foot sphere centre
FOOT_RADIUS = 0.022  # m
BASE_SIZE = (0.376, 0.094, 0.114)  # m, full edge lengths of the trunk collision box
ARM_MOUNT_XYZ = (0.085, 0.0, 0.094)  # m, arm base in the base frame
TCP_XYZ = (0.22, 0.0, 0.0)  # m, end_effector in link6
TCP_RPY = (-np.pi / 2, 0.0, -np.pi / 2)  # rad, end_effector in link6
LINK6_TOTAL_MASS = 0.902  # kg, flange + gripper + fingers + camera (facts)

#: per-link masses [kg] (facts)
MASS = {
    "base": 6.921, "hip": 0.678, "thigh": 1.152, "calf": 0.154, "foot": 0.04,
    "arm_base": 0.428, "link1": 0.064, "link2": 1.165, "link3": 0.546, "link4": 0.1, "link5": 0.655,
}  # fmt: skip


@dataclass(frozen=True)
class JointSpec:
    """One revolute joint: ``axis`` ``(3,)`` in the child link frame, limits [rad],
    ``effort`` (datasheet) and ``torque_clip`` (simulation) [N m], ``velocity`` (URDF) and
    ``hardware_velocity`` (safety layer) [rad/s], PD gains ``kp`` [N m/rad], ``kd`` [N m s/rad],
    and the default-pose angle ``default`` [rad]."""

    name: str
    axis: tuple[float, float, float]
    lower: float
    upper: float
    effort: float
    velocity: float
    torque_clip: float
    kp: float
    kd: float
    default: float
    hardware_velocity: float


@dataclass(frozen=True)
class Geom:
    """A collision primitive in the link frame (MuJoCo semantics): ``box`` half sizes
    ``size`` (3,), ``sphere`` radius ``size[0]``, ``capsule`` radius ``size[0]`` along ``fromto``
    (6,), ``cylinder`` radius ``size[0]`` half length ``size[1]`` along the link axis ``axis``."""

    name: str
    kind: Literal["box", "sphere", "capsule", "cylinder"]
    size: tuple[float, ...]
    pos: tuple[float, float, float] = (0.0, 0.0, 0.0)
    fromto: tuple[float, ...] | None = None
    axis: int = 2


@dataclass(frozen=True)
class Link:
    """A link placed at ``xyz`` [m] / ``rpy`` [rad] in ``parent``; ``joint`` None = fixed.

    ``gripper`` marks the TCP link, which MuJoCo builds with the shared UMI gripper geometry.
    """

    name: str
    parent: str | None
    xyz: tuple[float, float, float]
    rpy: tuple[float, float, float]
    joint: JointSpec | None
    inertial: Inertial
    geoms: tuple[Geom, ...] = ()
    gripper: bool = False

    @property
    def T_parent_link(self) -> np.ndarray:
        """``(4, 4)`` pose of this link frame in the parent link frame at zero joint angle."""
        return geo.make_transform(rpy_to_matrix(self.rpy), np.asarray(self.xyz, float))


def rpy_to_matrix(rpy: tuple[float, float, float]) -> np.ndarray:
    """URDF fixed-axis roll-pitch-yaw [rad]: ``Rz(yaw) @ Ry(pitch) @ Rx(roll)``."""
    r, p, y = rpy
    return geo.rotvec_to_matrix([0.0, 0.0, y]) @ geo.rotvec_to_matrix([0.0, p, 0.0]) @ geo.rotvec_to_matrix([r, 0.0, 0.0])


def matrix_to_rpy(R: np.ndarray) -> tuple[float, float, float]:
    """Inverse of :func:`rpy_to_matrix` (pitch in [-pi/2, pi/2]) [rad]."""
    R = np.asarray(R, dtype=np.float64)
    pitch = np.arctan2(-R[2, 0], np.hypot(R[2, 1], R[2, 2]))
    return float(np.arctan2(R[2, 1], R[2, 2])), float(pitch), float(np.arctan2(R[1, 0], R[0, 0]))


_X, _Y, _Z = (1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0)
_ZERO = (0.0, 0.0, 0.0)

#: leg joint facts: (lower, upper, effort, velocity, torque clip) per (front/rear, part)
_LEG_LIMITS = {
    ("F", "hip"): (-1.0472, 1.0472, 23.7, 30.1, 35.278),
    ("F", "thigh"): (-1.5708, 3.4907, 23.7, 30.1, 35.278),
    ("F", "calf"): (-2.7227, -0.83776, 35.55, 20.07, 44.4),
    ("R", "hip"): (-1.0472, 1.0472, 23.7, 30.1, 35.278),
    ("R", "thigh"): (-0.5236, 4.5379, 23.7, 30.1, 35.278),
    ("R", "calf"): (-2.7227, -0.83776, 35.55, 20.07, 44.4),
}
LEG_KP, LEG_KD = 40.0, 1.0  # N m/rad, N m s/rad
#: default pose (hip, thigh, calf) [rad]; the hip sign flips on the right legs
_LEG_DEFAULT = {"F": (0.1, 0.8, -1.5), "R": (0.1, 1.0, -1.5)}

#: arm joint facts: (xyz, rpy, axis, lower, upper, effort, velocity, clip, kp, kd, default, hw velocity)
_ARM = (
    ((0.0, 0.0, 0.0603), _ZERO, _Z, -np.pi, np.pi, 30.0, 10.0, 20.0, 100.0, 3.0, 0.0, 3.0),
    ((0.02, 0.0, 0.0402), _ZERO, _Y, 0.0, 3.66519, 30.0, 10.0, 20.0, 100.0, 3.0, 0.3, 2.0),
    ((-0.264, 0.0, 0.0), (-np.pi, 0.0, 0.0), _Y, 0.0, np.pi, 30.0, 10.0, 15.0, 100.0, 3.0, 0.5, 2.0),
    ((0.245, 0.0, -0.056), _ZERO, _Y, -np.pi / 2, np.pi / 2, 30.0, 10.0, 7.0, 20.0, 2.0, 0.0, 2.0),
    ((0.06575, -0.001, -0.0825), _ZERO, _Z, -np.pi / 2, np.pi / 2, 30.0, 10.0, 5.0, 20.0, 1.0, 0.0, 3.0),
    ((0.02845, 0.0, 0.0825), (-np.pi, 0.0, 0.0), _X, -np.pi / 2, np.pi / 2, 30.0, 10.0, 5.0, 5.0, 0.5, 0.0, 3.0),
)


def _leg(leg: str) -> list[Link]:
    fr = leg[0]  # "F" or "R"
    side = 1.0 if leg[1] == "L" else -1.0
    hip_x = 0.1934 if fr == "F" else -0.1934

    def joint(part: str, axis, default: float) -> JointSpec:
        lo, hi, effort, vel, clip = _LEG_LIMITS[(fr, part)]
        return JointSpec(f"{leg}_{part}_joint", axis, lo, hi, effort, vel, clip, LEG_KP, LEG_KD, default, vel)

    d_hip, d_thigh, d_calf = _LEG_DEFAULT[fr]
    return [
        Link(
            f"{leg}_hip",
            "base",
            (hip_x, side * 0.0465, 0.0),
            _ZERO,
            joint("hip", _X, side * d_hip),
            inr.cylinder(MASS["hip"], 0.046, 0.04, axis=1, com=(0.0, side * 0.02, 0.0)),
            (Geom(f"{leg}_hip", "cylinder", (0.046, 0.02), (0.0, side * 0.02, 0.0), axis=1),),
        ),
        Link(
            f"{leg}_thigh",
            f"{leg}_hip",
            (0.0, side * 0.0955, 0.0),
            _ZERO,
            joint("thigh", _Y, d_thigh),
            inr.box(MASS["thigh"], (0.034, 0.0245, THIGH_LENGTH), com=(0.0, 0.0, -THIGH_LENGTH / 4)),
            (Geom(f"{leg}_thigh", "box", (0.017, 0.01225, THIGH_LENGTH / 2), (0.0, 0.0, -THIGH_LENGTH / 2)),),
        ),
        Link(
            f"{leg}_calf",
            f"{leg}_thigh",
            (0.0, 0.0, -THIGH_LENGTH),
            _ZERO,
            joint("calf", _Y, d_calf),
            inr.rod(MASS["calf"], np.zeros(3), np.array([0.0, 0.0, -CALF_LENGTH]), 0.012),
            (Geom(f"{leg}_calf", "capsule", (0.012,), fromto=(0.0, 0.0, 0.0, 0.0, 0.0, -CALF_LENGTH + FOOT_RADIUS)),),
        ),
        Link(
            f"{leg}_foot",
            f"{leg}_calf",
            (0.0, 0.0, -CALF_LENGTH),
            _ZERO,
            None,
            inr.sphere(MASS["foot"], FOOT_RADIUS),
            (Geom(f"{leg}_foot", "sphere", (FOOT_RADIUS,)),),
        ),
    ]


def _arm() -> list[Link]:
    links = [
        Link(
            "arm_base",
            "base",
            ARM_MOUNT_XYZ,
            _ZERO,
            None,
            inr.cylinder(MASS["arm_base"], 0.045, 0.06, axis=2, com=(0.0, 0.0, 0.03)),
            (Geom("arm_base", "cylinder", (0.045, 0.03), (0.0, 0.0, 0.03)),),
        )
    ]
    parent = "arm_base"
    # each link's shaft runs from its joint to the next joint origin (last: to the flange)
    for i, (xyz, rpy, axis, lo, hi, effort, vel, clip, kp, kd, default, hw) in enumerate(_ARM, start=1):
        name = f"link{i}"
        nxt = np.asarray(_ARM[i][0], float) if i < 6 else np.array([0.06, 0.0, 0.0])
        if i == 6:
            mass = LINK6_TOTAL_MASS - gripper_inertial().mass
        else:
            mass = MASS[name]
        radius = 0.035 if i in (2, 6) else 0.03
        geoms = (Geom(name, "capsule", (radius * 0.8,), fromto=(0.0, 0.0, 0.0, *nxt)),) if i in (2, 3, 5, 6) else ()
        links.append(
            Link(
                name,
                parent,
                xyz,
                rpy,
                JointSpec(f"joint{i}", axis, lo, hi, effort, vel, clip, kp, kd, default, hw),
                inr.rod(mass, np.zeros(3), nxt, radius),
                geoms,
            )
        )
        parent = name
    links.append(Link("tcp", "link6", TCP_XYZ, TCP_RPY, None, gripper_inertial(), gripper=True))
    return links


@functools.cache
def gripper_inertial() -> Inertial:
    """Mass properties of the shared UMI gripper (palm, camera, fingers closed) in the TCP frame."""
    model, data = _gripper_alone(fingers_open=False)
    parts = []
    for b in range(1, model.nbody):
        if model.body_mass[b] <= 0.0:
            continue
        R = data.ximat[b].reshape(3, 3)
        parts.append(Inertial(float(model.body_mass[b]), data.xipos[b].copy(), R @ np.diag(model.body_inertia[b]) @ R.T))
    return inr.combine(parts)


def _gripper_alone(fingers_open: bool) -> tuple[mujoco.MjModel, mujoco.MjData]:
    """The shared UMI gripper compiled on its own, its TCP at the origin, fingers closed or
    fully open, kinematics computed."""
    spec = mujoco.MjSpec()
    mount = spec.worldbody.add_body(name="mount")
    add_umi_gripper(spec, mount, np.eye(4), with_actuator=False)
    model = spec.compile()
    data = mujoco.MjData(model)
    if fingers_open:
        for side in ("finger_left", "finger_right"):
            data.qpos[model.joint(side).qposadr[0]] = model.jnt_range[model.joint(side).id, 1]
    mujoco.mj_forward(model, data)
    return model, data


@functools.cache
def gripper_geoms() -> tuple[Geom, ...]:
    """The shared UMI gripper's colliding boxes in the TCP frame, fingers fully open (the
    widest the gripper gets): read from that same gripper geometry, as :func:`gripper_inertial`
    is, so that kinematic models (the IK's self-collision check) see what MuJoCo collides."""
    model, data = _gripper_alone(fingers_open=True)
    geoms = []
    for g in range(model.ngeom):
        if model.geom_contype[g] == 0 and model.geom_conaffinity[g] == 0:
            continue  # visual only (the camera housing)
        if model.geom_type[g] != mujoco.mjtGeom.mjGEOM_BOX or not np.allclose(data.geom_xmat[g], np.eye(3).ravel()):
            raise ValueError(f"gripper geom {model.geom(g).name!r} is not an axis-aligned box")
        size, pos = (float(v) for v in model.geom_size[g]), (float(v) for v in data.geom_xpos[g])
        geoms.append(Geom(model.geom(g).name, "box", tuple(size), tuple(pos)))
    return tuple(geoms)


@functools.cache
def robot_links() -> tuple[Link, ...]:
    """The kinematic tree, parents first, joints in the controller order (module docstring)."""
    base = Link(
        "base",
        None,
        _ZERO,
        _ZERO,
        None,
        inr.box(MASS["base"], BASE_SIZE),
        (Geom("base", "box", tuple(s / 2 for s in BASE_SIZE)),),
    )
    links = [base]
    for leg in LEGS:
        links += _leg(leg)
    return (*links, *_arm())


def joints() -> tuple[JointSpec, ...]:
    """The 18 actuated joints in the controller order."""
    return tuple(link.joint for link in robot_links() if link.joint is not None)


def joint_names() -> tuple[str, ...]:
    return tuple(j.name for j in joints())


def joint_array(attr: str) -> np.ndarray:
    """One per-joint field (``"kp"``, ``"torque_clip"``, ``"default"`` ...) as ``(18,)``."""
    return np.array([getattr(j, attr) for j in joints()], dtype=np.float64)


def foot_frames() -> tuple[str, ...]:
    """Foot link names (sphere centres) in the controller leg order."""
    return tuple(f"{leg}_foot" for leg in LEGS)


def total_mass() -> float:
    """Sum of all link masses [kg] (the gripper included)."""
    return float(sum(link.inertial.mass for link in robot_links()))
