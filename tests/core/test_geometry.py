"""core.geometry: conventions (wxyz, rot6d rows, T_rel = inv(T_ref) @ T) and the math behind them.

Every property is checked on random inputs, against hand-computed values, and against two
independent implementations: scipy's ``Rotation`` (xyzw quaternions) and pinocchio.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation, Slerp

from core import geometry as geo
from core.errors import GeometryError

PROP = settings(max_examples=60, deadline=None)
FEW = settings(max_examples=25, deadline=None)

TOL = 1e-9  # float64 round-off allowance for O(1) quantities

# --- strategies ---------------------------------------------------------------------------

unit_float = st.floats(-1.0, 1.0, allow_nan=False, allow_infinity=False)


quats = (
    st.tuples(unit_float, unit_float, unit_float, unit_float)
    .map(np.array)
    .filter(lambda q: np.linalg.norm(q) > 1e-2)
    .map(lambda q: q / np.linalg.norm(q))
)  # both signs of w: q and -q both occur
unit_vectors = (
    st.tuples(unit_float, unit_float, unit_float)
    .map(np.array)
    .filter(lambda v: np.linalg.norm(v) > 1e-2)
    .map(lambda v: v / np.linalg.norm(v))
)
angles = st.one_of(
    st.floats(0.0, math.pi),
    st.floats(0.0, 1e-6),  # near 0
    st.floats(math.pi - 1e-6, math.pi),  # near pi
)
rotvecs = st.builds(lambda axis, angle: axis * angle, unit_vectors, angles)
translations = st.tuples(*[st.floats(-5.0, 5.0)] * 3).map(np.array)
# rotations built by scipy (independent of the code under test); scipy quats are xyzw
rotations = quats.map(lambda q: Rotation.from_quat(q[[1, 2, 3, 0]]).as_matrix())
transforms = st.builds(lambda R, p: geo.make_transform(R, p), rotations, translations)
seeds = st.integers(0, 2**32 - 1)


def same_quat(a: np.ndarray, b: np.ndarray, tol: float = TOL) -> bool:
    """Equal as rotations: q and -q are the same rotation."""
    return min(np.abs(a - b).max(), np.abs(a + b).max()) < tol


def random_quats(rng: np.random.Generator, n: int) -> np.ndarray:
    q = rng.normal(size=(n, 4))
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def rz(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


# --- hand-computed conventions ------------------------------------------------------------


def test_wxyz_quaternion_of_90_degrees_about_z():
    q = np.array([math.cos(math.pi / 4), 0.0, 0.0, math.sin(math.pi / 4)])  # w first
    R = geo.quat_to_matrix(q)
    np.testing.assert_allclose(R, [[0, -1, 0], [1, 0, 0], [0, 0, 1]], atol=1e-15)
    np.testing.assert_allclose(R @ [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], atol=1e-15)
    np.testing.assert_allclose(geo.quat_to_rotvec(q), [0.0, 0.0, math.pi / 2], atol=1e-15)


def test_xyzw_conversion_is_a_reorder():
    q_wxyz = np.array([0.1, 0.2, 0.3, 0.4])
    np.testing.assert_array_equal(geo.quat_to_xyzw(q_wxyz), [0.2, 0.3, 0.4, 0.1])
    np.testing.assert_array_equal(geo.quat_from_xyzw([0.2, 0.3, 0.4, 0.1]), q_wxyz)
    batch = np.arange(24.0).reshape(2, 3, 4)
    np.testing.assert_array_equal(geo.quat_from_xyzw(geo.quat_to_xyzw(batch)), batch)


def test_hamilton_product_composes_like_matrices():
    """quat_multiply(a, b) is ``b`` first, then ``a``: R(a * b) = R(a) @ R(b)."""
    a = geo.rotvec_to_quat([0.0, 0.0, math.pi / 2])
    b = geo.rotvec_to_quat([math.pi / 2, 0.0, 0.0])
    ab = geo.quat_multiply(a, b)
    np.testing.assert_allclose(geo.quat_to_matrix(ab), rz(math.pi / 2) @ geo.quat_to_matrix(b), atol=1e-15)
    # x about first maps z to -y, then z by 90 deg maps -y to +x
    np.testing.assert_allclose(geo.quat_to_matrix(ab) @ [0.0, 0.0, 1.0], [1.0, 0.0, 0.0], atol=1e-15)


def test_quat_normalize_picks_non_negative_w():
    q = geo.quat_normalize([-2.0, 0.0, 0.0, 0.0])
    np.testing.assert_array_equal(q, [1.0, 0.0, 0.0, 0.0])
    q = geo.quat_normalize([[-1.0, 1.0, 1.0, 1.0], [1.0, 1.0, 1.0, 1.0]])
    np.testing.assert_allclose(q, [[0.5, -0.5, -0.5, -0.5], [0.5, 0.5, 0.5, 0.5]])


def test_rot6d_is_the_first_two_rows_not_columns():
    R = rz(math.pi / 2)  # rows (0,-1,0), (1,0,0); columns would be (0,1,0), (-1,0,0)
    np.testing.assert_allclose(geo.matrix_to_rot6d(R), [0, -1, 0, 1, 0, 0], atol=1e-15)
    R = geo.rotvec_to_matrix([0.3, -0.7, 1.1])
    np.testing.assert_array_equal(geo.matrix_to_rot6d(R), np.concatenate([R[0], R[1]]))
    assert not np.allclose(geo.matrix_to_rot6d(R), np.concatenate([R[:, 0], R[:, 1]]))


def test_relative_pose_convention_is_inv_ref_times_T():
    """T_rel = inv(T_ref) @ T, by hand: ref at x = 1 yawed 90 deg, T at (1, 2, 0) unrotated."""
    T_ref = geo.make_transform(rz(math.pi / 2), [1.0, 0.0, 0.0])
    T = geo.make_transform(np.eye(3), [1.0, 2.0, 0.0])
    T_rel = geo.relative_transform(T_ref, T)
    # 2 m along the world y axis is 2 m along the ref's x axis; the rotation is -90 deg about z
    np.testing.assert_allclose(T_rel[:3, 3], [2.0, 0.0, 0.0], atol=1e-15)
    np.testing.assert_allclose(T_rel[:3, :3], rz(-math.pi / 2), atol=1e-15)
    np.testing.assert_allclose(T_ref @ T_rel, T, atol=1e-15)


def test_yaw_rotation_matches_rotvec_about_z():
    for yaw in (-3.0, -0.5, 0.0, 0.7, 3.1):
        np.testing.assert_allclose(geo.yaw_rotation(yaw), geo.rotvec_to_matrix([0.0, 0.0, yaw]), atol=1e-15)


# --- quaternion <-> matrix ----------------------------------------------------------------


@PROP
@given(quats)
def test_quat_matrix_round_trip_up_to_sign(q):
    R = geo.quat_to_matrix(q)
    back = geo.matrix_to_quat(R)
    assert same_quat(back, q)
    assert back[0] >= 0.0
    np.testing.assert_allclose(geo.quat_to_matrix(-q), R, atol=1e-15)


@PROP
@given(rotations)
def test_matrix_quat_round_trip(R):
    np.testing.assert_allclose(geo.quat_to_matrix(geo.matrix_to_quat(R)), R, atol=TOL)


@PROP
@given(quats)
def test_quat_to_matrix_is_orthonormal_with_det_one(q):
    R = geo.quat_to_matrix(q)
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-14)
    assert abs(np.linalg.det(R) - 1.0) < 1e-14


@PROP
@given(quats, quats)
def test_multiply_and_conjugate(a, b):
    np.testing.assert_allclose(
        geo.quat_to_matrix(geo.quat_multiply(a, b)), geo.quat_to_matrix(a) @ geo.quat_to_matrix(b), atol=TOL
    )
    identity = geo.quat_multiply(a, geo.quat_conjugate(a))
    np.testing.assert_allclose(identity, [1.0, 0.0, 0.0, 0.0], atol=TOL)


# --- rotation vectors ---------------------------------------------------------------------


@PROP
@given(rotvecs)
def test_rotvec_quat_round_trip(v):
    back = geo.quat_to_rotvec(geo.rotvec_to_quat(v))
    angle = np.linalg.norm(v)
    assert 0.0 <= np.linalg.norm(back) <= math.pi + 1e-12
    # relative accuracy also for tiny angles (no absolute-only tolerance hiding 1e-7 rad)
    if angle > math.pi - 1e-12 and np.dot(back, v) < 0.0:  # a half turn: v and -v are the same
        back = -back
    np.testing.assert_allclose(back, v, rtol=1e-9, atol=1e-15)
    assert abs(np.linalg.norm(back) - angle) <= 1e-9 * max(angle, 1e-6)


@PROP
@given(rotvecs)
def test_rotvec_matrix_round_trip(v):
    R = geo.rotvec_to_matrix(v)
    back = geo.matrix_to_rotvec(R)
    angle = np.linalg.norm(v)
    np.testing.assert_allclose(geo.rotvec_to_matrix(back), R, atol=TOL)
    assert abs(np.linalg.norm(back) - angle) < 1e-9
    if angle < math.pi - 1e-6:
        np.testing.assert_allclose(back, v, atol=1e-9)
    else:  # at pi, v and -v are the same rotation
        assert min(np.abs(back - v).max(), np.abs(back + v).max()) < 1e-6


def test_rotvec_near_zero_keeps_relative_precision():
    for angle in (0.0, 1e-12, 1e-9, 1e-7, 1e-5):
        v = np.array([0.6, 0.0, 0.8]) * angle
        q = geo.rotvec_to_quat(v)
        np.testing.assert_allclose(q[1:], 0.5 * v, rtol=1e-9, atol=1e-300)
        np.testing.assert_allclose(geo.quat_to_rotvec(q), v, rtol=1e-9, atol=1e-300)


def test_rotvec_beyond_pi_wraps_to_the_short_way():
    v = np.array([0.0, 0.0, 1.5 * math.pi])
    np.testing.assert_allclose(geo.quat_to_rotvec(geo.rotvec_to_quat(v)), [0.0, 0.0, -0.5 * math.pi], atol=1e-12)


# --- rot6d --------------------------------------------------------------------------------


@PROP
@given(rotations)
def test_rot6d_round_trip_and_layout(R):
    d6 = geo.matrix_to_rot6d(R)
    np.testing.assert_array_equal(d6, R[:2, :].reshape(6))
    back = geo.rot6d_to_matrix(d6)
    np.testing.assert_allclose(back, R, atol=1e-12)
    np.testing.assert_allclose(back[2], np.cross(back[0], back[1]), atol=1e-15)


@PROP
@given(
    rotations,
    st.tuples(*[st.floats(-0.05, 0.05)] * 6).map(np.array),
    st.floats(0.2, 5.0),
)
def test_rot6d_gram_schmidt_of_perturbed_input(R, noise, scale):
    d6 = scale * (geo.matrix_to_rot6d(R) + noise)
    out = geo.rot6d_to_matrix(d6)
    np.testing.assert_allclose(out.T @ out, np.eye(3), atol=1e-12)
    assert abs(np.linalg.det(out) - 1.0) < 1e-12
    # Gram-Schmidt: first row is the normalised first input row, second lies in the plane of
    # the two input rows on the side of the second row
    a1, a2 = d6[:3], d6[3:]
    np.testing.assert_allclose(out[0], a1 / np.linalg.norm(a1), atol=1e-14)
    assert abs(np.dot(np.cross(a1, a2), out[1])) < 1e-12 * np.linalg.norm(a1) * np.linalg.norm(a2)
    assert np.dot(out[1], a2) > 0.0
    # close to the original: each row moved by at most |noise_row| (relative), so the angle is small
    row_noise = max(np.linalg.norm(noise[:3]), np.linalg.norm(noise[3:]))
    assert geo.geodesic_angle(out, R) <= 3.0 * row_noise + 1e-12


def test_rot6d_decode_rejects_degenerate_rows():
    with pytest.raises(GeometryError, match="zero"):
        geo.rot6d_to_matrix([0, 0, 0, 0, 1, 0])
    with pytest.raises(GeometryError, match="parallel"):
        geo.rot6d_to_matrix([1, 0, 0, 2, 0, 0])


# --- rigid transforms ---------------------------------------------------------------------


@PROP
@given(transforms, transforms, transforms, translations)
def test_transform_group_axioms(A, B, C, p):
    # associativity, checked also through point application
    np.testing.assert_allclose((A @ B) @ C, A @ (B @ C), atol=1e-9)
    np.testing.assert_allclose(geo.transform_points(A @ B, p), geo.transform_points(A, geo.transform_points(B, p)), atol=1e-9)
    # identity
    I = geo.make_transform()
    np.testing.assert_array_equal(I, np.eye(4))
    np.testing.assert_allclose(I @ A, A, atol=0)
    np.testing.assert_allclose(geo.transform_points(I, p), p, atol=0)
    # inverse
    A_inv = geo.invert_transform(A)
    np.testing.assert_allclose(A_inv @ A, np.eye(4), atol=1e-12)
    np.testing.assert_allclose(A @ A_inv, np.eye(4), atol=1e-12)
    np.testing.assert_allclose(A_inv, np.linalg.inv(A), atol=1e-12)
    np.testing.assert_allclose(geo.invert_transform(A @ B), geo.invert_transform(B) @ A_inv, atol=1e-9)
    assert geo.is_rigid(A @ B @ C) and geo.is_rigid(A_inv)


@PROP
@given(transforms, transforms)
def test_relative_transform_then_compose_gives_back_T(T_ref, T):
    T_rel = geo.relative_transform(T_ref, T)
    np.testing.assert_allclose(T_ref @ T_rel, T, atol=1e-9)
    np.testing.assert_allclose(T_rel, np.linalg.inv(T_ref) @ T, atol=1e-9)
    np.testing.assert_allclose(geo.relative_transform(T, T), np.eye(4), atol=1e-12)


@PROP
@given(translations, quats)
def test_pose_transform_round_trip(p, q):
    T = geo.pose_to_transform(p, q)
    p2, q2 = geo.transform_to_pose(T)
    np.testing.assert_array_equal(p2, p)
    assert same_quat(q2, q)
    np.testing.assert_array_equal(T[3], [0, 0, 0, 1])


def test_is_rigid_detects_broken_transforms():
    T = geo.make_transform(geo.rotvec_to_matrix([0.1, 0.2, 0.3]), [1.0, 2.0, 3.0])
    assert geo.is_rigid(T)
    scaled = T.copy()
    scaled[:3, :3] *= 1.01
    reflected = T.copy()
    reflected[:3, 0] *= -1.0
    bad_row = T.copy()
    bad_row[3, 0] = 0.5
    nan = T.copy()
    nan[0, 3] = np.nan
    for broken in (scaled, reflected, bad_row, nan, np.eye(3)):
        assert not geo.is_rigid(broken)


# --- slerp --------------------------------------------------------------------------------


@PROP
@given(quats, quats)
def test_slerp_endpoints_midpoint_and_constant_speed(q0, q1):
    assert same_quat(geo.quat_slerp(q0, q1, 0.0), q0, 1e-9)
    assert same_quat(geo.quat_slerp(q0, q1, 1.0), q1, 1e-7)
    total = geo.quat_angle(q0, q1)
    assert total <= math.pi + 1e-12
    mid = geo.quat_slerp(q0, q1, 0.5)
    assert abs(geo.quat_angle(q0, mid) - 0.5 * total) < 1e-7
    assert abs(geo.quat_angle(mid, q1) - 0.5 * total) < 1e-7
    alphas = np.linspace(0.0, 1.0, 11)
    path = geo.quat_slerp(q0, q1, alphas)  # one alpha per output
    assert path.shape == (11, 4)
    np.testing.assert_allclose(np.linalg.norm(path, axis=-1), 1.0, atol=1e-14)
    np.testing.assert_allclose(geo.quat_angle(q0, path), alphas * total, atol=1e-7)
    # equal steps between neighbours: constant angular speed
    np.testing.assert_allclose(geo.quat_angle(path[:-1], path[1:]), total / 10.0, atol=1e-7)


@PROP
@given(quats, quats, st.floats(0.0, 1.0))
def test_slerp_takes_the_short_arc(q0, q1, alpha):
    """q1 and -q1 are the same rotation, so the path must not depend on the sign."""
    a = geo.quat_slerp(q0, q1, alpha)
    b = geo.quat_slerp(q0, -q1, alpha)
    assert same_quat(a, b, 1e-9)
    assert geo.quat_angle(q0, a) <= geo.quat_angle(q0, q1) + 1e-9


def test_slerp_by_hand_about_z():
    q0 = np.array([1.0, 0.0, 0.0, 0.0])
    q1 = geo.rotvec_to_quat([0.0, 0.0, 3.0])
    np.testing.assert_allclose(geo.quat_to_rotvec(geo.quat_slerp(q0, q1, 0.25)), [0.0, 0.0, 0.75], atol=1e-12)
    # 3 rad one way is 2 pi - 3 rad the other: slerp from q1 to a -3 rad rotation goes through pi
    q2 = geo.rotvec_to_quat([0.0, 0.0, -3.0])
    mid = geo.quat_to_rotvec(geo.quat_slerp(q1, q2, 0.5))
    assert abs(abs(mid[2]) - math.pi) < 1e-12


# --- distances ----------------------------------------------------------------------------


@PROP
@given(quats, quats)
def test_geodesic_angle_agrees_with_quat_angle(qa, qb):
    Ra, Rb = geo.quat_to_matrix(qa), geo.quat_to_matrix(qb)
    ang = geo.quat_angle(qa, qb)
    assert 0.0 <= ang <= math.pi + 1e-12
    assert abs(geo.geodesic_angle(Ra, Rb) - ang) < 1e-9
    assert abs(geo.quat_angle(qa, -qb) - ang) < 1e-12
    assert abs(geo.quat_angle(qb, qa) - ang) < 1e-12
    # the angle is the rotation angle of R_a R_b^T
    assert abs(np.linalg.norm(geo.matrix_to_rotvec(Ra @ Rb.T)) - ang) < 1e-7


def test_angles_are_accurate_for_tiny_and_half_turn_angles():
    """Both distances keep relative precision where a bare arccos would return 0 or 2e-8 rad."""
    q = geo.rotvec_to_quat([0.3, -0.2, 0.9])
    R = geo.quat_to_matrix(q)
    for angle in (1e-10, 1e-8, 1e-5, math.pi - 1e-9):
        dq = geo.rotvec_to_quat(np.array([0.0, 0.6, 0.8]) * angle)
        assert abs(geo.quat_angle(q, geo.quat_multiply(q, dq)) - angle) < 1e-9 * angle + 1e-15
        dR = geo.quat_to_matrix(dq)
        assert abs(geo.geodesic_angle(R @ dR, R) - angle) < 1e-6 * angle + 1e-15
    assert geo.quat_angle(q, q) == 0.0
    assert geo.geodesic_angle(R, R) < 1e-15


def test_geodesic_angle_by_hand():
    assert abs(geo.geodesic_angle(rz(0.3), np.eye(3)) - 0.3) < 1e-12
    assert abs(geo.geodesic_angle(rz(math.pi), np.eye(3)) - math.pi) < 1e-7
    Rx = geo.rotvec_to_matrix([0.4, 0.0, 0.0])
    assert abs(geo.geodesic_angle(rz(0.3) @ Rx, Rx) - 0.3) < 1e-12  # R_a R_b^T = Rz(0.3)


# --- scipy (xyzw) as an independent implementation ----------------------------------------


@PROP
@given(quats, quats, rotvecs, st.floats(0.0, 1.0))
def test_agrees_with_scipy(qa, qb, v, alpha):
    ra = Rotation.from_quat(geo.quat_to_xyzw(qa))
    rb = Rotation.from_quat(geo.quat_to_xyzw(qb))
    np.testing.assert_allclose(geo.quat_to_matrix(qa), ra.as_matrix(), atol=1e-12)
    assert same_quat(geo.matrix_to_quat(ra.as_matrix()), geo.quat_from_xyzw(ra.as_quat()))
    assert same_quat(geo.quat_multiply(qa, qb), geo.quat_from_xyzw((ra * rb).as_quat()))
    assert abs(geo.quat_angle(qa, qb) - (ra.inv() * rb).magnitude()) < 1e-7
    np.testing.assert_allclose(geo.rotvec_to_matrix(v), Rotation.from_rotvec(v).as_matrix(), atol=1e-12)
    R = Rotation.from_rotvec(v).as_matrix()
    np.testing.assert_allclose(
        geo.rotvec_to_matrix(geo.matrix_to_rotvec(R)),
        Rotation.from_rotvec(Rotation.from_matrix(R).as_rotvec()).as_matrix(),
        atol=1e-9,
    )
    if np.linalg.norm(v) < math.pi - 1e-6:
        np.testing.assert_allclose(geo.matrix_to_rotvec(R), Rotation.from_matrix(R).as_rotvec(), atol=1e-9)
    slerp = Slerp([0.0, 1.0], Rotation.concatenate([ra, rb]))([alpha])[0]
    assert same_quat(geo.quat_slerp(qa, qb, alpha), geo.quat_from_xyzw(slerp.as_quat()), 1e-7)


# --- pinocchio as an independent implementation -------------------------------------------


@PROP
@given(quats, quats, rotvecs, transforms, transforms, st.floats(0.0, 1.0))
def test_agrees_with_pinocchio(qa, qb, v, A, B, alpha):
    pa = pin.Quaternion(*qa)  # pinocchio's constructor takes w, x, y, z
    pb = pin.Quaternion(*qb)
    np.testing.assert_allclose(geo.quat_to_matrix(qa), pa.toRotationMatrix(), atol=1e-12)
    pq = pin.Quaternion(geo.quat_to_matrix(qa))
    assert same_quat(geo.matrix_to_quat(geo.quat_to_matrix(qa)), geo.quat_from_xyzw(pq.coeffs()))
    assert same_quat(geo.quat_multiply(qa, qb), geo.quat_from_xyzw((pa * pb).coeffs()))
    assert abs(geo.quat_angle(qa, qb) - pa.angularDistance(pb)) < 1e-7
    assert same_quat(geo.quat_slerp(qa, qb, alpha), geo.quat_from_xyzw(pa.slerp(alpha, pb).coeffs()), 1e-7)
    np.testing.assert_allclose(geo.rotvec_to_matrix(v), pin.exp3(v), atol=1e-12)
    if np.linalg.norm(v) < math.pi - 1e-6:
        np.testing.assert_allclose(geo.matrix_to_rotvec(pin.exp3(v)), pin.log3(pin.exp3(v)), atol=1e-8)
    sa, sb = pin.SE3(A[:3, :3], A[:3, 3]), pin.SE3(B[:3, :3], B[:3, 3])
    np.testing.assert_allclose(A @ B, (sa * sb).homogeneous, atol=1e-9)
    np.testing.assert_allclose(geo.invert_transform(A), sa.inverse().homogeneous, atol=1e-12)
    np.testing.assert_allclose(geo.relative_transform(A, B), sa.actInv(sb).homogeneous, atol=1e-9)
    p = B[:3, 3]
    np.testing.assert_allclose(geo.transform_points(A, p), sa.act(p), atol=1e-9)


# --- batched == per element ---------------------------------------------------------------


@FEW
@given(seeds)
def test_batched_equals_per_element(seed):
    rng = np.random.default_rng(seed)
    n = 7
    qa, qb = random_quats(rng, n), random_quats(rng, n)
    qa[0] = geo.rotvec_to_quat([math.pi, 0.0, 0.0])  # half turns pick other Shepperd pivots
    qa[1] = geo.rotvec_to_quat([0.0, 0.0, math.pi - 1e-7])
    qb[2] = qa[2]  # identical pair: slerp's small-angle branch
    alpha = rng.uniform(0.0, 1.0, n)
    v = rng.normal(size=(n, 3))
    v[3] = 0.0
    p = rng.normal(size=(n, 3))
    Ra, Rb = geo.quat_to_matrix(qa), geo.quat_to_matrix(qb)
    Ta, Tb = geo.make_transform(Ra, p), geo.make_transform(Rb, p[::-1])
    d6 = geo.matrix_to_rot6d(Ra) + 0.01 * rng.normal(size=(n, 6))

    batched = {
        "quat_to_matrix": (geo.quat_to_matrix(qa), [geo.quat_to_matrix(x) for x in qa]),
        "matrix_to_quat": (geo.matrix_to_quat(Ra), [geo.matrix_to_quat(x) for x in Ra]),
        "quat_multiply": (geo.quat_multiply(qa, qb), [geo.quat_multiply(a, b) for a, b in zip(qa, qb)]),
        "quat_slerp": (geo.quat_slerp(qa, qb, alpha), [geo.quat_slerp(a, b, t) for a, b, t in zip(qa, qb, alpha)]),
        "rotvec_to_quat": (geo.rotvec_to_quat(v), [geo.rotvec_to_quat(x) for x in v]),
        "quat_to_rotvec": (geo.quat_to_rotvec(qa), [geo.quat_to_rotvec(x) for x in qa]),
        "matrix_to_rotvec": (geo.matrix_to_rotvec(Ra), [geo.matrix_to_rotvec(x) for x in Ra]),
        "matrix_to_rot6d": (geo.matrix_to_rot6d(Ra), [geo.matrix_to_rot6d(x) for x in Ra]),
        "rot6d_to_matrix": (geo.rot6d_to_matrix(d6), [geo.rot6d_to_matrix(x) for x in d6]),
        "make_transform": (Ta, [geo.make_transform(R, x) for R, x in zip(Ra, p)]),
        "pose_to_transform": (geo.pose_to_transform(p, qa), [geo.pose_to_transform(x, q) for x, q in zip(p, qa)]),
        "transform_to_pose_q": (geo.transform_to_pose(Ta)[1], [geo.transform_to_pose(T)[1] for T in Ta]),
        "invert_transform": (geo.invert_transform(Ta), [geo.invert_transform(T) for T in Ta]),
        "relative_transform": (
            geo.relative_transform(Ta, Tb),
            [geo.relative_transform(a, b) for a, b in zip(Ta, Tb)],
        ),
        "transform_points": (geo.transform_points(Ta, p), [geo.transform_points(T, x) for T, x in zip(Ta, p)]),
        "geodesic_angle": (geo.geodesic_angle(Ra, Rb), [geo.geodesic_angle(a, b) for a, b in zip(Ra, Rb)]),
        "quat_angle": (geo.quat_angle(qa, qb), [geo.quat_angle(a, b) for a, b in zip(qa, qb)]),
    }
    for name, (whole, parts) in batched.items():
        np.testing.assert_allclose(whole, np.stack(parts), atol=1e-13, err_msg=name)
    # more than one leading dimension, and broadcasting one transform over many points
    q2 = qa[:6].reshape(2, 3, 4)
    np.testing.assert_allclose(geo.quat_to_matrix(q2), geo.quat_to_matrix(qa[:6]).reshape(2, 3, 3, 3), atol=0)
    np.testing.assert_allclose(geo.transform_points(Ta[0], p), np.stack([geo.transform_points(Ta[0], x) for x in p]), atol=1e-13)
    assert geo.is_rigid(Ta)


# --- bad shapes ---------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("fn", "args"),
    [
        (geo.quat_normalize, (np.ones(3),)),
        (geo.quat_to_matrix, (np.ones(3),)),
        (geo.quat_to_matrix, (np.ones((4, 3)),)),
        (geo.quat_multiply, (np.ones(4), np.ones(5))),
        (geo.quat_conjugate, (np.ones(2),)),
        (geo.quat_from_xyzw, (np.ones(3),)),
        (geo.quat_to_xyzw, (1.0,)),
        (geo.matrix_to_quat, (np.eye(4),)),
        (geo.matrix_to_quat, (np.ones(9),)),
        (geo.quat_slerp, (np.ones(3), np.ones(4), 0.5)),
        (geo.rotvec_to_quat, (np.ones(4),)),
        (geo.rotvec_to_matrix, (np.ones((2, 2)),)),
        (geo.matrix_to_rotvec, (np.ones(3),)),
        (geo.matrix_to_rot6d, (np.ones((2, 3)),)),
        (geo.rot6d_to_matrix, (np.ones(5),)),
        (geo.make_transform, (np.ones((3, 4)),)),
        (geo.make_transform, (np.eye(3), np.ones(4))),
        (geo.pose_to_transform, (np.ones(2), np.array([1.0, 0, 0, 0]))),
        (geo.transform_to_pose, (np.eye(3),)),
        (geo.invert_transform, (np.eye(3),)),
        (geo.relative_transform, (np.eye(4), np.eye(3))),
        (geo.transform_points, (np.eye(4), np.ones(4))),
        (geo.transform_points, (np.eye(3), np.ones(3))),
        (geo.geodesic_angle, (np.eye(3), np.eye(4))),
        (geo.quat_angle, (np.ones(4), np.ones(3))),
    ],
)
def test_bad_shapes_raise_geometry_error(fn, args):
    with pytest.raises(GeometryError, match="shape"):
        fn(*args)


def test_zero_quaternion_raises_geometry_error():
    with pytest.raises(GeometryError, match="zero quaternion"):
        geo.quat_to_matrix(np.zeros(4))
    with pytest.raises(GeometryError, match="zero quaternion"):
        geo.quat_normalize([[1.0, 0, 0, 0], [0.0, 0, 0, 0]])


@given(st.lists(st.floats(-10.0, 10.0), min_size=2, max_size=3).filter(lambda v: np.linalg.norm(v) > 1e-3))
def test_unit_vector_has_length_one_and_keeps_the_direction(v):
    v = np.asarray(v)
    u = geo.unit_vector(v)
    assert np.linalg.norm(u) == pytest.approx(1.0)
    np.testing.assert_allclose(u * np.linalg.norm(v), v, atol=1e-9)


@given(st.lists(st.floats(-10.0, 10.0), min_size=2, max_size=2), st.lists(st.floats(-10.0, 10.0), min_size=2, max_size=2))
def test_cross_2d_is_the_z_of_the_3d_cross_product(a, b):
    assert geo.cross_2d(a, b) == pytest.approx(np.cross([*a, 0.0], [*b, 0.0])[2], abs=1e-9)
    assert geo.cross_2d(b, a) == pytest.approx(-geo.cross_2d(a, b), abs=1e-9)
    assert geo.cross_2d([1.0, 0.0], [0.0, 1.0]) == 1.0  # counter-clockwise is positive


def test_unit_vector_of_a_tiny_vector_stays_finite_and_short():
    np.testing.assert_array_equal(geo.unit_vector(np.zeros(2)), np.zeros(2))
    np.testing.assert_allclose(geo.unit_vector(np.array([1e-9, 0.0])), [1e-3, 0.0])
    np.testing.assert_allclose(geo.unit_vector(np.array([[3.0, 4.0], [0.0, 2.0]])), [[0.6, 0.8], [0.0, 1.0]])


@given(st.floats(-50.0, 50.0))
def test_wrap_angle(a):
    w = geo.wrap_angle(a)
    assert -np.pi <= w < np.pi
    assert np.cos(w) == pytest.approx(np.cos(a), abs=1e-9) and np.sin(w) == pytest.approx(np.sin(a), abs=1e-9)


# --- clamp_pose_towards -------------------------------------------------------------------

limits = st.tuples(st.floats(0.0, 3.0), st.floats(0.0, math.pi))


@PROP
@given(transforms, transforms, limits)
def test_clamp_pose_towards_stays_within_both_limits_on_the_straight_path(T_from, T_to, lim):
    max_distance, max_angle = lim
    out = geo.clamp_pose_towards(T_from, T_to, max_distance, max_angle)
    assert geo.is_rigid(out)
    d_to = T_to[:3, 3] - T_from[:3, 3]
    d_out = out[:3, 3] - T_from[:3, 3]
    assert np.linalg.norm(d_out) <= max_distance + 1e-9
    assert np.linalg.norm(d_out) == pytest.approx(min(np.linalg.norm(d_to), max_distance), abs=1e-9)
    # on the segment from T_from to T_to: parallel to it, same direction
    assert np.linalg.norm(np.cross(d_out, d_to)) <= 1e-9 * max(1.0, np.linalg.norm(d_to))
    assert float(d_out @ d_to) >= -1e-12
    # rotation: scipy's geodesic angles, from T_from to the result and from the result on to T_to
    angle = lambda A, B: Rotation.from_matrix(A.T @ B).magnitude()  # noqa: E731
    full = angle(T_from[:3, :3], T_to[:3, :3])
    if abs(full - math.pi) < 1e-6:
        return  # the geodesic at pi is not unique
    got = angle(T_from[:3, :3], out[:3, :3])
    assert got == pytest.approx(min(full, max_angle), abs=1e-7)
    assert got + angle(out[:3, :3], T_to[:3, :3]) == pytest.approx(full, abs=1e-7)


@PROP
@given(transforms, translations, rotvecs)
def test_clamp_pose_towards_leaves_a_near_target_untouched(T_from, dp, rv):
    T_to = T_from @ geo.make_transform(geo.rotvec_to_matrix(rv * 0.5), dp * 0.1)
    out = geo.clamp_pose_towards(T_from, T_to, 10.0, math.pi)
    np.testing.assert_allclose(out, T_to, atol=1e-12)


def test_clamp_pose_towards_by_hand():
    T_to = geo.make_transform(geo.rotvec_to_matrix(np.array([0.0, 0.0, 1.0])), np.array([0.1, 0.0, 0.0]))
    out = geo.clamp_pose_towards(np.eye(4), T_to, 0.02, 0.2)
    np.testing.assert_allclose(out[:3, 3], [0.02, 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(geo.matrix_to_rotvec(out[:3, :3]), [0.0, 0.0, 0.2], atol=1e-12)
    with pytest.raises(GeometryError, match="must be >= 0"):
        geo.clamp_pose_towards(np.eye(4), T_to, -0.01, 0.2)
