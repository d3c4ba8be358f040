"""The UR5e description against facts §4 and an independent standard-DH product."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from core import geometry as geo
from embodiments.ur5e import description as ur

# facts §4, typed in again here so a wrong table in the description fails the test
FACTS_DH = [  # a [m], d [m], alpha [rad]
    (0.0, 0.1625, np.pi / 2),
    (-0.425, 0.0, 0.0),
    (-0.3922, 0.0, 0.0),
    (0.0, 0.1333, np.pi / 2),
    (0.0, 0.0997, -np.pi / 2),
    (0.0, 0.0996, 0.0),
]
FACTS_MASS = [3.761, 8.058, 2.846, 1.37, 1.3, 0.365]
FACTS_COM = [
    (0, -0.02561, 0.00193), (0.2125, 0, 0.11336), (0.15, 0, 0.0265),
    (0, -0.0018, 0.01634), (0, 0.0018, 0.01634), (0, 0, -0.001159),
]

joint_vectors = arrays(np.float64, 6, elements=st.floats(-2 * np.pi, 2 * np.pi, allow_nan=False))


def dh_matrix(a: float, d: float, alpha: float, theta: float) -> np.ndarray:
    """Standard DH, written out: Rz(theta) Tz(d) Tx(a) Rx(alpha)."""
    ct, s_t, ca, sa = np.cos(theta), np.sin(theta), np.cos(alpha), np.sin(alpha)
    return np.array([
        [ct, -s_t * ca, s_t * sa, a * ct],
        [s_t, ct * ca, -ct * sa, a * s_t],
        [0.0, sa, ca, d],
        [0.0, 0.0, 0.0, 1.0],
    ])


def direct_dh_flange(q: np.ndarray) -> np.ndarray:
    T = np.eye(4)
    for (a, d, alpha), theta in zip(FACTS_DH, q):
        T = T @ dh_matrix(a, d, alpha, theta)
    return T


def per_joint_flange(q: np.ndarray) -> np.ndarray:
    """The description's regrouped chain: joint origins, rotations about z, then the flange."""
    T = np.eye(4)
    for i, theta in enumerate(q):
        T = T @ ur.joint_origin(i) @ geo.make_transform(geo.yaw_rotation(theta))
    return T @ ur.T_WRIST3_FLANGE


def test_table_matches_facts():
    got = [(link.a, link.d, link.alpha) for link in ur.LINKS]
    np.testing.assert_allclose(got, FACTS_DH, atol=1e-12)
    np.testing.assert_allclose([link.mass for link in ur.LINKS], FACTS_MASS)
    np.testing.assert_allclose([link.com for link in ur.LINKS], FACTS_COM)
    np.testing.assert_allclose(ur.EFFORT_LIMIT, [150, 150, 150, 28, 28, 28])
    np.testing.assert_allclose(ur.VELOCITY_LIMIT, np.deg2rad(180.0))
    np.testing.assert_allclose(ur.Q_UPPER, 2 * np.pi)
    np.testing.assert_allclose(ur.Q_LOWER, -2 * np.pi)
    assert ur.JOINT_NAMES == ("shoulder_pan", "shoulder_lift", "elbow", "wrist_1", "wrist_2", "wrist_3")


@settings(max_examples=200, deadline=None)
@given(joint_vectors)
def test_per_joint_origins_reproduce_the_dh_product(q):
    np.testing.assert_allclose(per_joint_flange(q), direct_dh_flange(q), atol=1e-12)


def test_reach_is_the_datasheet_reach():
    """Stretched out (q = 0), the flange is 0.85 m from the shoulder-pan axis."""
    p = direct_dh_flange(np.zeros(6))[:3, 3]
    assert abs(np.hypot(p[0], p[1]) - ur.REACH) < 1e-3


def test_centres_of_mass_move_from_dh_frames_into_bodies():
    # upper arm: DH frame 2 sits at the elbow, 0.425 m along body x from the shoulder-lift axis
    np.testing.assert_allclose(ur.link_com(ur.LINKS[1]), [-0.425 + 0.2125, 0.0, 0.11336], atol=1e-12)
    # shoulder: DH frame 1 is the body frame lifted by d1 and turned by alpha = pi/2 about x
    np.testing.assert_allclose(ur.link_com(ur.LINKS[0]), [0.0, -0.00193, 0.1625 - 0.02561], atol=1e-12)


def test_link_inertias_are_physical():
    for link in ur.LINKS:
        inertia = ur.link_inertia(link)
        np.testing.assert_allclose(inertia, inertia.T, atol=1e-15)
        ev = np.sort(np.linalg.eigvalsh(inertia))
        assert ev[0] > 0.0
        assert ev[0] + ev[1] >= ev[2] - 1e-12, f"{link.link}: principal moments break the triangle inequality"


def test_tcp_is_on_the_tool_axis():
    np.testing.assert_allclose(ur.T_FLANGE_TCP[:3, :3], np.eye(3))
    np.testing.assert_allclose(ur.T_FLANGE_TCP[:3, 3], [0.0, 0.0, 0.205])


def test_home_points_the_tcp_down_in_front_of_the_base():
    T = direct_dh_flange(ur.HOME_Q) @ ur.T_FLANGE_TCP
    np.testing.assert_allclose(T[:3, 2], [0.0, 0.0, -1.0], atol=1e-9)
    assert 0.3 < T[0, 3] < 0.7 and T[2, 3] > 0.1


@settings(max_examples=100, deadline=None)
@given(joint_vectors)
def test_pinocchio_flange_and_tcp_match_the_direct_dh_product(q):
    import pinocchio as pin

    from embodiments.ur5e.pinocchio_model import build_model

    model = build_model()
    data = model.createData()
    pin.framesForwardKinematics(model, data, q)
    T_flange = direct_dh_flange(q)
    np.testing.assert_allclose(data.oMf[model.getFrameId("flange")].homogeneous, T_flange, atol=1e-12)
    T_tcp = T_flange @ geo.make_transform(np.eye(3), np.array([0.0, 0.0, 0.205]))
    np.testing.assert_allclose(data.oMf[model.getFrameId("tcp")].homogeneous, T_tcp, atol=1e-12)
