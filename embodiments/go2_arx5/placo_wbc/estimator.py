"""The robot's own base estimate (leg odometry) and the task frame in the IK world.

Leg odometry: the stance feet stay where the IK anchored them in the world ``W``. The measured
joint angles give the feet in the base frame, so the base pose in ``W`` is the rigid fit
(Kabsch, :func:`placo.optimal_transformation`) of those points onto the anchors (three or
four stance feet determine it fully).

Task frame: odometry reports ``T_task_base`` measured at ``stamp``; with the base pose in ``W``
at that same time (from a short history of the estimate), ``T_W_task = T_W_base(stamp) @
inv(T_task_base)``. Targets in the task frame then map into the IK world as
``T_W_target = T_W_task @ T_task_target``.
"""

from __future__ import annotations

from collections import deque

import numpy as np
import pinocchio as pin
import placo

from core import geometry as geo
from embodiments.go2_arx5 import pinocchio_model as pm
from embodiments.go2_arx5.stance import rotation_to_vertical

HISTORY_S = 1.0  # s of base estimates kept for latency lookups


class LegOdometry:
    """Base pose in ``W`` from measured joints and the stance-foot anchors."""

    def __init__(self, model: pin.Model, foot_frames: tuple[str, ...]) -> None:
        self.model = model
        self.data = model.createData()
        self.frame_ids = [model.getFrameId(f) for f in foot_frames]
        self._q = np.zeros(model.nq)
        self._q[6] = 1.0  # identity base (xyzw)
        self.history: deque[tuple[float, np.ndarray]] = deque()

    def reset(self) -> None:
        self.history.clear()

    def feet_in_base(self, q_joints: np.ndarray) -> np.ndarray:
        """Foot centres ``(4, 3)`` [m] in the base frame for joint angles ``(18,)``."""
        self._q[pm.NQ_BASE :] = q_joints
        pin.framesForwardKinematics(self.model, self.data, self._q)
        return np.array([self.data.oMf[f].translation for f in self.frame_ids])

    def update(self, t: float, q_joints: np.ndarray, anchors: np.ndarray, stance: np.ndarray) -> np.ndarray:
        """``T_W_base`` ``(4, 4)`` at time ``t`` from joints ``(18,)``, anchors ``(4, 3)`` in ``W``
        and the stance mask ``(4,)``; also recorded for :meth:`at`."""
        feet_b = self.feet_in_base(q_joints)
        T = np.array(placo.optimal_transformation(anchors[stance], feet_b[stance]))
        self.history.append((t, T))
        while self.history and self.history[0][0] < t - HISTORY_S:
            self.history.popleft()
        return T

    def at(self, t: float) -> np.ndarray:
        """The recorded estimate nearest in time to ``t`` (the oldest one if ``t`` is older)."""
        times = np.array([h[0] for h in self.history])
        return self.history[int(np.argmin(np.abs(times - t)))][1]


def task_in_world(T_W_base_at_stamp: np.ndarray, T_task_base: np.ndarray) -> np.ndarray:
    """``T_W_task`` from the base pose in ``W`` and in the task frame at the same instant."""
    return T_W_base_at_stamp @ geo.invert_transform(T_task_base)


def level_rotation(gravity_base: np.ndarray) -> np.ndarray:
    """``R_W_base`` with zero yaw whose ``R^T (0, 0, -1)`` is the measured ``gravity_base``."""
    return rotation_to_vertical(-np.asarray(gravity_base, float))
