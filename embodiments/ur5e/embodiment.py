"""The ``ur5e`` embodiment: a table-mounted UR5e carrying the UMI gripper.

Frames: ``base`` is DH frame 0 (origin on the shoulder-pan axis in the mounting plane, z up;
the arm's "front", where the home pose puts the TCP, is +x); ``tcp`` is the UMI TCP
``T_FLANGE_TCP`` (0.205 m along the tool axis) beyond the flange; the wrist camera is the
shared UMI camera, so ``T_camera_tcp`` is :data:`embodiments.umi_gripper.geometry.T_CAMERA_TCP`.
Joints: ``shoulder_pan, shoulder_lift, elbow, wrist_1, wrist_2, wrist_3``, +-2 pi rad, pi rad/s.
"""

from __future__ import annotations

import mujoco
import numpy as np

from core.capabilities import Capability
from core.errors import ConfigError
from core.interfaces.embodiment import Embodiment
from embodiments.umi_gripper.geometry import GRIPPER_MAX_WIDTH, T_CAMERA_TCP
from embodiments.ur5e import description as ur
from embodiments.ur5e.actuator import UR5eActuator
from embodiments.ur5e.config import UR5eOptions
from embodiments.ur5e.ik.kinematics import ArmKinematics, KinematicArm
from embodiments.ur5e.mjcf import build_spec
from embodiments.ur5e.pinocchio_model import TCP_FRAME, build_model


class UR5e(Embodiment, KinematicArm):
    """UR5e + UMI gripper. ``UR5e(options, context)`` is the registry factory (context unused)."""

    name = "ur5e"
    capabilities = frozenset({Capability.FIXED_BASE, Capability.GRIPPER, Capability.WRIST_CAMERA})
    joint_names = ur.JOINT_NAMES
    base_body = "base"
    tcp_site = "tcp"
    wrist_camera = "wrist_camera"
    gripper_range = (0.0, GRIPPER_MAX_WIDTH)
    default_controller = "ik"
    T_camera_tcp = T_CAMERA_TCP

    def __init__(self, options: UR5eOptions | None = None, context=None) -> None:
        self.options = options or UR5eOptions()
        self._home = ur.HOME_Q.copy() if self.options.home is None else np.array(self.options.home, dtype=np.float64)
        lo, hi = self.joint_limits()
        if np.any(self._home < lo) or np.any(self._home > hi):
            raise ConfigError(f"ur5e home {self._home.tolist()} lies outside the joint limits +-{ur.JOINT_RANGE:.4f} rad")
        self._kinematics: ArmKinematics | None = None

    def build_spec(self) -> mujoco.MjSpec:
        return build_spec(gravity_compensation=self.options.gravity_compensation)

    def default_joint_positions(self) -> np.ndarray:
        return self._home.copy()

    def joint_limits(self) -> tuple[np.ndarray, np.ndarray]:
        return ur.Q_LOWER.copy(), ur.Q_UPPER.copy()

    def joint_velocity_limits(self) -> np.ndarray:
        return ur.VELOCITY_LIMIT.copy()

    def make_actuator(self, model: mujoco.MjModel, data: mujoco.MjData) -> UR5eActuator:
        return UR5eActuator(self, model, data, motor_delay_s=self.options.motor_delay_s)

    def arm_kinematics(self) -> ArmKinematics:
        """The pinocchio model (built once per instance; treat it as read-only)."""
        if self._kinematics is None:
            self._kinematics = ArmKinematics(build_model(), TCP_FRAME, self.joint_names)
        return self._kinematics
