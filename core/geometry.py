"""Rigid-body geometry: the one place in the project where rotations and transforms are defined.

Conventions (tested in ``tests/core/test_geometry.py``):

* Quaternions are stored **wxyz** (scalar first), shape ``(..., 4)``, unit norm. External
  formats (scipy, NatNet: xyzw) are converted at the edge with :func:`quat_from_xyzw` and
  :func:`quat_to_xyzw`.
* Rotation matrices are ``(..., 3, 3)``; rigid transforms are homogeneous ``(..., 4, 4)``
  matrices ``T_a_b`` that map coordinates in frame ``b`` into frame ``a``:
  ``p_a = T_a_b @ p_b``. Chains read left to right: ``T_a_c = T_a_b @ T_b_c``.
* Rotation vectors (axis times angle, rad) are ``(..., 3)``.
* rot6d is the **first two rows** of the rotation matrix, ``R[..., :2, :].reshape(6)``
  (the pytorch3d / UMI convention). Decoding applies Gram-Schmidt to the two rows and takes the
  third row as their cross product.
* Relative pose: ``T_rel = inv(T_ref) @ T``, back with ``T = T_ref @ T_rel``.

Every function is vectorised over leading dimensions and uses float64 numpy arrays.
"""

from __future__ import annotations

import mujoco
import numpy as np

from core.errors import GeometryError

_EPS = 1e-12


def _as_array(x: np.ndarray, last: tuple[int, ...], name: str) -> np.ndarray:
    a = np.asarray(x, dtype=np.float64)
    if a.shape[a.ndim - len(last) :] != last:
        raise GeometryError(f"{name} must have trailing shape {last}, got {a.shape}")
    return a


# --- quaternions (wxyz) -------------------------------------------------------------------


def quat_normalize(q: np.ndarray) -> np.ndarray:
    """Unit quaternion with a non-negative scalar part (one representative of ``q`` / ``-q``)."""
    q = _as_array(q, (4,), "quaternion")
    if q.ndim == 1:  # one quaternion (the common case, 50 Hz control loops): the same sums on scalars
        w, x, y, z = q
        n = np.sqrt(w * w + x * x + y * y + z * z)
        if n < _EPS:
            raise GeometryError("cannot normalise a zero quaternion")
        q = q / n
        return -q if q[0] < 0.0 else q
    n = np.linalg.norm(q, axis=-1, keepdims=True)
    if np.any(n < _EPS):
        raise GeometryError("cannot normalise a zero quaternion")
    q = q / n
    return np.where(q[..., :1] < 0.0, -q, q)


def quat_from_xyzw(q_xyzw: np.ndarray) -> np.ndarray:
    """Reorder an xyzw quaternion (scipy, NatNet) into the project's wxyz."""
    q = _as_array(q_xyzw, (4,), "quaternion")
    return np.concatenate([q[..., 3:], q[..., :3]], axis=-1)


def quat_to_xyzw(q_wxyz: np.ndarray) -> np.ndarray:
    """Reorder a wxyz quaternion into xyzw (scipy, NatNet)."""
    q = _as_array(q_wxyz, (4,), "quaternion")
    return np.concatenate([q[..., 1:], q[..., :1]], axis=-1)


def quat_multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product ``a * b`` (rotation ``b`` first, then ``a``)."""
    a = _as_array(a, (4,), "quaternion")
    b = _as_array(b, (4,), "quaternion")
    aw, ax, ay, az = np.moveaxis(a, -1, 0)
    bw, bx, by, bz = np.moveaxis(b, -1, 0)
    return np.stack(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ],
        axis=-1,
    )


def quat_conjugate(q: np.ndarray) -> np.ndarray:
    """Conjugate; the inverse rotation of a unit quaternion."""
    q = _as_array(q, (4,), "quaternion")
    return q * np.array([1.0, -1.0, -1.0, -1.0])


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrix ``(..., 3, 3)`` of a unit quaternion ``(..., 4)`` (normalised first)."""
    q = np.asarray(q, dtype=np.float64)
    if q.shape == (4,):  # single quaternion: MuJoCo's C routine (same wxyz convention)
        out = np.empty(9)
        mujoco.mju_quat2Mat(out, quat_normalize(q))
        return out.reshape(3, 3)
    w, x, y, z = np.moveaxis(quat_normalize(q), -1, 0)
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
            np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
            np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
        ],
        axis=-2,
    )


