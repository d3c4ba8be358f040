"""TCP orientations the behaviours use, in a z-up task frame (UMI TCP: x right, y down, z forward).

Both close the fingers along task y at yaw 0; ``yaw`` turns them about the task z axis.
"""

from __future__ import annotations

import numpy as np

from core import geometry as geo
from core.umi import R_TCP_DOWN, R_TCP_FORWARD


def tcp_down(yaw: float, p) -> np.ndarray:
    """Top-down TCP pose at ``p`` [m] turned by ``yaw`` [rad] about the task z axis."""
    return geo.make_transform(geo.yaw_rotation(yaw) @ R_TCP_DOWN, np.asarray(p, float))


def tcp_forward(yaw: float, p, pitch: float = 0.0) -> np.ndarray:
    """TCP pose at ``p`` [m] pointing along ``(cos yaw cos pitch, sin yaw cos pitch, -sin pitch)``:
    level for ``pitch`` 0, tipped down by ``pitch`` [rad] (fingers still closing along the
    horizontal)."""
    tip_down = geo.rotvec_to_matrix(np.array([0.0, pitch, 0.0]))  # about the task y axis: +x turns down
    return geo.make_transform(geo.yaw_rotation(yaw) @ tip_down @ R_TCP_FORWARD, np.asarray(p, float))


