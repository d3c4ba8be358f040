"""UMI conventions: the TCP's heading about the vertical."""

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from core import geometry as geo
from core.umi import R_TCP_DOWN, R_TCP_FORWARD, tcp_heading


@given(st.floats(-np.pi + 1e-3, np.pi - 1e-3), st.floats(-1.5, np.pi / 2))
def test_a_tcp_turned_by_a_yaw_and_tipped_by_any_pitch_heads_along_that_yaw(yaw, pitch):
    R = geo.yaw_rotation(yaw) @ geo.rotvec_to_matrix(np.array([0.0, pitch, 0.0])) @ R_TCP_FORWARD
    assert abs(geo.wrap_angle(tcp_heading(R) - yaw)) < 1e-9


def test_the_level_and_the_downward_tcp_of_the_conventions_face_world_x():
    assert abs(tcp_heading(R_TCP_FORWARD)) < 1e-12  # z (the approach) along world +x
    assert abs(tcp_heading(R_TCP_DOWN)) < 1e-12  # z down, x (right) along world -y
    assert abs(tcp_heading(geo.yaw_rotation(np.pi / 2) @ R_TCP_DOWN) - np.pi / 2) < 1e-12