def matrix_to_quat(R: np.ndarray) -> np.ndarray:
    """Unit quaternion (wxyz, w >= 0) of a rotation matrix, by Shepperd's method (vectorised)."""
    R = _as_array(R, (3, 3), "rotation matrix")
    if R.shape == (3, 3) and np.all(np.isfinite(R)):  # single matrix: MuJoCo's C routine
        out = np.empty(4)
        mujoco.mju_mat2Quat(out, np.ascontiguousarray(R).reshape(9))
        return out if out[0] >= 0.0 else -out
    r00, r11, r22 = R[..., 0, 0], R[..., 1, 1], R[..., 2, 2]
    tr = r00 + r11 + r22
    # four candidate solutions; the one with the largest pivot is numerically best
    pivots = np.stack([1.0 + tr, 1.0 + r00 - r11 - r22, 1.0 + r11 - r00 - r22, 1.0 + r22 - r00 - r11], -1)
    s = 2.0 * np.sqrt(np.maximum(pivots, _EPS))
    d21, d02, d10 = R[..., 2, 1] - R[..., 1, 2], R[..., 0, 2] - R[..., 2, 0], R[..., 1, 0] - R[..., 0, 1]
    s01, s02, s12 = R[..., 0, 1] + R[..., 1, 0], R[..., 0, 2] + R[..., 2, 0], R[..., 1, 2] + R[..., 2, 1]
    cands = np.stack(
        [
            np.stack([0.25 * s[..., 0], d21 / s[..., 0], d02 / s[..., 0], d10 / s[..., 0]], -1),
            np.stack([d21 / s[..., 1], 0.25 * s[..., 1], s01 / s[..., 1], s02 / s[..., 1]], -1),
            np.stack([d02 / s[..., 2], s01 / s[..., 2], 0.25 * s[..., 2], s12 / s[..., 2]], -1),
            np.stack([d10 / s[..., 3], s02 / s[..., 3], s12 / s[..., 3], 0.25 * s[..., 3]], -1),
        ],
        axis=-2,
    )
    choice = np.argmax(pivots, axis=-1)[..., None, None]
    q = np.take_along_axis(cands, np.broadcast_to(choice, (*choice.shape[:-2], 1, 4)), axis=-2)[..., 0, :]
    return quat_normalize(q)


def quat_slerp(q0: np.ndarray, q1: np.ndarray, alpha: np.ndarray | float) -> np.ndarray:
    """Spherical interpolation from ``q0`` (alpha 0) to ``q1`` (alpha 1) along the short arc.

    ``alpha`` broadcasts against the leading dimensions of the quaternions.
    """
    q0 = quat_normalize(q0)
    q1 = quat_normalize(q1)
    alpha = np.asarray(alpha, dtype=np.float64)[..., None]
    dot = np.sum(q0 * q1, axis=-1, keepdims=True)
    q1 = np.where(dot < 0.0, -q1, q1)
    dot = np.abs(dot)
    theta = np.arccos(np.clip(dot, -1.0, 1.0))
    sin_theta = np.sin(theta)
    small = sin_theta < 1e-9
    safe = np.where(small, 1.0, sin_theta)
    w0 = np.where(small, 1.0 - alpha, np.sin((1.0 - alpha) * theta) / safe)
    w1 = np.where(small, alpha, np.sin(alpha * theta) / safe)
    return quat_normalize(w0 * q0 + w1 * q1)


# --- rotation vectors ---------------------------------------------------------------------


def rotvec_to_quat(v: np.ndarray) -> np.ndarray:
    """Quaternion of a rotation vector (axis * angle, rad)."""
    v = _as_array(v, (3,), "rotation vector")
    if v.ndim == 1:  # one vector (the common case, 50 Hz control loops): the same arithmetic on scalars
        a, b, c = v
        angle = np.sqrt(a * a + b * b + c * c)
        half = 0.5 * angle
        k = 0.5 - angle**2 / 48.0 if angle < 1e-8 else np.sin(half) / angle
        return quat_normalize(np.array([np.cos(half), a * k, b * k, c * k]))
    angle = np.linalg.norm(v, axis=-1, keepdims=True)
    half = 0.5 * angle
    # sin(half)/angle with its Taylor series near zero
    k = np.where(angle < 1e-8, 0.5 - angle**2 / 48.0, np.sin(half) / np.where(angle < 1e-8, 1.0, angle))
    return quat_normalize(np.concatenate([np.cos(half), v * k], axis=-1))


def quat_to_rotvec(q: np.ndarray) -> np.ndarray:
    """Rotation vector (angle in [0, pi]) of a unit quaternion."""
    q = quat_normalize(q)
    w = np.clip(q[..., :1], -1.0, 1.0)
    s = np.linalg.norm(q[..., 1:], axis=-1, keepdims=True)
    angle = 2.0 * np.arctan2(s, w)
    k = np.where(s < 1e-8, 2.0 + angle**2 / 12.0, angle / np.where(s < 1e-8, 1.0, s))
    return q[..., 1:] * k


def rotvec_to_matrix(v: np.ndarray) -> np.ndarray:
    """Rotation matrix of a rotation vector."""
    return quat_to_matrix(rotvec_to_quat(v))


