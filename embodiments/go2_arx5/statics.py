"""Static torques that hold the robot still on its feet (gravity compensation with contacts).

In static equilibrium ``g(q) = S^T tau + Jc(q)^T f``: ``g`` ``(24,)`` the generalized gravity,
``Jc`` ``(3k, 24)`` the world-aligned linear Jacobians of the ``k`` feet in contact, ``f``
``(3k,)`` the foot forces. The six floating-base rows fix ``f`` up to the null space; the
weighted least-norm solution (horizontal components weighted :data:`HORIZONTAL_WEIGHT` times
more, so the forces stay near vertical) gives the joint torques ``tau = g_j - Jc_j^T f``
``(18,)`` in the controller order. Forces act at the foot sphere centres (the contact point is
one radius lower; that changes the torques only through horizontal forces, which are small).
On two feet (a trot) the moment about the line between them is out of reach: the forces then
carry the weight exactly and balance the other moments (least squares).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from embodiments.go2_arx5.pinocchio_model import NV_BASE

HORIZONTAL_WEIGHT = 10.0
FORCE_ROW_WEIGHT = 1e6  #: the weight is carried exactly before any moment is balanced


def contact_jacobian(model: pin.Model, data: pin.Data, q: np.ndarray, frame_ids: list[int]) -> np.ndarray:
    """Stacked world-aligned linear Jacobians ``(3k, nv)`` of the frames (kinematics refreshed)."""
    pin.computeJointJacobians(model, data, q)
    pin.updateFramePlacements(model, data)
    return np.vstack([pin.getFrameJacobian(model, data, f, pin.LOCAL_WORLD_ALIGNED)[:3] for f in frame_ids])


def standing_torques(
    model: pin.Model,
    data: pin.Data,
    q: np.ndarray,
    frame_ids: list[int],
    external: tuple[int, np.ndarray] | None = None,
    external_joints: slice | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """``(tau (18,), f (3k,))``: joint torques [N m] and foot forces [N] holding ``q`` static.

    ``external``: ``(frame_id, F)``, a force ``F`` ``(3,)`` [N, world-aligned] acting on the
    robot at that frame (an object pushing back on the hand); the feet and joints then hold it
    too (``g`` becomes ``g - J^T F``), or only the joints ``external_joints`` (controller order)
    of them: the others' torques stay those of gravity and the feet's forces."""
    g = pin.computeGeneralizedGravity(model, data, q)
    Jc = contact_jacobian(model, data, q, frame_ids)
    if external is not None:
        frame_id, force = external
        load = pin.getFrameJacobian(model, data, frame_id, pin.LOCAL_WORLD_ALIGNED)[:3].T @ np.asarray(force, float)
        g = g - load  # ``load``: the external force's generalized force
    A = Jc[:, :NV_BASE].T  # (6, 3k): base rows of Jc^T (3 force, then 3 moment rows)
    w_inv = np.tile([1.0 / HORIZONTAL_WEIGHT, 1.0 / HORIZONTAL_WEIGHT, 1.0], len(frame_ids))
    if len(frame_ids) >= 3:  # least norm in the weighted metric
        f = w_inv * (A.T @ np.linalg.solve((A * w_inv) @ A.T, g[:NV_BASE]))
    else:  # the moment about the feet's line is out of reach: least squares, force rows held exactly
        w_half = np.sqrt(w_inv)
        rows = np.array([FORCE_ROW_WEIGHT] * 3 + [1.0] * 3)
        f = w_half * np.linalg.lstsq(rows[:, None] * A * w_half, rows * g[:NV_BASE], rcond=None)[0]
    tau = g[NV_BASE:] - Jc[:, NV_BASE:].T @ f
    if external is not None and external_joints is not None:
        others = np.ones(len(tau), dtype=bool)
        others[external_joints] = False
        tau[others] += load[NV_BASE:][others]
    return tau, f
