"""Motive frames -> the task frame.

* ``motive``: Motive's world as streamed, metres, right-handed, **y up** by default (the
  streaming "Up Axis" setting) or z up.
* ``world``: the same room turned z up. For y up: ``x_w = x_m, y_w = -z_m, z_w = y_m``
  (``R_WORLD_MOTIVE_Y_UP``, a +90 deg turn about x); for z up the identity.
* ``body``: the rigid body's frame in Motive (its pivot). Motive gives a new rigid body the
  world's axes at the moment of creation.
* ``base``: the robot base (x forward, y left, z up); ``T_body_base`` is the mount.
* ``task``: the z-up world moved by ``T_task_world`` (:mod:`odometry._frames`).

``T_task_base = T_task_world @ T_world_motive @ T_motive_body @ T_body_base``.

Default mount (rotation rows None): the body was created with the robot upright, facing the
z-up world's +x, so at creation ``T_world_base = I`` ⇒ ``R_body_base = R_world_motive^T``.
"""

from __future__ import annotations

import numpy as np

from core.geometry import make_transform

R_WORLD_MOTIVE_Y_UP = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])


def world_from_motive(up_axis: str) -> np.ndarray:
    """``T_world_motive`` (4, 4) for Motive's up axis ('y' or 'z')."""
    return make_transform(R_WORLD_MOTIVE_Y_UP if up_axis == "y" else np.eye(3))


def default_mount_rows(up_axis: str) -> np.ndarray:
    """``R_body_base`` of a body created aligned with the world (see the module docstring)."""
    return world_from_motive(up_axis)[:3, :3].T
