"""Torque-level PD of the Go2 + ARX5 at the physics rate (200 Hz), after the motor delay.

Every physics step, with the command in force (latched ``motor_delay_s`` earlier, see
:class:`core.sim.actuator.CommandDelay`)::

    tau = clip(kp * (q_target - q) + kd * (qd_target - qd) + tau_ff, -torque_clip, torque_clip)

written to the 18 torque motors (``data.ctrl``, same order as the joints), and the gripper
width to the ``gripper`` actuator. ``kp``, ``kd``, ``torque_clip`` are ``(18,)`` arrays in the
controller joint order.
"""

from __future__ import annotations

import mujoco
import numpy as np

from core.interfaces.embodiment import Embodiment
from core.sim.actuator import JointActuator


class Go2Arx5Actuator(JointActuator):
    """PD + feed-forward torque per joint (see the module docstring)."""

    def __init__(
        self,
        embodiment: Embodiment,
        model: mujoco.MjModel,
        data: mujoco.MjData,
        *,
        kp: np.ndarray,
        kd: np.ndarray,
        torque_clip: np.ndarray,
        motor_delay_s: float,
    ) -> None:
        super().__init__(embodiment, model, data, motor_delay_s)
        self.kp = np.asarray(kp, float).copy()
        self.kd = np.asarray(kd, float).copy()
        self.torque_clip = np.asarray(torque_clip, float).copy()
        self.ctrl_adr = np.array([model.actuator(n).id for n in embodiment.joint_names], dtype=np.int64)
        self.last_torque = np.zeros(embodiment.num_joints)  #: torques written by the last apply [N m]

    def apply(self) -> None:
        cmd = self.command
        q = self.data.qpos[self.qpos_adr]
        qd = self.data.qvel[self.dof_adr]
        tau = self.kp * (cmd.position - q) + self.kd * (cmd.velocity - qd) + cmd.torque
        np.clip(tau, -self.torque_clip, self.torque_clip, out=tau)
        self.data.ctrl[self.ctrl_adr] = tau
        self.last_torque = tau
        self.apply_gripper()
