"""The UR5e, described once: the one source of truth for the MuJoCo and pinocchio models.

Numbers (facts §4): the standard Denavit-Hartenberg table (a, d, alpha), the link masses and
centres of mass, reach 0.85 m, joint range +-2 pi, about 180 deg/s per joint, and the
datasheet efforts (150, 150, 150, 28, 28, 28) N m.

Conventions
-----------
* **Standard DH** (Craig's "distal" form is *not* used): the transform from DH frame ``i-1`` to
  DH frame ``i`` is ``Rz(theta_i) Tz(d_i) Tx(a_i) Rx(alpha_i)``; joint ``i`` turns about
  ``z_{i-1}``; link ``i``'s centre of mass is given in DH frame ``i`` (the frame at the link's
  distal end). DH frame 0 is the ``base`` frame: origin on the shoulder-pan axis in the mounting
  plane, z up. DH frame 6 is the tool flange (``tool0``): z along the tool axis, out of the
  flange.
* **Per-joint origins** (what MuJoCo bodies and pinocchio joints need): the body of link ``i``
  has its origin on joint ``i``'s axis with z along that axis, and is DH frame ``i-1`` turned by
  ``theta_i`` about z. Regrouping the DH product
  ``T_base_flange = prod_i Rz(theta_i) X_i`` with ``X_i = Tz(d_i) Tx(a_i) Rx(alpha_i)`` gives
  ``T_base_flange = [X_0 Rz(theta_1)] [X_1 Rz(theta_2)] ... [X_5 Rz(theta_6)] X_6`` with
  ``X_0 = I``: joint ``i`` sits at ``X_{i-1}`` in link ``i-1``'s body (:func:`joint_origin`), the
  flange at ``X_6`` in the last body (:data:`T_WRIST3_FLANGE`), and DH frame ``i`` at ``X_i`` in
  link ``i``'s body (used to move the centres of mass into the body frames).
* **TCP**: UMI convention (x right, y down, z forward along the fingers). ``T_FLANGE_TCP`` has no
  rotation, so TCP z is the tool axis and the TCP x/y axes are the flange's; the wrist camera
  therefore sits on the flange's -y side. The TCP offset along the tool axis is the UMI
  gripper's own mount-screw-to-finger-tip distance, 0.205 m (facts §1), where the UMI-on-UR5e
  setup with a WSG50 gripper used 0.235 m; a mount cylinder fills the gap between the flange and
  the gripper palm.

Approximations (not in facts): link rotational inertias are those of a solid cylinder along the
link's DH segment (:func:`link_inertia`); collision radii are rough UR5e housing sizes.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from core import geometry as geo


@dataclass(frozen=True)
class LinkSpec:
    """One DH row plus the joint that drives it and the link it moves.

    ``a``, ``d`` [m], ``alpha`` [rad]: standard DH; ``mass`` [kg]; ``com`` [m] ``(3,)`` in DH
    frame ``i``; ``effort`` [N m], ``velocity`` [rad/s]: joint limits; ``radius`` [m]: collision
    capsule radius of the link; ``housing_radius`` [m]: radius of the joint housing cylinder
    added when the DH segment is a common normal (``a != 0``), 0 for none.
    """

    joint: str
    link: str
    a: float
    d: float
    alpha: float
    mass: float
    com: tuple[float, float, float]
    effort: float
    velocity: float
    radius: float
    housing_radius: float = 0.0


SPEED = np.pi  # rad/s, about 180 deg/s on every joint (datasheet)

LINKS: tuple[LinkSpec, ...] = (
    LinkSpec("shoulder_pan", "shoulder_link", 0.0, 0.1625, np.pi / 2, 3.761, (0.0, -0.02561, 0.00193), 150.0, SPEED, 0.06),
    LinkSpec("shoulder_lift", "upper_arm_link", -0.425, 0.0, 0.0, 8.058, (0.2125, 0.0, 0.11336), 150.0, SPEED, 0.05, 0.06),
    LinkSpec("elbow", "forearm_link", -0.3922, 0.0, 0.0, 2.846, (0.15, 0.0, 0.0265), 150.0, SPEED, 0.04, 0.05),
    LinkSpec("wrist_1", "wrist_1_link", 0.0, 0.1333, np.pi / 2, 1.37, (0.0, -0.0018, 0.01634), 28.0, SPEED, 0.045),
    LinkSpec("wrist_2", "wrist_2_link", 0.0, 0.0997, -np.pi / 2, 1.3, (0.0, 0.0018, 0.01634), 28.0, SPEED, 0.045),
    LinkSpec("wrist_3", "wrist_3_link", 0.0, 0.0996, 0.0, 0.365, (0.0, 0.0, -0.001159), 28.0, SPEED, 0.04),
)

JOINT_NAMES: tuple[str, ...] = tuple(link.joint for link in LINKS)
LINK_NAMES: tuple[str, ...] = tuple(link.link for link in LINKS)
NUM_JOINTS = len(LINKS)

REACH = 0.85  # m, datasheet reach (base axis to wrist)
JOINT_RANGE = 2.0 * np.pi  # rad, each joint turns +-2 pi
Q_LOWER = np.full(NUM_JOINTS, -JOINT_RANGE)
Q_UPPER = np.full(NUM_JOINTS, JOINT_RANGE)
VELOCITY_LIMIT = np.array([link.velocity for link in LINKS])  # rad/s
EFFORT_LIMIT = np.array([link.effort for link in LINKS])  # N m
ARMATURE = 0.01  # kg m^2, reflected rotor inertia on every joint

#: Position-servo gains per joint: stiffness [N m / rad] and damping [N m s / rad]. Chosen so the
#: servo is stable under explicit Euler at 5 ms down to the smallest joint inertia (the wrist_3
#: rotor and gripper, about 0.011 kg m^2) and tracks within a few mrad with gravity compensated.
SERVO_KP = np.array([2000.0, 2000.0, 1500.0, 300.0, 300.0, 150.0])
SERVO_KV = np.array([40.0, 40.0, 30.0, 3.0, 3.0, 1.5])

#: Home: elbow up, TCP pointing straight down about 0.5 m in front of the base (+x).
HOME_Q = np.array([np.pi, -np.pi / 2, np.pi / 2, -np.pi / 2, -np.pi / 2, 0.0])

BASE_RADIUS = 0.075  # m, base housing (datasheet foot: 149 mm)
BASE_HEIGHT = 0.09  # m, base housing height above the mounting plane

#: TCP offset along the tool axis [m]: the UMI gripper's mount screw to finger tip (facts §1; the
#: camera's 0.21965 m lens-to-TCP is 0.01465 m lens-to-screw plus this).
TCP_OFFSET = 0.205
#: Flange (DH frame 6) -> TCP, ``(4, 4)``: no rotation, TCP_OFFSET along the tool axis z.
T_FLANGE_TCP = geo.make_transform(np.eye(3), np.array([0.0, 0.0, TCP_OFFSET]))


def dh_segment(link: LinkSpec) -> np.ndarray:
    """``X_i = Tz(d) Tx(a) Rx(alpha)`` ``(4, 4)``: DH frame ``i`` in link ``i``'s body frame."""
    return geo.make_transform(geo.rotvec_to_matrix(np.array([link.alpha, 0.0, 0.0])), np.array([link.a, 0.0, link.d]))


