"""The action of the learned whole-body controller, shared by training and deployment.

The policy outputs ``a`` ``(N, 18)`` (controller joint order); the PD position targets are
``clip(q_default + action_scale * clip(a, -action_clip, action_clip), lower, upper)`` [rad]
(facts: action scale 0.25 around the default pose). The joint-limit clip keeps every command
inside the limits the controller contract demands; the PD loop (kp, kd of the embodiment,
200 Hz, 20 ms motor delay) runs in the actuator, with zero velocity and feed-forward targets.
"""

from __future__ import annotations

import numpy as np

ACTION_SCALE = 0.25  # rad per unit of action (facts)
ACTION_CLIP = 100.0  # units of action; a sanity bound on the raw network output


def joint_targets(
    action: np.ndarray,
    q_default: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    scale: float = ACTION_SCALE,
    clip: float = ACTION_CLIP,
) -> np.ndarray:
    """PD position targets ``(N, n)`` [rad] from raw actions ``(N, n)`` (see the module docstring)."""
    a = np.clip(np.asarray(action, float), -clip, clip)
    return np.clip(q_default + scale * a, lower, upper)
