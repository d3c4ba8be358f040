"""The shared base of MuJoCo actuators: joint addressing, state readout, resets, motor delay.

Embodiments subclass :class:`JointActuator` and implement :meth:`JointActuator.apply`; the
base class resolves joint addresses once (no name lookups on the physics hot path), reads
:class:`~core.values.RobotState` (joint positions/velocities/torques, TCP in the base frame,
and for a free-floating base: gravity, angular/linear velocity in the base frame and height),
and handles the gripper actuator ``gripper`` when the model has one.

Motor-execution delay (facts: 20 ms on the Go2) is modelled by :class:`CommandDelay`: a
command latched at time ``t`` takes effect at ``t + delay``.
"""

from __future__ import annotations

from collections import deque

import mujoco
import numpy as np

from core import geometry as geo
from core.interfaces.embodiment import Embodiment, SimActuator
from core.values import JointCommand, RobotState


class CommandDelay:
    """FIFO that releases commands ``delay_s`` after they were latched (on the sim clock)."""

    def __init__(self, delay_s: float) -> None:
        self.delay_s = float(delay_s)
        self._queue: deque[JointCommand] = deque()
        self.active: JointCommand | None = None

    def reset(self, command: JointCommand) -> None:
        self._queue.clear()
        self.active = command

    def push(self, command: JointCommand) -> None:
        self._queue.append(command)

    def release(self, now: float) -> JointCommand:
        """The command in force at ``now`` (the newest one whose latch time + delay <= now)."""
        while self._queue and self._queue[0].t + self.delay_s <= now + 1e-9:
            self.active = self._queue.popleft()
        assert self.active is not None, "CommandDelay.reset must be called first"
        return self.active


class MujocoActuator(SimActuator):
    """What every MuJoCo actuator shares: the command latch with its delay, the gripper, and the
    base and TCP poses. Subclasses say what the "joints" are (:class:`JointActuator`: MuJoCo
    joints; a floating gripper: its pose coordinates) and implement the rest of
    :class:`~core.interfaces.embodiment.SimActuator`.
    """

    def __init__(
        self, embodiment: Embodiment, model: mujoco.MjModel, data: mujoco.MjData, motor_delay_s: float = 0.0
    ) -> None:
        self.embodiment = embodiment
        self.model = model
        self.data = data
        self.base_id = model.body(embodiment.base_body).id
        self.tcp_id = model.site(embodiment.tcp_site).id
        self.gripper_ctrl = _actuator_id(model, "gripper")
        self.finger_qpos = np.array(
            [model.joint(n).qposadr[0] for n in ("finger_left", "finger_right") if _joint_id(model, n) >= 0],
            dtype=np.int64,
        )
        self.delay = CommandDelay(motor_delay_s)

    # --- commands -----------------------------------------------------------------------

    @property
    def command(self) -> JointCommand:
        return self.delay.release(self.data.time)

    def reset(self, q: np.ndarray, gripper_width: float) -> None:
        n = self.embodiment.num_joints
        self.delay.reset(JointCommand(self.data.time, np.asarray(q, float), np.zeros(n), np.zeros(n), gripper_width))

    def set_command(self, command: JointCommand) -> None:
        self.delay.push(command)

    def apply_gripper(self) -> None:
        if self.gripper_ctrl >= 0:
            lo, hi = self.embodiment.gripper_range
            self.data.ctrl[self.gripper_ctrl] = np.clip(self.command.gripper_width, lo, hi)

    # --- state --------------------------------------------------------------------------

    def gripper_width(self) -> float:
        return float(self.data.qpos[self.finger_qpos].sum()) if self.finger_qpos.size else 0.0

    def T_world_base(self) -> np.ndarray:
        return geo.make_transform(self.data.xmat[self.base_id].reshape(3, 3), self.data.xpos[self.base_id])

    def T_world_tcp(self) -> np.ndarray:
        return geo.make_transform(self.data.site_xmat[self.tcp_id].reshape(3, 3), self.data.site_xpos[self.tcp_id])


class JointActuator(MujocoActuator):
    """Base class: ``embodiment.joint_names`` are MuJoCo joint names (1-DoF each).

    Subclasses implement :meth:`apply` and may use ``self.command`` (the command in force
    after the delay), ``self.qpos_adr``/``self.dof_adr`` ``(n,)`` index arrays and
    ``self.gripper_ctrl`` (actuator index of ``gripper`` or -1).
    """

    def __init__(
        self, embodiment: Embodiment, model: mujoco.MjModel, data: mujoco.MjData, motor_delay_s: float = 0.0
    ) -> None:
        super().__init__(embodiment, model, data, motor_delay_s)
        joints = [model.joint(name) for name in embodiment.joint_names]
        self.qpos_adr = np.array([j.qposadr[0] for j in joints], dtype=np.int64)
        self.dof_adr = np.array([j.dofadr[0] for j in joints], dtype=np.int64)
        base_jnt = model.body_jntadr[self.base_id]
        self.free_base = base_jnt >= 0 and model.jnt_type[base_jnt] == mujoco.mjtJoint.mjJNT_FREE
        self.base_qpos = int(model.jnt_qposadr[base_jnt]) if self.free_base else -1
        self.base_dof = int(model.jnt_dofadr[base_jnt]) if self.free_base else -1

    def read_state(self, t: float) -> RobotState:
        d = self.data
        T_wb = self.T_world_base()
        R_wb = T_wb[:3, :3]
        extras = {}
        if self.free_base:
            v = d.qvel[self.base_dof : self.base_dof + 6]  # world linear, body-local angular
            extras = dict(
                gravity_base=R_wb.T @ np.array([0.0, 0.0, -1.0]),
                angvel_base=v[3:6].copy(),
                linvel_base=R_wb.T @ v[0:3],
                base_height=float(T_wb[2, 3]),
            )
        return RobotState(
            t=t,
            q=d.qpos[self.qpos_adr].copy(),
            qd=d.qvel[self.dof_adr].copy(),
            tau=d.qfrc_actuator[self.dof_adr].copy(),
            T_base_tcp=geo.relative_transform(T_wb, self.T_world_tcp()),
            gripper_width=self.gripper_width(),
            **extras,
        )

    def set_joint_positions(self, q: np.ndarray, gripper_width: float) -> None:
        d = self.data
        d.qpos[self.qpos_adr] = q
        d.qvel[self.dof_adr] = 0.0
        if self.finger_qpos.size:
            d.qpos[self.finger_qpos] = gripper_width / 2.0
        mujoco.mj_forward(self.model, d)

    def set_base_pose(self, T_world_base: np.ndarray) -> None:
        """Teleport a free-floating base (episode reset only)."""
        if not self.free_base:
            return
        p, q = geo.transform_to_pose(T_world_base)
        self.data.qpos[self.base_qpos : self.base_qpos + 3] = p
        self.data.qpos[self.base_qpos + 3 : self.base_qpos + 7] = q
        self.data.qvel[self.base_dof : self.base_dof + 6] = 0.0
        mujoco.mj_forward(self.model, self.data)


def _actuator_id(model: mujoco.MjModel, name: str) -> int:
    return mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, name)


def _joint_id(model: mujoco.MjModel, name: str) -> int:
    return mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)
