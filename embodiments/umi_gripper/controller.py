"""``pose_servo``: the hand-held gripper's controller.

The task-frame target at ``now + lead_s`` is put into the base frame with the odometry pose,
``T_base_tcp = inv(T_task_base) @ T_task_tcp``, and sent as the pose coordinates. Without a
trajectory it holds the current pose.
"""

from __future__ import annotations

import numpy as np

from core import geometry as geo
from core.interfaces.controller import Controller
from core.values import JointCommand, OdometryReading, PreviewTargets, RobotState
from embodiments.umi_gripper.config import PoseServoOptions
from embodiments.umi_gripper.embodiment import pose_to_q


class PoseServo(Controller):
    def __init__(self, options: PoseServoOptions | None = None, context: object = None) -> None:
        self.options = options or PoseServoOptions()
        self.rate_hz = self.options.rate_hz
        self.preview_offsets = np.array([self.options.lead_s])
        self._hold: JointCommand | None = None

    def reset(self, state: RobotState) -> None:
        self._hold = JointCommand(state.t, state.q.copy(), np.zeros(7), np.zeros(7), state.gripper_width, hold=True)

    def step(self, state: RobotState, odometry: OdometryReading, preview: PreviewTargets | None) -> JointCommand:
        if preview is None:
            assert self._hold is not None, "reset() first"
            return self._hold
        T_base_tcp = geo.relative_transform(odometry.T_task_base, preview.T_task_tcp[0])
        return JointCommand(state.t, pose_to_q(T_base_tcp), np.zeros(7), np.zeros(7), float(preview.gripper_width[0]))
