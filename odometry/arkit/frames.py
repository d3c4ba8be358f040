"""ARKit frames -> the task frame.

Frames:

* ``arkit``: ARKit's world, gravity-aligned, **y up**, x and z horizontal (fixed at session
  start by the phone's heading), metres.
* ``phone``: ARKit's camera frame: x along the long side of the phone (right in landscape),
  y up in landscape, z out of the screen; the rear camera looks along **-z**.
* ``world``: ``arkit`` turned to z up: ``x_world = -z_arkit``, ``y_world = -x_arkit``,
  ``z_world = y_arkit``. It is ``R_WORLD_ARKIT`` below (a proper rotation, det +1). ARKit's -z
  is the camera's horizontal heading at session start, so world x is that heading, z is up.
* ``base``: the robot base (x forward, y left, z up).
* ``task``: the task frame, gravity-aligned like ``world``; ``T_task_world`` is a yaw plus a
  translation (the anchor, :mod:`odometry._frames`).

``T_task_base = T_task_world @ T_world_arkit @ T_arkit_phone @ T_phone_base``.

``T_phone_base`` is the mount: its rotation's *columns* are the base axes seen in the phone
frame, its translation the base origin in the phone frame. With the paper's numbers the base
x axis is ``(0, 0.5, 0.866)`` in the phone frame, so the camera (-z_phone) looks backward and
30 deg up (the phone's back tilted 60 deg from the horizontal) from 10.6 cm behind and 15.9 cm
above the base origin (tested in ``tests/odometry/arkit/test_arkit_frames.py``).
"""

from __future__ import annotations

import numpy as np

from core.geometry import make_transform
from odometry._frames import first_pose_anchor, fixed_anchor, levelled, mount_transform, yaw_of

__all__ = [
    "R_WORLD_ARKIT",
    "T_WORLD_ARKIT",
    "mount_transform",
    "first_pose_anchor",
    "fixed_anchor",
    "levelled",
    "yaw_of",
]

#: rows = world axes in ARKit coordinates: x_w = -z_a, y_w = -x_a, z_w = y_a
R_WORLD_ARKIT = np.array([[0.0, 0.0, -1.0], [-1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
T_WORLD_ARKIT = make_transform(R_WORLD_ARKIT)