def matrix_to_rotvec(R: np.ndarray) -> np.ndarray:
    """Rotation vector of a rotation matrix."""
    return quat_to_rotvec(matrix_to_quat(R))


# --- rot6d (first two rows) ---------------------------------------------------------------


def matrix_to_rot6d(R: np.ndarray) -> np.ndarray:
    """rot6d ``(..., 6)``: the first two **rows** of ``R``, row-major."""
    R = _as_array(R, (3, 3), "rotation matrix")
    return R[..., :2, :].reshape(*R.shape[:-2], 6)


def rot6d_to_matrix(d6: np.ndarray) -> np.ndarray:
    """Rotation matrix from rot6d by Gram-Schmidt on the two rows; third row = cross product."""
    d6 = _as_array(d6, (6,), "rot6d")
    a1, a2 = d6[..., :3], d6[..., 3:]
    n1 = np.linalg.norm(a1, axis=-1, keepdims=True)
    if np.any(n1 < _EPS):
        raise GeometryError("rot6d first row is zero; cannot decode")
    b1 = a1 / n1
    b2 = a2 - np.sum(b1 * a2, axis=-1, keepdims=True) * b1
    n2 = np.linalg.norm(b2, axis=-1, keepdims=True)
    if np.any(n2 < _EPS):
        raise GeometryError("rot6d rows are parallel; cannot decode")
    b2 = b2 / n2
    b3 = np.cross(b1, b2)
    return np.stack([b1, b2, b3], axis=-2)


# --- rigid transforms ---------------------------------------------------------------------


def make_transform(R: np.ndarray | None = None, p: np.ndarray | None = None) -> np.ndarray:
    """Homogeneous ``(..., 4, 4)`` transform from a rotation ``(..., 3, 3)`` and a translation."""
    R = np.eye(3) if R is None else _as_array(R, (3, 3), "rotation matrix")
    p = np.zeros(3) if p is None else _as_array(p, (3,), "translation")
    # one transform (the common case, 50 Hz control loops) skips the batch broadcasting
    batch = () if R.ndim == 2 and p.ndim == 1 else np.broadcast_shapes(R.shape[:-2], p.shape[:-1])
    T = np.zeros((*batch, 4, 4))
    T[..., :3, :3] = R
    T[..., :3, 3] = p
    T[..., 3, 3] = 1.0
    return T


