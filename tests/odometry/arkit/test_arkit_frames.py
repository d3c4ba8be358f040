"""ARKit frames: the y-up -> z-up turn and the direction of the paper's phone mount."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from core.geometry import invert_transform, is_rigid, make_transform, rotvec_to_matrix, yaw_rotation
from odometry.arkit.config import MOUNT_ROTATION_ROWS, MOUNT_TRANSLATION_M
from odometry.arkit.frames import (
    R_WORLD_ARKIT,
    T_WORLD_ARKIT,
    first_pose_anchor,
    levelled,
    mount_transform,
    yaw_of,
)

UP_ARKIT = np.array([0.0, 1.0, 0.0])


def test_world_is_arkit_turned_z_up():
    assert is_rigid(T_WORLD_ARKIT)
    np.testing.assert_array_equal(R_WORLD_ARKIT @ UP_ARKIT, [0.0, 0.0, 1.0])  # ARKit up is world z
    np.testing.assert_array_equal(R_WORLD_ARKIT @ [0.0, 0.0, -1.0], [1.0, 0.0, 0.0])  # ARKit -z is world x


def physical_phone_pose(forward_a: np.ndarray, position_a: np.ndarray) -> np.ndarray:
    """T_arkit_phone of a phone on the rear mount as described in words, built without the matrix.

    The robot stands upright facing ``forward_a`` (horizontal, ARKit coordinates). The phone's x
    axis points to the robot's left; its rear camera (-z_phone) looks backward, 30 deg above the
    horizon (the phone's back is tilted 60 deg from the horizontal).
    """
    left_a = np.cross(UP_ARKIT, forward_a)
    view = math.cos(math.radians(30)) * -forward_a + math.sin(math.radians(30)) * UP_ARKIT
    x_p, z_p = left_a, -view
    y_p = np.cross(z_p, x_p)
    return make_transform(np.stack([x_p, y_p, z_p], axis=1), position_a)


@pytest.mark.parametrize("heading", [0.0, 0.7, -2.5])
def test_mount_direction_gives_an_upright_base_behind_which_the_phone_looks_back(heading):
    T_phone_base = mount_transform(MOUNT_TRANSLATION_M, MOUNT_ROTATION_ROWS)
    forward_a = np.array([-math.sin(heading), 0.0, -math.cos(heading)])  # horizontal in ARKit
    T_arkit_phone = physical_phone_pose(forward_a, np.array([0.3, 0.5, -1.0]))
    T_world_base = T_WORLD_ARKIT @ T_arkit_phone @ T_phone_base
    R = T_world_base[:3, :3]
    # the base comes out upright (z up) and facing the robot's forward direction
    np.testing.assert_allclose(R[:, 2], [0.0, 0.0, 1.0], atol=1e-4)
    np.testing.assert_allclose(R[:, 0], R_WORLD_ARKIT @ forward_a, atol=1e-4)
    # the phone sits behind and above the base origin, as on a rear mount
    p_base_phone = invert_transform(T_phone_base)[:3, 3]
    assert p_base_phone[0] < -0.05 and p_base_phone[2] > 0.1
    np.testing.assert_allclose(p_base_phone, [-0.1058, -0.0368, 0.1590], atol=5e-4)
    # in the base frame the camera looks backward and 30 deg up (60 deg from the vertical)
    view_base = invert_transform(T_phone_base)[:3, :3] @ np.array([0.0, 0.0, -1.0])
    assert view_base[0] < 0.0 and abs(view_base[1]) < 1e-12
    assert math.degrees(math.asin(view_base[2])) == pytest.approx(30.0, abs=0.05)


def test_the_inverse_direction_would_tilt_the_base():
    """Shows the test above can fail: using the mount as T_base_phone gives a base lying on its side."""
    wrong = invert_transform(mount_transform(MOUNT_TRANSLATION_M, MOUNT_ROTATION_ROWS))
    T_arkit_phone = physical_phone_pose(np.array([0.0, 0.0, -1.0]), np.zeros(3))
    R = (T_WORLD_ARKIT @ T_arkit_phone @ wrong)[:3, :3]
    assert abs(R[2, 2]) < 0.9  # z not up


@settings(max_examples=50, deadline=None)
@given(
    yaw_reset=st.floats(-math.pi, math.pi),
    yaw_first=st.floats(-math.pi, math.pi),
    tilt=st.tuples(st.floats(-0.3, 0.3), st.floats(-0.3, 0.3)),
    p=st.tuples(*[st.floats(-5, 5)] * 3),
)
def test_first_pose_anchor_reads_the_reset_pose_and_keeps_gravity(yaw_reset, yaw_first, tilt, p):
    T_reset = make_transform(yaw_rotation(yaw_reset), np.array([1.0, -2.0, 0.3]))
    T_first = make_transform(yaw_rotation(yaw_first) @ rotvec_to_matrix(np.array([*tilt, 0.0])), np.array(p))
    A = first_pose_anchor(T_reset, T_first)
    T_task_base = A @ T_first
    assert is_rigid(A) and is_rigid(T_task_base)
    np.testing.assert_allclose(A[:3, 2], [0.0, 0.0, 1.0], atol=1e-12)  # only a yaw: gravity kept
    np.testing.assert_allclose(T_task_base[:3, 3], T_reset[:3, 3], atol=1e-9)
    assert math.remainder(yaw_of(T_task_base) - yaw_reset, 2 * math.pi) == pytest.approx(0.0, abs=1e-9)
    # the measured tilt is kept: the angle of z from vertical is unchanged
    np.testing.assert_allclose(T_task_base[2, 2], T_first[2, 2], atol=1e-12)
    np.testing.assert_allclose(levelled(T_task_base), levelled(T_reset), atol=1e-9)
