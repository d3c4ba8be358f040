"""Frames shared by the hardware odometry sources: mounts and task-frame anchors.

A mount ``T_sensor_base`` is given in the options as a translation [m] and a rotation as rows
(columns = base axes in the sensor frame); it is projected onto SO(3) so 3-digit values work.

A tracker reports poses in its own gravity-aligned, z-up world; the task frame is that world
moved by ``T_task_world``, a yaw plus a translation (both frames keep z up):

* **fixed**: ``T_task_world`` is given (a translation [m] and a yaw [rad]);
* **first pose**: ``T_task_world`` is chosen when the first good pose arrives so that the base
  reads as the episode's reset pose (its position and yaw; the measured roll and pitch stay).
"""

from __future__ import annotations

import math

import numpy as np

from core.geometry import invert_transform, make_transform, matrix_to_quat, quat_to_matrix, yaw_rotation


def yaw_of(T: np.ndarray) -> float:
    """Heading [rad] of a pose's x axis about +z (undefined for an x axis pointing straight up)."""
    return math.atan2(T[1, 0], T[0, 0])


def levelled(T: np.ndarray) -> np.ndarray:
    """The pose's position and yaw only (roll and pitch removed): a gravity-aligned frame."""
    return make_transform(yaw_rotation(yaw_of(T)), T[:3, 3])


def first_pose_anchor(T_task_base_reset: np.ndarray, T_world_base_first: np.ndarray) -> np.ndarray:
    """``T_task_world`` such that the first measured base reads as the reset pose (yaw, position)."""
    return levelled(T_task_base_reset) @ invert_transform(levelled(T_world_base_first))


def fixed_anchor(translation_m: tuple[float, float, float], yaw_rad: float) -> np.ndarray:
    """``T_task_world`` from a translation [m] and a yaw [rad]."""
    return make_transform(yaw_rotation(yaw_rad), np.asarray(translation_m, dtype=np.float64))


def mount_transform(translation_m: tuple[float, float, float], rotation_rows) -> np.ndarray:
    """``T_sensor_base`` (4, 4) from a translation [m] and rotation rows (projected onto SO(3))."""
    R = quat_to_matrix(matrix_to_quat(np.asarray(rotation_rows, dtype=np.float64)))
    return make_transform(R, np.asarray(translation_m, dtype=np.float64))


def check_rotation_rows(rows) -> None:
    """Raise ValueError unless ``rows`` is 3x3, finite, orthonormal to 1e-3 with det +1 (options)."""
    R = np.asarray(rows, dtype=np.float64)
    if R.shape != (3, 3) or not np.all(np.isfinite(R)) or np.abs(R.T @ R - np.eye(3)).max() > 1e-3 or np.linalg.det(R) <= 0.0:
        raise ValueError(f"rotation rows must be 3 rows of 3 forming a rotation (to 1e-3), got {rows}")