def pose_to_transform(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Transform from a position ``(..., 3)`` [m] and a wxyz quaternion ``(..., 4)``."""
    return make_transform(quat_to_matrix(q), p)


def transform_to_pose(T: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(position (..., 3), wxyz quaternion (..., 4))`` of a transform."""
    T = _as_array(T, (4, 4), "transform")
    return T[..., :3, 3].copy(), matrix_to_quat(T[..., :3, :3])


def invert_transform(T: np.ndarray) -> np.ndarray:
    """Inverse of a rigid transform, using ``R^T`` (no general matrix inverse)."""
    T = _as_array(T, (4, 4), "transform")
    out = np.empty(T.shape)
    Rt = np.swapaxes(T[..., :3, :3], -1, -2)
    out[..., :3, :3] = Rt
    out[..., :3, 3] = -(Rt @ T[..., :3, 3, None])[..., 0]
    out[..., 3, :3] = 0.0
    out[..., 3, 3] = 1.0
    return out


def relative_transform(T_ref: np.ndarray, T: np.ndarray) -> np.ndarray:
    """``inv(T_ref) @ T``: the pose ``T`` expressed in the frame ``T_ref``."""
    return invert_transform(T_ref) @ _as_array(T, (4, 4), "transform")


def clamp_pose_towards(T_from: np.ndarray, T_to: np.ndarray, max_distance: float, max_angle: float) -> np.ndarray:
    """``T_to`` ``(4, 4)``, moved back towards ``T_from`` so it lies at most ``max_distance``
    [m] and ``max_angle`` [rad] away from it.

    The position is pulled back along the straight line between the two, the rotation along
    the geodesic (``R_from exp(s log(R_from^T R_to))``); each is left alone when within its limit.
    """
    T_from = _as_array(T_from, (4, 4), "transform")
    out = np.array(_as_array(T_to, (4, 4), "transform"), dtype=np.float64)
    if not (max_distance >= 0.0 and max_angle >= 0.0):
        raise GeometryError(f"pose limits must be >= 0, got {max_distance} m and {max_angle} rad")
    step = out[:3, 3] - T_from[:3, 3]
    distance = float(np.linalg.norm(step))
    if distance > max_distance:
        out[:3, 3] = T_from[:3, 3] + step * (max_distance / distance)
    turn = matrix_to_rotvec(T_from[:3, :3].T @ out[:3, :3])
    angle = float(np.linalg.norm(turn))
    if angle > max_angle:
        out[:3, :3] = T_from[:3, :3] @ rotvec_to_matrix(turn * (max_angle / angle))
    return out


def transform_points(T: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Apply ``T (..., 4, 4)`` to points ``(..., 3)``."""
    T = _as_array(T, (4, 4), "transform")
    points = _as_array(points, (3,), "points")
    return np.einsum("...ij,...j->...i", T[..., :3, :3], points) + T[..., :3, 3]


def is_rigid(T: np.ndarray, tol: float = 1e-5) -> bool:
    """True when ``T`` is finite, its rotation block orthonormal with det +1, last row 0 0 0 1."""
    T = np.asarray(T, dtype=np.float64)
    if T.shape[-2:] != (4, 4) or not np.all(np.isfinite(T)):
        return False
    R = T[..., :3, :3]
    ortho = np.abs(np.swapaxes(R, -1, -2) @ R - np.eye(3)).max() < tol
    det = np.abs(np.linalg.det(R) - 1.0).max() < tol
    last = np.abs(T[..., 3, :] - np.array([0.0, 0.0, 0.0, 1.0])).max() < tol
    return bool(ortho and det and last)


# --- distances ----------------------------------------------------------------------------


def tilt_angle(R: np.ndarray) -> float:
    """Angle [rad] between the z axis of rotation ``R`` ``(3, 3)`` (a frame in its parent) and
    the parent's z axis: 0 upright, pi upside down."""
    return float(np.arccos(np.clip(R[2, 2], -1.0, 1.0)))


def geodesic_angle(R_a: np.ndarray, R_b: np.ndarray) -> np.ndarray:
    """Angle [rad] in ``[0, pi]`` of ``M = R_a R_b^T``: ``arccos((tr(M) - 1) / 2)`` (facts §5).

    Evaluated as ``atan2(|vee(M - M^T)| / 2, (tr(M) - 1) / 2)``, the same angle for rotation
    matrices (``sin`` and ``cos`` of it), but accurate near 0 and pi where ``arccos`` turns
    round-off into about 2e-8 rad (two equal matrices would differ by that much).
    """
    R_a = _as_array(R_a, (3, 3), "rotation matrix")
    R_b = _as_array(R_b, (3, 3), "rotation matrix")
    M = R_a @ np.swapaxes(R_b, -1, -2)
    cos = (M[..., 0, 0] + M[..., 1, 1] + M[..., 2, 2] - 1.0) / 2.0
    if M.ndim == 2:  # one pair (the common case, 50 Hz control loops): scalar arithmetic, same sums
        v0, v1, v2 = M[2, 1] - M[1, 2], M[0, 2] - M[2, 0], M[1, 0] - M[0, 1]
        return np.arctan2(np.sqrt(v0 * v0 + v1 * v1 + v2 * v2) / 2.0, cos)
    vee = np.stack([M[..., 2, 1] - M[..., 1, 2], M[..., 0, 2] - M[..., 2, 0], M[..., 1, 0] - M[..., 0, 1]], -1)
    sin = np.linalg.norm(vee, axis=-1) / 2.0
    return np.arctan2(sin, cos)


def quat_angle(q_a: np.ndarray, q_b: np.ndarray) -> np.ndarray:
    """Angle [rad] in ``[0, pi]`` between two quaternions' rotations (``q`` and ``-q`` are equal).

    Computed as ``2 atan2(|v|, |w|)`` of the relative quaternion ``conj(q_a) * q_b = (w, v)``,
    which stays accurate near 0 and near pi (``2 arccos(|q_a . q_b|)`` loses every angle below
    about 1e-8 rad to rounding).
    """
    r = quat_multiply(quat_conjugate(quat_normalize(q_a)), quat_normalize(q_b))
    return 2.0 * np.arctan2(np.linalg.norm(r[..., 1:], axis=-1), np.abs(r[..., 0]))


def unit_vector(v: np.ndarray, min_norm: float = 1e-6) -> np.ndarray:
    """``v`` ``(..., n)`` scaled to length 1 along its last axis; a vector shorter than
    ``min_norm`` is divided by ``min_norm`` instead (it stays short, and finite)."""
    v = np.asarray(v, dtype=np.float64)
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), min_norm)


def cross_2d(a: np.ndarray, b: np.ndarray) -> float:
    """z of the cross product of two xy vectors ``(2,)``: ``|a| |b| sin`` of the
    counter-clockwise angle from ``a`` to ``b``."""
    return float(a[0] * b[1] - a[1] * b[0])


def wrap_angle(angle: float) -> float:
    """``angle`` [rad] wrapped into ``[-pi, pi)``."""
    return float((angle + np.pi) % (2.0 * np.pi) - np.pi)


def yaw_rotation(yaw: float) -> np.ndarray:
    """Rotation matrix about +z by ``yaw`` rad."""
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
