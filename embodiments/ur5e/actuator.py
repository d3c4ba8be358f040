"""Position-servo actuation of the UR5e in MuJoCo.

Every physics step :meth:`UR5eActuator.apply` writes, for each arm joint, the control of its
position actuator (``kp (ctrl - q) - kv qd``, see :mod:`embodiments.ur5e.mjcf`)::

    ctrl = clip(q*, limits) + (kv / kp) clip(qd*, +-velocity limit) + tau_ff / kp

so the servo force is ``kp (q* - q) + kv (qd* - qd) + tau_ff``, clipped to the effort limit by
MuJoCo: the command's velocity and torque act as feed-forward through the one actuator. The
gripper actuator gets the commanded width. The command in force is the one latched
``motor_delay_s`` earlier (:class:`core.sim.actuator.CommandDelay`).
"""

from __future__ import annotations

import mujoco
import numpy as np

from core.interfaces.embodiment import Embodiment
from core.sim.actuator import JointActuator
from embodiments.ur5e import description as ur


class UR5eActuator(JointActuator):
    """Writes joint position targets (with velocity/torque feed-forward) and the gripper width."""

    def __init__(
        self, embodiment: Embodiment, model: mujoco.MjModel, data: mujoco.MjData, motor_delay_s: float = 0.0
    ) -> None:
        super().__init__(embodiment, model, data, motor_delay_s)
        self.arm_ctrl = np.array([model.actuator(name).id for name in embodiment.joint_names], dtype=np.int64)
        kp = model.actuator_gainprm[self.arm_ctrl, 0]
        self._kv_over_kp = -model.actuator_biasprm[self.arm_ctrl, 2] / kp
        self._inv_kp = 1.0 / kp
        self._lower, self._upper = embodiment.joint_limits()
        self._vmax = ur.VELOCITY_LIMIT

    def apply(self) -> None:
        cmd = self.command
        q = np.clip(cmd.position, self._lower, self._upper)
        qd = np.clip(cmd.velocity, -self._vmax, self._vmax)
        self.data.ctrl[self.arm_ctrl] = q + self._kv_over_kp * qd + self._inv_kp * cmd.torque
        self.apply_gripper()
