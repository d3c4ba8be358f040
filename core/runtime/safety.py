"""The safety layer between the trajectory buffer and the controller.

Input checks at every controller step, in order (each intervention is logged once, with its
reason, when it starts and when it ends):

* **NaN/Inf rejection**: a non-finite joint state or target -> hold;
* **stale odometry**: an invalid pose, or one older than ``max_odometry_age_s`` -> hold until a
  fresh valid pose arrives (the controller never sees a stale pose);
* **odometry jump**: the base pose moving more than ``max_odometry_jump_m`` /
  ``max_odometry_jump_rad`` between two controller steps (a tracker relocalising) -> hold for
  ``odometry_settle_s``, then track with the new estimate;
* **policy watchdog**: no new trajectory for ``policy_timeout_s`` -> hold the last safe pose
  until the policy produces again;
* **start gating**: tracking starts only once the TCP is within ``start_gate_position_m`` and
  ``start_gate_angle_rad`` of the first target; until then the robot holds;
* **target jump**: the target moving more than ``max_target_jump_m`` between two controller
  steps latches an emergency hold for the rest of the episode;
* **relative-target clipping**: each axis of the target position relative to the TCP (task
  frame) is clipped to ``max_relative_target_m`` (the preview is clipped, not refused).

Output limits on every command (:meth:`SafetyLayer.limit`): joint targets clipped to the joint
limits, their change per step to the joint velocity limits (the ARX5 hardware limits come from
the embodiment), the gripper width to its range and its speed to the embodiment's gripper
speed limit; a non-finite command becomes a hold. Torque limits live in each embodiment's
actuator, at the physics rate.

A hold command keeps the joint positions of the moment the hold began, zero velocity and
feed-forward torque, and the current gripper width. Thresholds are set per run in the config's
``[safety]`` section, on top of the embodiment's :meth:`~core.interfaces.Embodiment.safety_overrides`.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from core import geometry as geo
from core.interfaces.embodiment import Embodiment
from core.values import JointCommand, OdometryReading, PreviewTargets, RobotState


class SafetyConfig(BaseModel):
    """Thresholds of the safety layer (units in the names)."""

    model_config = ConfigDict(extra="forbid")
    max_odometry_age_s: float = Field(0.3, gt=0, description="older poses are stale (ARKit latency is ~0.14 s)")
    max_odometry_jump_m: float = Field(0.05, gt=0, description="base-pose step between controller ticks [m]")
    max_odometry_jump_rad: float = Field(0.2, gt=0, description="base-orientation step between controller ticks [rad]")
    odometry_settle_s: float = Field(0.5, ge=0, description="hold this long after an odometry jump [s]")
    policy_timeout_s: float = Field(1.0, gt=0, description="hold when no trajectory arrived for this long")
    start_gate: bool = Field(True, description="hold until the TCP is near the first target")
    start_gate_position_m: float = Field(0.1, gt=0)
    start_gate_angle_rad: float = Field(0.5, gt=0)
    max_target_jump_m: float = Field(0.5, gt=0, description="target step between controller ticks that latches a hold")
    max_relative_target_m: tuple[float, float, float] = Field(
        (0.5, 0.5, 0.5), description="per-axis clip of target minus TCP position, task frame [m]"
    )
    control_period_s: float = Field(0.02, gt=0, description="controller period used for the velocity limits [s]")


@dataclass(frozen=True)
class SafetyDecision:
    """``hold``: send a hold command; ``preview``: the (clipped) targets to track otherwise."""

    hold: bool
    reason: str = ""
    intervention: bool = False
    preview: PreviewTargets | None = None


class SafetyLayer:
    """Stateful checks over one episode. See the module docstring."""

    def __init__(self, config: SafetyConfig, embodiment: Embodiment) -> None:
        self.config = config
        self.embodiment = embodiment
        self.lower, self.upper = embodiment.joint_limits()
        self.velocity_limits = embodiment.joint_velocity_limits()
        self.gripper_speed = embodiment.gripper_max_speed
        self.reset()

    def reset(self) -> None:
        self.started = not self.config.start_gate
        self.latched_reason = ""
        self.holding_reason = ""
        self.last_trajectory_time: float | None = None
        self._hold_q: np.ndarray | None = None
        self._last_target: np.ndarray | None = None
        self._last_command: JointCommand | None = None
        self._last_odometry: np.ndarray | None = None
        self._settle_until = -np.inf
        self.clip_count = 0

    def trajectory_received(self, t: float) -> None:
        """The runtime calls this when a new trajectory is merged (feeds the watchdog)."""
        self.last_trajectory_time = t

    def _decide(self, reason: str) -> SafetyDecision:
        """Hold for ``reason``; it counts as an intervention only when the reason changes."""
        changed = reason != self.holding_reason
        self.holding_reason = reason
        return SafetyDecision(hold=True, reason=reason, intervention=changed)

    def check(self, state: RobotState, odometry: OdometryReading, preview: PreviewTargets | None) -> SafetyDecision:
        cfg = self.config
        if self.latched_reason:
            return self._decide(self.latched_reason)
        if not (np.all(np.isfinite(state.q)) and np.all(np.isfinite(state.qd))):
            return self._decide("non-finite joint state")
        if not odometry.valid:
            return self._decide(f"odometry invalid: {odometry.reason or 'no pose yet'}")
        if odometry.age > cfg.max_odometry_age_s:
            return self._decide(f"stale odometry: age {odometry.age:.3f} s > max_odometry_age_s {cfg.max_odometry_age_s} s")
        jump = self._odometry_jump(odometry.T_task_base)
        if jump:
            self._settle_until = state.t + cfg.odometry_settle_s
            return SafetyDecision(hold=True, reason=jump, intervention=True)
        if state.t < self._settle_until:
            return self._decide(self.holding_reason or "settling after an odometry jump")
        if preview is None:
            return self._resume(None)
        if self.last_trajectory_time is not None and state.t - self.last_trajectory_time > cfg.policy_timeout_s:
            return self._decide(
                f"policy watchdog: no trajectory for {state.t - self.last_trajectory_time:.2f} s "
                f"(> policy_timeout_s {cfg.policy_timeout_s} s)"
            )
        if not (np.all(np.isfinite(preview.T_task_tcp)) and np.all(np.isfinite(preview.gripper_width))):
            return self._decide("non-finite target")
        target = preview.T_task_tcp[0]
        if self._last_target is not None:
            jump = float(np.linalg.norm(target[:3, 3] - self._last_target[:3, 3]))
            if jump > cfg.max_target_jump_m:
                self.latched_reason = (
                    f"target jumped {jump:.3f} m in one controller step (> max_target_jump_m "
                    f"{cfg.max_target_jump_m} m): emergency hold"
                )
                return self._decide(self.latched_reason)
        self._last_target = target
        T_task_tcp = odometry.T_task_base @ state.T_base_tcp
        if not self.started:
            dp = float(np.linalg.norm(T_task_tcp[:3, 3] - target[:3, 3]))
            da = float(geo.geodesic_angle(T_task_tcp[:3, :3], target[:3, :3]))
            if dp > cfg.start_gate_position_m or da > cfg.start_gate_angle_rad:
                return self._decide(
                    f"start gate: TCP is {dp:.3f} m / {da:.3f} rad from the first target "
                    f"(limits {cfg.start_gate_position_m} m / {cfg.start_gate_angle_rad} rad)"
                )
            self.started = True
        return self._resume(self._clip_relative(preview, T_task_tcp[:3, 3]))

    def _odometry_jump(self, T_task_base: np.ndarray) -> str:
        last, self._last_odometry = self._last_odometry, T_task_base
        if last is None:
            return ""
        dp = float(np.linalg.norm(T_task_base[:3, 3] - last[:3, 3]))
        da = float(geo.geodesic_angle(T_task_base[:3, :3], last[:3, :3]))
        if dp > self.config.max_odometry_jump_m or da > self.config.max_odometry_jump_rad:
            self.holding_reason = f"odometry jumped {dp:.3f} m / {da:.3f} rad in one controller step"
            return self.holding_reason
        return ""

    def _resume(self, preview: PreviewTargets | None) -> SafetyDecision:
        changed = bool(self.holding_reason)
        reason = f"resumed after: {self.holding_reason}" if changed else ""
        self.holding_reason = ""
        self._hold_q = None
        return SafetyDecision(hold=False, reason=reason, intervention=changed, preview=preview)

    def _clip_relative(self, preview: PreviewTargets, p_tcp: np.ndarray) -> PreviewTargets:
        limit = np.asarray(self.config.max_relative_target_m)
        rel = preview.T_task_tcp[:, :3, 3] - p_tcp
        clipped = np.clip(rel, -limit, limit)
        if np.array_equal(clipped, rel):
            return preview
        self.clip_count += 1
        T = preview.T_task_tcp.copy()
        T[:, :3, 3] = p_tcp + clipped
        return replace(preview, T_task_tcp=T)

    def hold_command(self, state: RobotState) -> JointCommand:
        if self._hold_q is None:
            if np.all(np.isfinite(state.q)):
                q = state.q
            elif self._last_command is not None:
                q = self._last_command.position
            else:
                q = self.embodiment.default_joint_positions()
            self._hold_q = np.clip(np.asarray(q, dtype=float), self.lower, self.upper)
        n = self.embodiment.num_joints
        width = state.gripper_width if np.isfinite(state.gripper_width) else self.embodiment.gripper_range[1]
        command = JointCommand(state.t, self._hold_q.copy(), np.zeros(n), np.zeros(n), float(width), hold=True)
        self._last_command = command
        return command

    def limit(self, command: JointCommand, state: RobotState) -> JointCommand:
        """Clip to joint position/velocity and gripper limits; a non-finite command becomes a hold."""
        finite = all(np.all(np.isfinite(a)) for a in (command.position, command.velocity, command.torque))
        if not (finite and np.isfinite(command.gripper_width)):
            self.holding_reason = "non-finite command from the controller"
            return self.hold_command(state)
        previous = self._last_command
        q_prev = previous.position if previous is not None else state.q
        w_prev = previous.gripper_width if previous is not None else state.gripper_width
        dt = self.config.control_period_s
        step = self.velocity_limits * dt
        q = np.clip(np.clip(command.position, q_prev - step, q_prev + step), self.lower, self.upper)
        lo, hi = self.embodiment.gripper_range
        dw = self.gripper_speed * dt
        width = float(np.clip(np.clip(command.gripper_width, w_prev - dw, w_prev + dw), lo, hi))
        limited = JointCommand(command.t, q, command.velocity, command.torque, width, command.hold)
        self._last_command = limited
        return limited
