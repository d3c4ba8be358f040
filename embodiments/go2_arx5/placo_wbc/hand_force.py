"""An estimate of the force an object exerts on the hand, from the arm's joint torques.

In a static pose the arm's applied torques ``tau`` ``(6,)`` [N m] and the gravity torques
``g`` balance an external force ``F`` ``(3,)`` [N] at the TCP: ``tau + J^T F = g`` with ``J``
``(3, 6)`` the TCP's world-aligned linear Jacobian over the arm joints, so ``F`` is the least
squares solution of ``J^T F = g - tau``. It is low-pass filtered (``hand_force_time_constant_s``:
the arm's own accelerations read as brief forces) and capped at ``hand_force_max_n``.

The controller uses it for the **legs** only (``hand_force_feedforward``): their static
torques then carry the push's reaction, which otherwise bends the soft leg PD and leaves the
body behind the hand. The arm's own feed-forward stays gravity only, since its torques are what
the estimate is read from.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from embodiments.go2_arx5.pinocchio_model import NV_BASE
from embodiments.go2_arx5.statics import contact_jacobian


class HandForceEstimator:
    """``update(q, tau_arm, dt)`` returns the filtered force ``(3,)`` [N, world-aligned]."""

    def __init__(self, model: pin.Model, tcp_frame: str, arm_joints: slice, time_constant_s: float, max_force_n: float) -> None:
        self.model = model
        self.data = model.createData()
        self.tcp_id = model.getFrameId(tcp_frame)
        self.arm_v = np.arange(NV_BASE, model.nv)[arm_joints]
        self.time_constant_s = time_constant_s
        self.max_force_n = max_force_n
        self.force = np.zeros(3)

    def reset(self) -> None:
        self.force = np.zeros(3)

    def measure(self, q: np.ndarray, tau_arm: np.ndarray) -> np.ndarray:
        """The unfiltered static estimate ``(3,)`` [N] at configuration ``q`` ``(nq,)``."""
        g = pin.computeGeneralizedGravity(self.model, self.data, q)
        J = contact_jacobian(self.model, self.data, q, [self.tcp_id])[:, self.arm_v]
        return np.linalg.lstsq(J.T, g[self.arm_v] - np.asarray(tau_arm, float), rcond=None)[0]

    def update(self, q: np.ndarray, tau_arm: np.ndarray, dt: float) -> np.ndarray:
        f = self.measure(q, tau_arm)
        a = 1.0 if self.time_constant_s <= 0.0 else min(1.0, dt / self.time_constant_s)
        self.force = self.force + a * (f - self.force)
        n = float(np.linalg.norm(self.force))
        if n > self.max_force_n:
            self.force *= self.max_force_n / n
        return self.force.copy()
