"""Where the base stands when all four feet touch a flat floor, from the kinematics.

For joint angles ``q`` the four foot-sphere centres ``p_i`` in the base frame are fitted with a
plane ``z = a x + b y + c`` (least squares; exact for the symmetric default pose). The floor is
that plane moved by the foot radius away from the base; the base is then rotated so that the
plane normal is the floor's +z (no yaw) and lifted to touch. The base origin sits above the
floor frame's origin.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin

from core import geometry as geo
from embodiments.go2_arx5 import description as desc
from embodiments.go2_arx5 import pinocchio_model as pm


def foot_positions_in_base(model: pin.Model, q_joints: np.ndarray) -> np.ndarray:
    """Foot sphere centres ``(4, 3)`` [m] in the base frame, legs FL, FR, RL, RR."""
    data = model.createData()
    pin.framesForwardKinematics(model, data, pm.configuration(np.eye(4), q_joints))
    return np.array([data.oMf[model.getFrameId(f)].translation for f in desc.foot_frames()])


def standing_base_transform(model: pin.Model, q_joints: np.ndarray) -> np.ndarray:
    """``T_floor_base`` ``(4, 4)``: the base pose with every foot sphere on the floor ``z = 0``."""
    feet = foot_positions_in_base(model, q_joints)
    A = np.column_stack([feet[:, 0], feet[:, 1], np.ones(4)])
    a, b, c = np.linalg.lstsq(A, feet[:, 2], rcond=None)[0]
    n = np.array([-a, -b, 1.0]) / np.linalg.norm([-a, -b, 1.0])  # centres-plane normal, base frame
    dist = -c * n[2]  # distance from the base origin down to the centres plane along n
    return geo.make_transform(rotation_to_vertical(n), np.array([0.0, 0.0, dist + desc.FOOT_RADIUS]))


def tilt_to_vertical(up: np.ndarray) -> np.ndarray:
    """Rotation vector ``(3,)`` [rad] of the smallest rotation taking the direction ``up`` (any
    length) to ``(0, 0, 1)``: about the horizontal axis ``up x z``. Zero for ``up`` along +z or
    -z (see :func:`rotation_to_vertical` for the latter). Scalar arithmetic: the 50 Hz leg
    odometry calls it."""
    s = math.hypot(up[0], up[1])
    if s < 1e-12:
        return np.zeros(3)
    return np.array([up[1], -up[0], 0.0]) * (math.atan2(s, up[2]) / s)


def rotation_to_vertical(up: np.ndarray) -> np.ndarray:
    """The smallest rotation ``R`` (no yaw about the result) with ``R @ up = (0, 0, 1)``."""
    up = np.asarray(up, float) / np.linalg.norm(up)
    if math.hypot(up[0], up[1]) < 1e-12:
        return np.eye(3) if up[2] > 0.0 else geo.rotvec_to_matrix([np.pi, 0.0, 0.0])
    return geo.rotvec_to_matrix(tilt_to_vertical(up))


def floor_frame(T_ref_base: np.ndarray, base_height: float) -> np.ndarray:
    """``T_ref_floor`` ``(4, 4)``: the floor frame under a standing base at ``T_ref_base``:
    origin ``base_height`` [m] below the base origin, z up, x along the base's heading (its yaw;
    the small pitch of the default stance is dropped)."""
    T_ref_base = np.asarray(T_ref_base, dtype=np.float64)
    yaw = float(np.arctan2(T_ref_base[1, 0], T_ref_base[0, 0]))
    return geo.make_transform(geo.yaw_rotation(yaw), T_ref_base[:3, 3] - np.array([0.0, 0.0, base_height]))
