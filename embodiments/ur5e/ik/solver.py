"""Damped least-squares differential IK on a pinocchio model (any fixed-base arm).

One iteration from ``q`` towards the target ``T_base_target``:

* error: the body twist ``e = log6(T_base_tcp(q)^-1 T_base_target)`` ``(6,)`` = (linear [m],
  angular [rad]) in the **TCP (local) frame**, with the matching ``LOCAL`` frame Jacobian
  ``J`` ``(6, n)``. Angular rows are scaled by ``orientation_weight`` [m/rad] so both halves
  are lengths.
* joint-limit avoidance: joint ``j`` is weighted by ``w_j = clip(distance to the limit it is
  driven towards / limit_band, min_weight, 1)`` (weighted least norm, Chan & Dubey 1995); the
  direction is the sign of the gradient ``(J^T e)_j``.
* adaptive damping (Nakamura & Hanafusa 1986 on the smallest singular value ``s_min`` of
  ``J W^1/2``, from the eigenvalues of ``J W J^T``):
  ``lambda^2 = damping^2 + lambda_s^2 (1 - (s_min/singular_threshold)^2)`` when
  ``s_min < singular_threshold``, else ``damping^2``, with
  ``lambda_s = min(singular_damping, |e| / (2 max_iteration_step))``: a damped step moves at
  most ``|e| / (2 lambda)`` along a singular direction, so more damping than that buys nothing
  and only stalls convergence on small errors near a singularity.
* step: ``dq = W J^T (J W J^T + lambda^2 I)^-1 e``, scaled so that
  ``max |dq| <= max_iteration_step``; then ``q`` is clipped into the position limits.
* monotone descent: an iterate whose cost ``|e|^2`` is not lower than the best one so far is
  rejected and the best one's step halved (near a fold such as the stretched elbow the full
  step overshoots and plain DLS would cycle across it).

:meth:`DLSSolver.solve` iterates until the error is below the tolerances or the iteration
budget is spent, keeps the best iterate, then scales the total change ``q - q_seed`` uniformly
so no joint exceeds its per-call bound ``max_delta`` (velocity limit times the control
period): the direction is kept, the result is always finite and inside the limits.
Out-of-reach targets end at the weighted least-squares compromise: the arm stretches towards
them (the elbow straightens) while keeping the orientation as well as the weighting allows.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from core.errors import GeometryError
from embodiments.ur5e.ik.config import IKOptions
from embodiments.ur5e.ik.kinematics import ArmKinematics


@dataclass(frozen=True)
class IKResult:
    """``q`` ``(n,)``; remaining ``position_error`` [m] and ``rotation_error`` [rad]; the
    number of ``iterations`` run; ``converged`` when both errors are under the tolerances."""

    q: np.ndarray
    position_error: float
    rotation_error: float
    iterations: int
    converged: bool


class DLSSolver:
    """Differential IK for one arm. Not thread-safe (owns a ``pinocchio.Data``)."""

    def __init__(self, kinematics: ArmKinematics, options: IKOptions) -> None:
        self.kinematics = kinematics
        self.options = options
        self.model = kinematics.model
        self.data = self.model.createData()
        self.frame_id = self.model.getFrameId(kinematics.tcp_frame)
        self.q_lower = kinematics.q_lower
        self.q_upper = kinematics.q_upper
        self.velocity_limit = kinematics.velocity_limit
        o = options
        self._row_scale = np.array([1.0, 1.0, 1.0, o.orientation_weight, o.orientation_weight, o.orientation_weight])
        self._row_col_scale = self._row_scale[:, None].copy()
        self._inv_band = 1.0 / o.limit_band
        self._lam2 = o.damping**2
        self._sing2 = o.singular_damping**2
        self._thr2 = o.singular_threshold**2
        self._inv_4step2 = 1.0 / (4.0 * o.max_iteration_step**2)

    # --- kinematics -----------------------------------------------------------------------

    def forward(self, q: np.ndarray) -> np.ndarray:
        """``T_base_tcp`` ``(4, 4)`` at ``q`` ``(n,)``."""
        pin.framesForwardKinematics(self.model, self.data, np.asarray(q, dtype=np.float64))
        return self.data.oMf[self.frame_id].homogeneous.copy()

    def jacobian(self, q: np.ndarray) -> np.ndarray:
        """TCP Jacobian ``(6, n)`` in the TCP (LOCAL) frame: rows (linear, angular).

        ``[v; w] = J qd`` with ``v`` the TCP origin velocity and ``w`` the angular velocity,
        both expressed in the TCP frame; the first-order model used by :meth:`solve`:
        ``T(q + dq) ~= T(q) exp6(J dq)``.
        """
        pin.computeJointJacobians(self.model, self.data, np.asarray(q, dtype=np.float64))
        pin.updateFramePlacement(self.model, self.data, self.frame_id)
        return np.array(pin.getFrameJacobian(self.model, self.data, self.frame_id, pin.LOCAL))

    # --- solving ----------------------------------------------------------------------------

    def direction(self, q: np.ndarray, target: pin.SE3) -> tuple[np.ndarray, float, float, float]:
        """The damped least-squares step at ``q``: ``(dq, position error [m], angle [rad], cost)``.

        ``cost`` is the squared weighted error ``|e|^2`` [m^2] at ``q``, which ``dq`` descends.
        """
        o = self.options
        pin.computeJointJacobians(self.model, self.data, q)  # forward kinematics + joint Jacobians
        diff = pin.updateFramePlacement(self.model, self.data, self.frame_id).actInv(target)
        J = pin.getFrameJacobian(self.model, self.data, self.frame_id, pin.LOCAL)
        err = pin.log6(diff).vector
        e = self._row_scale * err
        Js = self._row_col_scale * J
        # joint-limit avoidance weights (towards the limit the gradient pushes at)
        room = np.where(Js.T @ e > 0.0, self.q_upper - q, q - self.q_lower)
        w = np.minimum(np.maximum(room * self._inv_band, o.limit_min_weight), 1.0)
        JW = Js * w
        A = JW @ Js.T  # = (J W^1/2)(J W^1/2)^T, whose eigenvalues are the squared singular values
        s2_min = np.linalg.eigvalsh(A)[0]
        lam2 = self._lam2
        if s2_min < self._thr2:
            cost = e @ e
            # never more damping than it takes to keep the step under max_iteration_step
            sing2 = min(self._sing2, cost * self._inv_4step2)
            lam2 += sing2 * (1.0 - max(s2_min, 0.0) / self._thr2)
        A.flat[:: A.shape[0] + 1] += lam2
        dq = JW.T @ np.linalg.solve(A, e)
        biggest = np.abs(dq).max()
        if biggest > o.max_iteration_step:
            dq *= o.max_iteration_step / biggest
        p, r = diff.translation, err[3:]
        return dq, float(np.sqrt(p @ p)), float(np.sqrt(r @ r)), float(e @ e)

    def error(self, q: np.ndarray, target: pin.SE3) -> tuple[float, float, float]:
        """``(position error [m], angle [rad], cost [m^2])`` at ``q``, without a Jacobian."""
        pin.framesForwardKinematics(self.model, self.data, q)
        err = pin.log6(self.data.oMf[self.frame_id].actInv(target)).vector
        e = self._row_scale * err
        p = self.data.oMf[self.frame_id].translation - target.translation
        r = err[3:]
        return float(np.sqrt(p @ p)), float(np.sqrt(r @ r)), float(e @ e)

    def solve(
        self,
        q_seed: np.ndarray,
        T_base_target: np.ndarray,
        *,
        max_delta: np.ndarray | None = None,
        iterations: int | None = None,
    ) -> IKResult:
        """Joint positions that bring the TCP to ``T_base_target`` ``(4, 4)``, from ``q_seed``.

        ``max_delta`` ``(n,)`` bounds ``|q - q_seed|`` per joint (velocity limit x period);
        ``iterations`` overrides ``options.iterations``. The errors reported are those at the
        returned ``q``.
        """
        T = np.asarray(T_base_target, dtype=np.float64)
        if T.shape != (4, 4) or not np.isfinite(T).all():
            raise GeometryError(f"IK target must be a finite (4, 4) transform, got shape {T.shape} / {T}")
        o = self.options
        lo, hi = self.q_lower, self.q_upper
        q0 = np.minimum(np.maximum(np.asarray(q_seed, dtype=np.float64), lo), hi)
        target = pin.SE3(T)
        # best: the accepted iterate (lowest cost so far) and its step
        best_q, best_dq, best_cost, pos, rot = q0, None, np.inf, np.inf, np.inf
        q, scale, done = q0, 1.0, 0
        for _ in range(o.iterations if iterations is None else iterations):
            dq, p_err, r_err, cost = self.direction(q, target)
            done += 1
            if cost >= best_cost:  # the last step overshot (e.g. across a fold): halve it
                scale *= 0.5
                q = np.minimum(np.maximum(best_q + scale * best_dq, lo), hi)
                continue
            best_q, best_dq, best_cost, pos, rot, scale = q, dq, cost, p_err, r_err, 1.0
            if pos < o.position_tolerance and rot < o.rotation_tolerance:
                break
            q = np.minimum(np.maximum(q + dq, lo), hi)
        else:  # the budget ran out with one step taken but not evaluated yet
            p_err, r_err, cost = self.error(q, target)
            if cost < best_cost:
                best_q, pos, rot = q, p_err, r_err
        q = best_q
        if max_delta is not None:
            delta = q - q0
            worst = (np.abs(delta) / max_delta).max()
            if worst > 1.0:
                q = q0 + delta / worst
                pos, rot, _ = self.error(q, target)
        return IKResult(q, pos, rot, done, pos < o.position_tolerance and rot < o.rotation_tolerance)
