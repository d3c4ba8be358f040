"""The safety layer between the trajectory buffer and the controller.

Checks, in order, at every controller step (each intervention is logged with its reason):

* **NaN/Inf rejection**: a non-finite target or joint state -> hold;
* **stale odometry**: an invalid pose or one older than ``max_odometry_age_s`` -> hold until
  a fresh valid pose arrives (the controller never sees a stale pose);
* **start gating**: tracking starts only once the TCP is within ``start_gate_position_m`` and
  ``start_gate_angle_rad`` of the first target; until then the robot holds;
* **target jump**: the target moving more than ``max_target_jump_m`` between two controller
  steps latches an emergency hold for the rest of the episode;
* on the command: joint targets clipped to the joint limits and their change per step to the
  joint velocity limits (``limit``); a non-finite command becomes a hold.

A hold command keeps the joint positions of the moment the hold began, zero velocity and
feed-forward torque, and the current gripper width.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from core import geometry as geo
from core.interfaces.embodiment import Embodiment
from core.values import JointCommand, OdometryReading, PreviewTargets, RobotState


class SafetyConfig(BaseModel):
    """Thresholds of the safety layer (units in the names)."""

    model_config = ConfigDict(extra="forbid")
    max_odometry_age_s: float = Field(0.3, gt=0, description="older poses are stale (ARKit latency is ~0.14 s)")
    start_gate: bool = Field(True, description="hold until the TCP is near the first target")
    start_gate_position_m: float = Field(0.1, gt=0)
    start_gate_angle_rad: float = Field(0.5, gt=0)
    max_target_jump_m: float = Field(0.5, gt=0, description="target step between controller ticks that latches a hold")
    control_period_s: float = Field(0.02, gt=0, description="controller period used for the velocity limit")


@dataclass(frozen=True)
class SafetyDecision:
    hold: bool
    reason: str = ""
    intervention: bool = False


class SafetyLayer:
    """Stateful checks over one episode. See the module docstring."""

    def __init__(self, config: SafetyConfig, embodiment: Embodiment) -> None:
        self.config = config
        self.embodiment = embodiment
        self.lower, self.upper = embodiment.joint_limits()
        self.velocity_limits = embodiment.joint_velocity_limits()
        self.reset()

    def reset(self) -> None:
        self.started = not self.config.start_gate
        self.latched_reason = ""
        self.holding_reason = ""
        self._hold_q: np.ndarray | None = None
        self._last_target: np.ndarray | None = None
        self._last_command_q: np.ndarray | None = None

    def _decide(self, reason: str) -> SafetyDecision:
        """Hold for ``reason``; log only when the reason changes (no log flood)."""
        changed = reason != self.holding_reason
        self.holding_reason = reason
        return SafetyDecision(hold=True, reason=reason, intervention=changed)

    def check(self, state: RobotState, odometry: OdometryReading, preview: PreviewTargets | None) -> SafetyDecision:
        if self.latched_reason:
            return self._decide(self.latched_reason)
        if not (np.all(np.isfinite(state.q)) and np.all(np.isfinite(state.qd))):
            return self._decide("non-finite joint state")
        if not odometry.valid:
            return self._decide(f"odometry invalid: {odometry.reason or 'no pose yet'}")
        if odometry.age > self.config.max_odometry_age_s:
            return self._decide(
                f"stale odometry: age {odometry.age:.3f} s > max_odometry_age_s {self.config.max_odometry_age_s} s"
            )
        if preview is None:
            self._clear_hold()
            return SafetyDecision(hold=False)
        if not (np.all(np.isfinite(preview.T_task_tcp)) and np.all(np.isfinite(preview.gripper_width))):
            return self._decide("non-finite target")
        target = preview.T_task_tcp[0]
        if self._last_target is not None:
            jump = float(np.linalg.norm(target[:3, 3] - self._last_target[:3, 3]))
            if jump > self.config.max_target_jump_m:
                self.latched_reason = (
                    f"target jumped {jump:.3f} m in one controller step (> max_target_jump_m "
                    f"{self.config.max_target_jump_m} m): emergency hold"
                )
                return self._decide(self.latched_reason)
        self._last_target = target
        if not self.started:
            T_task_tcp = odometry.T_task_base @ state.T_base_tcp
            dp = float(np.linalg.norm(T_task_tcp[:3, 3] - target[:3, 3]))
            da = float(geo.geodesic_angle(T_task_tcp[:3, :3], target[:3, :3]))
            if dp > self.config.start_gate_position_m or da > self.config.start_gate_angle_rad:
                return self._decide(
                    f"start gate: TCP is {dp:.3f} m / {da:.3f} rad from the first target "
                    f"(limits {self.config.start_gate_position_m} m / {self.config.start_gate_angle_rad} rad)"
                )
            self.started = True
        changed = bool(self.holding_reason)
        reason = f"resumed after: {self.holding_reason}" if changed else ""
        self._clear_hold()
        return SafetyDecision(hold=False, reason=reason, intervention=changed)

    def _clear_hold(self) -> None:
        self.holding_reason = ""
        self._hold_q = None

    def hold_command(self, state: RobotState) -> JointCommand:
        if self._hold_q is None:
            q = state.q if np.all(np.isfinite(state.q)) else self._last_command_q
            self._hold_q = np.array(q if q is not None else self.embodiment.default_joint_positions(), dtype=float)
        n = self.embodiment.num_joints
        self._last_command_q = self._hold_q
        width = state.gripper_width if np.isfinite(state.gripper_width) else self.embodiment.gripper_range[1]
        return JointCommand(state.t, self._hold_q.copy(), np.zeros(n), np.zeros(n), float(width), hold=True)

    def limit(self, command: JointCommand, state: RobotState) -> JointCommand:
        """Clip to joint position and velocity limits; a non-finite command becomes a hold."""
        if not (np.all(np.isfinite(command.position)) and np.isfinite(command.gripper_width)):
            self.holding_reason = "non-finite command from the controller"
            return self.hold_command(state)
        q = np.clip(command.position, self.lower, self.upper)
        previous = self._last_command_q if self._last_command_q is not None else state.q
        step = self.velocity_limits * self.config.control_period_s
        q = np.clip(q, previous - step, previous + step)
        self._last_command_q = q
        lo, hi = self.embodiment.gripper_range
        return JointCommand(
            command.t, q, command.velocity, command.torque, float(np.clip(command.gripper_width, lo, hi)), command.hold
        )