def joint_origin(i: int) -> np.ndarray:
    """Placement ``(4, 4)`` of joint ``i`` (0-based) in the parent body (the base for ``i = 0``)."""
    return np.eye(4) if i == 0 else dh_segment(LINKS[i - 1])


#: The flange (DH frame 6) in the wrist_3 link's body frame.
T_WRIST3_FLANGE = dh_segment(LINKS[-1])
#: The TCP in the wrist_3 link's body frame.
T_WRIST3_TCP = T_WRIST3_FLANGE @ T_FLANGE_TCP


def link_com(link: LinkSpec) -> np.ndarray:
    """Centre of mass ``(3,)`` [m] of ``link`` in its body frame (moved from DH frame ``i``)."""
    return geo.transform_points(dh_segment(link), np.asarray(link.com, dtype=np.float64))


def link_segment(link: LinkSpec) -> np.ndarray:
    """The DH segment ``(3,)`` [m]: the next joint's origin (or the flange) in the body frame."""
    return dh_segment(link)[:3, 3]


def link_inertia(link: LinkSpec) -> np.ndarray:
    """Rotational inertia ``(3, 3)`` [kg m^2] about the CoM, in the body frame.

    Approximation (facts give none): a uniform solid cylinder of radius ``link.radius`` and
    length ``max(|segment|, 2 radius)`` whose axis is the DH segment.
    """
    seg = link_segment(link)
    length = max(float(np.linalg.norm(seg)), 2.0 * link.radius)
    u = seg / np.linalg.norm(seg)
    r = link.radius
    i_axis = 0.5 * link.mass * r**2
    i_perp = link.mass * (3.0 * r**2 + length**2) / 12.0
    return i_perp * (np.eye(3) - np.outer(u, u)) + i_axis * np.outer(u, u)


def tube_offset(link: LinkSpec) -> float:
    """Shift [m] of the link's collision capsule along its joint axis (body z).

    Links whose segment is a common normal (``a != 0``, the upper arm and forearm) are offset
    sideways along the joint axis on a real UR; their tube is put on the line through the
    centre of mass. Links whose segment lies on the joint axis need no shift.
    """
    return float(link_com(link)[2]) if link.a != 0.0 else 0.0


def link_tube(i: int) -> tuple[np.ndarray, np.ndarray]:
    """End points ``(3,), (3,)`` [m] of link ``i``'s collision capsule in its body frame.

    The DH segment shifted by :func:`tube_offset`; the shoulder's tube starts on top of the
    base housing so that no link geometry reaches below the mounting plane.
    """
    link = LINKS[i]
    offset = np.array([0.0, 0.0, tube_offset(link)])
    start = np.array([0.0, 0.0, BASE_HEIGHT]) if i == 0 else np.zeros(3)
    return start + offset, link_segment(link) + offset
