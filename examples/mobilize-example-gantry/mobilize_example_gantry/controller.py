"""``gantry_servo``: the target TCP position, in the gantry's base frame, minus the home offset.

Orientation is fixed (the gripper points down), so only the position is tracked.
"""

from __future__ import annotations

import numpy as np

from core import geometry as geo
from core.interfaces.controller import Controller
from core.values import JointCommand, OdometryReading, PreviewTargets, RobotState
from mobilize_example_gantry.config import GantryServoOptions


class GantryServo(Controller):
    def __init__(self, options: GantryServoOptions, context) -> None:
        self.rate_hz = options.rate_hz
        self.preview_offsets = np.array([0.0])
        self.embodiment = context.embodiment
        self._hold: JointCommand | None = None

    def reset(self, state: RobotState) -> None:
        self._hold = JointCommand(state.t, state.q.copy(), np.zeros(3), np.zeros(3), state.gripper_width, hold=True)

    def step(self, state: RobotState, odometry: OdometryReading, preview: PreviewTargets | None) -> JointCommand:
        if preview is None:
            return self._hold
        T_base_target = geo.relative_transform(odometry.T_task_base, preview.T_task_tcp[0])
        q = T_base_target[:3, 3] - self.embodiment.home_tcp()[:3, 3]
        lo, hi = self.embodiment.joint_limits()
        return JointCommand(state.t, np.clip(q, lo, hi), np.zeros(3), np.zeros(3), float(preview.gripper_width[0]))
