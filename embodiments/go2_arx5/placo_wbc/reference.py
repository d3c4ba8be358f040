"""Rate limiting of the IK's TCP reference (a reference governor).

The IK solves one step per control period towards its TCP reference; a reference that jumps
(a step target, a new policy plan) would make the QP throw the body at it faster than the
legs can balance. The reference therefore moves towards the commanded target by at most
``max_step_m`` in position and ``max_step_rad`` in rotation per step (slerp), and equals the
target whenever the target moves slower than that.
"""

from __future__ import annotations

import numpy as np

from core import geometry as geo


def rate_limited(T_from: np.ndarray, T_to: np.ndarray, max_step_m: float, max_step_rad: float) -> np.ndarray:
    """``(4, 4)``: ``T_from`` moved towards ``T_to`` by at most the given step sizes."""
    dp = T_to[:3, 3] - T_from[:3, 3]
    dist = float(np.sqrt(dp @ dp))
    angle = float(geo.geodesic_angle(T_from[:3, :3], T_to[:3, :3]))
    if dist <= max_step_m and angle <= max_step_rad:  # the common case: no conversion needed
        return np.array(T_to, dtype=np.float64)
    p = T_to[:3, 3] if dist <= max_step_m else T_from[:3, 3] + dp * (max_step_m / dist)
    if angle <= max_step_rad:
        R = T_to[:3, :3]
    else:
        q0 = geo.matrix_to_quat(T_from[:3, :3])
        R = geo.quat_to_matrix(geo.quat_slerp(q0, geo.matrix_to_quat(T_to[:3, :3]), max_step_rad / angle))
    return geo.make_transform(R, p)
