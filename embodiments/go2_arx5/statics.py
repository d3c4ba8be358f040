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

import functools

import numpy as np
import pinocchio as pin
from scipy.linalg import lapack

from embodiments.go2_arx5.pinocchio_model import NV_BASE

HORIZONTAL_WEIGHT = 10.0
FORCE_ROW_WEIGHT = 1e6  #: the weight is carried exactly before any moment is balanced


def contact_jacobian(model: pin.Model, data: pin.Data, q: np.ndarray, frame_ids: list[int]) -> np.ndarray:
    """Stacked world-aligned linear Jacobians ``(3k, nv)`` of the frames (joint kinematics and
    these frames' placements refreshed)."""
    pin.computeJointJacobians(model, data, q)
    return np.vstack([_frame_jacobian(model, data, f)[:3] for f in frame_ids])


def _frame_jacobian(model: pin.Model, data: pin.Data, frame_id: int) -> np.ndarray:
    """World-aligned Jacobian ``(6, nv)`` of one frame after ``computeJointJacobians`` (its
    placement refreshed first: only the frames used are updated, not all of them)."""
    pin.updateFramePlacement(model, data, frame_id)
    return pin.getFrameJacobian(model, data, frame_id, pin.LOCAL_WORLD_ALIGNED)


def _solve(M: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``M^-1 b`` for a small square ``M``: LAPACK's ``gesv`` called directly, the routine
    ``np.linalg.solve`` runs (the same numbers), without its wrapper's cost (about 50 us of a
    50 Hz controller step)."""
    _, _, x, info = lapack.dgesv(M, b)
    if info != 0:
        raise np.linalg.LinAlgError(f"singular contact force system (LAPACK gesv info {info})")
    return x


def _least_squares(M: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The minimum-norm least-squares ``x`` of ``M x = b`` for a small ``M`` ``(m, n)``:
    LAPACK's ``gelsd`` with ``np.linalg.lstsq``'s default cut-off (``eps * max(m, n)``), called
    directly (the same numbers, without the wrapper's cost)."""
    m, n = M.shape
    cond = np.finfo(np.float64).eps * max(m, n)
    lwork, iwork = _gelsd_workspace(m, n, cond)
    if m < n:  # gelsd takes (and returns x in) a right-hand side of max(m, n) rows
        b = np.concatenate([b, np.zeros(n - m)])
    x, _, _, info = lapack.dgelsd(M, b, lwork, iwork, cond)
    if info != 0:
        raise np.linalg.LinAlgError(f"contact force least squares did not converge (LAPACK gelsd info {info})")
    return x[:n]


@functools.lru_cache(maxsize=8)
def _gelsd_workspace(m: int, n: int, cond: float) -> tuple[int, int]:
    """LAPACK ``gelsd``'s workspace sizes for an ``(m, n)`` system with one right-hand side."""
    lwork, iwork, info = lapack.dgelsd_lwork(m, n, 1, cond)
    if info != 0:
        raise np.linalg.LinAlgError(f"LAPACK gelsd workspace query failed (info {info})")
    return int(lwork), int(iwork)


@functools.lru_cache(maxsize=8)
def _inverse_force_weights(k: int, root: bool = False) -> np.ndarray:
    """``(3k,)`` read-only: the inverse weights of the ``k`` foot forces' x, y, z components
    (with ``root``, their square roots)."""
    w = np.tile([1.0 / HORIZONTAL_WEIGHT, 1.0 / HORIZONTAL_WEIGHT, 1.0], k)
    if root:
        w = np.sqrt(w)
    w.flags.writeable = False
    return w


#: the two-feet least squares' row weights: the three force rows, then the three moment rows
_ROW_WEIGHTS = np.array([FORCE_ROW_WEIGHT] * 3 + [1.0] * 3)
_ROW_WEIGHTS.flags.writeable = False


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
        load = _frame_jacobian(model, data, frame_id)[:3].T @ np.asarray(force, float)
        g = g - load  # ``load``: the external force's generalized force
    A = Jc[:, :NV_BASE].T  # (6, 3k): base rows of Jc^T (3 force, then 3 moment rows)
    w_inv = _inverse_force_weights(len(frame_ids))
    if len(frame_ids) >= 3:  # least norm in the weighted metric
        f = w_inv * (A.T @ _solve((A * w_inv) @ A.T, g[:NV_BASE]))
    else:  # the moment about the feet's line is out of reach: least squares, force rows held exactly
        w_half = _inverse_force_weights(len(frame_ids), root=True)
        f = w_half * _least_squares(_ROW_WEIGHTS[:, None] * A * w_half, _ROW_WEIGHTS * g[:NV_BASE])
    tau = g[NV_BASE:] - Jc[:, NV_BASE:].T @ f
    if external is not None and external_joints is not None:
        others = np.ones(len(tau), dtype=bool)
        others[external_joints] = False
        tau[others] += load[NV_BASE:][others]
    return tau, f
