"""A hand holding the UMI gripper: a Cartesian impedance on the free gripper body.

Every physics step the wrench at the TCP is

    F = K_p (p_target - p_tcp) - D_p v_tcp + m g            (clipped to ``max_force``)
    tau = K_r rotvec(R_target R_tcp^T) - D_r omega           (clipped to ``max_torque``)

applied through ``xfrc_applied`` at the body's centre of mass (the moment of ``F`` about it is
added), with gravity compensation for the whole gripper. Targets are the command's pose
coordinates in the fixed base frame (see :mod:`embodiments.umi_gripper.embodiment`).
"""

from __future__ import annotations

import mujoco
import numpy as np

from core import geometry as geo
from core.sim.actuator import MujocoActuator
from core.values import JointCommand, RobotState
from embodiments.umi_gripper.embodiment import UmiGripper, pose_to_q, q_to_pose


class HandActuator(MujocoActuator):
    """See the module docstring. Joints are virtual: the pose is read from the free body."""

    def __init__(self, embodiment: UmiGripper, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        super().__init__(embodiment, model, data)
        self.options = embodiment.options
        self.body_id = self.base_id  # the wrench acts on the hand, which carries the gripper
        joint = model.joint("umi_hand_free")
        self.free_qpos, self.free_dof = int(joint.qposadr[0]), int(joint.dofadr[0])
        self.mass = float(model.body_subtreemass[self.base_id])
        self.gravity = model.opt.gravity.copy()
        # the fixed base frame: where the hand starts (qpos0 holds the placement)
        p0, q0 = model.qpos0[self.free_qpos : self.free_qpos + 3], model.qpos0[self.free_qpos + 3 : self.free_qpos + 7]
        self._T_world_base = geo.pose_to_transform(p0, q0)
        self._target_of: JointCommand | None = None
        self._T_target = self._T_world_base

    def T_world_base(self) -> np.ndarray:
        return self._T_world_base

    def read_state(self, t: float) -> RobotState:
        T_base_tcp = geo.relative_transform(self._T_world_base, self.T_world_tcp())
        q = pose_to_q(T_base_tcp)
        v = self.data.qvel[self.free_dof : self.free_dof + 6]
        return RobotState(
            t=t, q=q, qd=np.concatenate([v, [0.0]]), tau=np.zeros(7), T_base_tcp=T_base_tcp,
            gripper_width=self.gripper_width(),
        )

    def set_joint_positions(self, q: np.ndarray, gripper_width: float) -> None:
        """Teleport the TCP to pose ``q`` in the base frame."""
        T_world_tcp = self._T_world_base @ q_to_pose(np.asarray(q, float))
        # the free body's frame coincides with the TCP (the gripper is added at identity)
        p, quat = geo.transform_to_pose(T_world_tcp)
        self.data.qpos[self.free_qpos : self.free_qpos + 3] = p
        self.data.qpos[self.free_qpos + 3 : self.free_qpos + 7] = quat
        self.data.qvel[self.free_dof : self.free_dof + 6] = 0.0
        self.data.qpos[self.finger_qpos] = gripper_width / 2.0
        mujoco.mj_forward(self.model, self.data)

    def apply(self) -> None:
        o = self.options
        d = self.data
        cmd: JointCommand = self.command
        if cmd is not self._target_of:  # the target pose changes at the control rate, not per step
            self._target_of = cmd
            self._T_target = self._T_world_base @ q_to_pose(cmd.position)
        T_target = self._T_target
        p_tcp = d.site_xpos[self.tcp_id]
        R_tcp = d.site_xmat[self.tcp_id].reshape(3, 3)
        v = d.qvel[self.free_dof : self.free_dof + 3]  # world-frame linear velocity of the free body
        w_local = d.qvel[self.free_dof + 3 : self.free_dof + 6]
        R_body = d.xmat[self.base_id].reshape(3, 3)
        omega = R_body @ w_local  # world frame
        r = p_tcp - d.xpos[self.base_id]
        v_tcp = v + np.cross(omega, r)
        force = o.position_stiffness * (T_target[:3, 3] - p_tcp) - o.position_damping * v_tcp
        norm = np.linalg.norm(force)
        if norm > o.max_force:
            force *= o.max_force / norm
        force = force - self.mass * self.gravity
        err = geo.matrix_to_rotvec(T_target[:3, :3] @ R_tcp.T)
        torque = o.rotation_stiffness * err - o.rotation_damping * omega
        tnorm = np.linalg.norm(torque)
        if tnorm > o.max_torque:
            torque *= o.max_torque / tnorm
        com = d.xipos[self.body_id]
        torque = torque + np.cross(p_tcp - com, force + self.mass * self.gravity)  # tracking force acts at the TCP
        torque = torque + np.cross(d.subtree_com[self.base_id] - com, -self.mass * self.gravity)  # gravity at the CoM
        d.xfrc_applied[self.body_id, :3] = force
        d.xfrc_applied[self.body_id, 3:] = torque
        self.apply_gripper()
