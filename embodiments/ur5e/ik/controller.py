"""The ``ik`` controller: task-frame TCP targets -> joint position targets of a fixed-base arm.

Each step at ``rate_hz`` (50 Hz default, up to 125 Hz for a UR servo loop):

1. ``preview`` is ``None`` (no trajectory yet) or ``odometry.valid`` is False: hold the last
   joint target (the measured ``q`` after :meth:`IKController.reset`), ``hold=True``.
2. The preview's one sample is taken at ``now + lookahead_s`` (``preview_offsets``; half a
   control period by default: a command is held for one period, so on average it is half a
   period old). It is moved into the base frame,
   ``T_base_tcp* = inv(T_task_base) @ T_task_tcp`` (the inverse is cached while the base pose
   stays the same).
3. :class:`~embodiments.ur5e.ik.solver.DLSSolver` iterates from the previous joint target (not
   the measured ``q``: the targets form a smooth sequence the servo follows), at most
   ``velocity_scale * velocity_limit / rate_hz`` per joint and step, clipped into the limits.
   With ``max_tcp_error_m`` set, the target is first pulled back to at most that distance
   (and ``max_tcp_error_rad``) from the measured TCP (``state.T_base_tcp``,
   :func:`core.geometry.clamp_pose_towards`): blocked by an obstacle, the arm presses with the
   servo's force at that error, not with all its effort.
4. With ``acceleration_limit`` set, :class:`~embodiments.ur5e.ik.acceleration.AccelerationLimiter`
   moves the command towards that solution no faster than the limit allows (and holding
   restarts it at rest).
5. The command carries the joint target, its velocity ``(q_k - q_{k-1}) rate_hz`` as a
   feed-forward, no torque, and the preview's gripper width clipped to the embodiment's range.
"""

from __future__ import annotations

import numpy as np

from core import geometry as geo
from core.errors import CompatibilityError
from core.interfaces.controller import Controller
from core.values import JointCommand, OdometryReading, PreviewTargets, RobotState
from embodiments.ur5e.ik.acceleration import AccelerationLimiter
from embodiments.ur5e.ik.config import IKOptions
from embodiments.ur5e.ik.kinematics import ArmKinematics, KinematicArm
from embodiments.ur5e.ik.solver import DLSSolver, IKResult


class IKController(Controller):
    """Damped least-squares IK tracking of the TCP preview. See the module docstring."""

    def __init__(self, kinematics: ArmKinematics, options: IKOptions, gripper_range: tuple[float, float]) -> None:
        """``gripper_range`` [m]: the embodiment's (min, max) finger opening."""
        self.options = options
        self.kinematics = kinematics
        self.solver = DLSSolver(kinematics, self.options)
        self.rate_hz = float(self.options.rate_hz)
        lookahead = 0.5 / self.rate_hz if self.options.lookahead_s is None else self.options.lookahead_s
        self.preview_offsets = np.array([lookahead])
        self.gripper_range = (float(gripper_range[0]), float(gripper_range[1]))
        self._max_delta = self.options.velocity_scale * kinematics.velocity_limit / self.rate_hz
        limit = self.options.acceleration_limit
        self._limiter = (None if limit is None else
                         AccelerationLimiter(limit, 1.0 / self.rate_hz, self.solver.q_lower, self.solver.q_upper))  # fmt: skip
        n = len(kinematics.joint_names)
        self._zeros = np.zeros(n)
        self._q: np.ndarray = np.zeros(n)
        self._gripper = 0.0
        self._T_task_base: np.ndarray | None = None
        self._T_base_task_cached = np.eye(4)
        #: the solver's result of the last tracking step (None after reset / while holding)
        self.last_result: IKResult | None = None

    def _T_base_task(self, T_task_base: np.ndarray) -> np.ndarray:
        """``inv(T_task_base)``, recomputed only when the base pose changes (fixed bases: never)."""
        if self._T_task_base is None or not np.array_equal(T_task_base, self._T_task_base):
            self._T_task_base = np.array(T_task_base, dtype=np.float64)
            self._T_base_task_cached = geo.invert_transform(self._T_task_base)
        return self._T_base_task_cached

    def reset(self, state: RobotState) -> None:
        self._q = np.clip(np.asarray(state.q, dtype=np.float64), self.solver.q_lower, self.solver.q_upper)
        self._gripper = float(np.clip(state.gripper_width, *self.gripper_range))
        self.last_result = None
        if self._limiter is not None:
            self._limiter.reset(self._q)

    def step(self, state: RobotState, odometry: OdometryReading, preview: PreviewTargets | None) -> JointCommand:
        if preview is None or not odometry.valid:
            self.last_result = None
            if self._limiter is not None:
                self._limiter.reset(self._q)
            return JointCommand(state.t, self._q.copy(), self._zeros.copy(), self._zeros.copy(), self._gripper, hold=True)
        T_base_target = self._T_base_task(odometry.T_task_base) @ preview.T_task_tcp[0]
        if self.options.max_tcp_error_m is not None:
            T_base_target = geo.clamp_pose_towards(
                state.T_base_tcp, T_base_target, self.options.max_tcp_error_m, self.options.max_tcp_error_rad
            )
        result = self.solver.solve(self._q, T_base_target, max_delta=self._max_delta)
        q = result.q
        if self._limiter is not None:
            q = self._limiter.step(q)
        velocity = (q - self._q) * self.rate_hz
        self._q = q
        self._gripper = float(np.clip(preview.gripper_width[0], *self.gripper_range))
        self.last_result = result
        return JointCommand(state.t, q.copy(), velocity, self._zeros.copy(), self._gripper)


def build_ik_controller(options: IKOptions, context) -> IKController:
    """Registry factory: the IK controller for ``context.embodiment`` (a :class:`KinematicArm`)."""
    embodiment = context.embodiment
    if not isinstance(embodiment, KinematicArm):
        raise CompatibilityError(
            f"controller 'ik' needs an embodiment that provides a pinocchio model (embodiments.ur5e.ik.kinematics."
            f"KinematicArm); embodiment {embodiment.name!r} ({type(embodiment).__name__}) does not: implement "
            "arm_kinematics() or run it with its own default_controller"
        )
    return IKController(embodiment.arm_kinematics(), options, embodiment.gripper_range)
