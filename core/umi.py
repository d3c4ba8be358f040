"""UMI conventions every embodiment that runs UMI policies must honour (facts §1).

* **TCP frame**: x right, y down, z forward along the fingers; origin between the finger tips.
* **Camera optical frame**: the wrist camera lens, axes parallel to the TCP's. The TCP lies at
  ``(0, 0.086, 0.21965)`` m in it (0.086 m lens to gripper centre along +y; 0.01465 m lens to
  mount screw + 0.205 m screw to finger tip along +z), no rotation.
* A MuJoCo camera looks along its -z with +y up: its frame is the optical frame rotated by pi
  about x (:data:`R_OPTICAL_MJCAMERA`).
"""

from __future__ import annotations

import numpy as np

from core import geometry as geo

#: TCP in the camera optical frame [m] (no rotation).
CAMERA_TO_TCP_TRANSLATION = np.array([0.0, 0.086, 0.21965])
#: Camera optical frame -> TCP, ``(4, 4)``: ``p_camera = T_CAMERA_TCP @ p_tcp``.
T_CAMERA_TCP = geo.make_transform(np.eye(3), CAMERA_TO_TCP_TRANSLATION)
#: MuJoCo camera frame (looks along -z, +y up) expressed in the optical frame.
R_OPTICAL_MJCAMERA = np.diag([1.0, -1.0, -1.0])
#: Largest finger-tip opening of the UMI gripper [m].
GRIPPER_MAX_WIDTH = 0.085

#: TCP pointing straight down (z forward = world -z), fingers opening along world y.
R_TCP_DOWN = np.array([[0.0, -1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
#: TCP level, pointing along world +x (z forward = +x, y down = world -z).
R_TCP_FORWARD = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])


def tcp_heading(R_tcp: np.ndarray) -> float:
    """Which way a TCP faces about the vertical [rad]: the yaw of ``z_up x x_tcp``.

    ``R_tcp`` ``(3, 3)``: the TCP's orientation in a frame with z up (task, world). The TCP's
    x axis points to the gripper's right, so ``z_up x x`` points where the gripper faces,
    level or tipped down by any pitch, straight down included (where the z axis, its approach
    direction, has no horizontal part). Undefined (0) when x itself is vertical (the fingers
    closing up and down)."""
    x = np.asarray(R_tcp, float)[:3, 0]
    return float(np.arctan2(x[0], -x[1]))  # z x (x0, x1, x2) = (-x1, x0, 0)
