"""``N`` Go2 + ARX5 robots stepped together by ``mujoco.batch`` with their PD loop in numpy.

One :meth:`BatchedRobots.step` is one policy period: ``decimation`` physics steps of 5 ms. Before
each, the torque of every joint is computed for all robots at once (the same law as
:class:`embodiments.go2_arx5.actuator.Go2Arx5Actuator`, with per-robot gains)::

    tau = clip(kp * (q_target - q) - kd * qd, -torque_clip, torque_clip)

Motor delay: a target pushed at physics step ``i`` takes effect at step ``i + delay`` (20 ms =
4 steps by default, plus a per-command jitter for the controller-period randomisation); until
then the previous one applies, so with no jitter the action of the previous policy step is the
one applied, as on the robot. The last three targets are kept, enough for delays up to
``2 * decimation`` steps.

The batch is persistent and the last physics step of a period computes the position and
velocity stages of the new state, so every derived field read afterwards (body and site poses)
describes the current state; ``cfrc_ext`` is from the last step (see :mod:`.scene`).

The base pose (free-joint qpos) after every physics step goes into a ring buffer, from which
:meth:`BatchedRobots.delayed_base_pose` serves the odometry with a per-robot latency.
"""

from __future__ import annotations

import mujoco
import mujoco.batch
import numpy as np

from core import geometry as geo
from embodiments.go2_arx5.embodiment import Go2Arx5
from embodiments.go2_arx5.rl_wbc.training.scene import build_training_model

_HISTORY = 3  # delayed targets kept


class BatchedRobots:
    """See the module docstring. All arrays are ``(N, ...)`` numpy, controller joint order."""

    def __init__(
        self, embodiment: Go2Arx5, num_envs: int, *, decimation: int = 4, num_threads: int = 0,
        max_latency_steps: int = 0, gripper_width: float = 0.05,
    ) -> None:  # fmt: skip
        self.embodiment = embodiment
        self.model, self.index = build_training_model(embodiment)
        self.n = num_envs
        self.decimation = decimation
        self.dt = self.model.opt.timestep * decimation  #: policy period [s]
        self.batch = mujoco.batch.Batch(self.model, num_envs, nthread=num_threads, persistent=True)
        b = self.batch
        self.qpos, self.qvel, self.ctrl = b.bind("qpos"), b.bind("qvel"), b.bind("ctrl")
        self.xpos, self.xmat, self.cfrc_ext = b.bind("xpos"), b.bind("xmat"), b.bind("cfrc_ext")
        self.site_xpos, self.site_xmat = b.bind("site_xpos"), b.bind("site_xmat")
        self.q_default = embodiment.default_joint_positions()
        self.kp_nominal, self.kd_nominal = embodiment.kp.copy(), embodiment.kd.copy()
        self.kp = np.tile(self.kp_nominal, (num_envs, 1))  #: (N, 18) gains in force [N m/rad]
        self.kd = np.tile(self.kd_nominal, (num_envs, 1))  #: (N, 18) [N m s/rad]
        self.torque_clip = embodiment.torque_clip.copy()
        self.gripper_width = gripper_width
        self.targets = np.tile(self.q_default, (num_envs, _HISTORY, 1))  #: (N, 3, 18) oldest first
        self.active_at = np.full((num_envs, _HISTORY), -1, dtype=np.int64)  #: physics step each takes effect
        self.steps = np.zeros(num_envs, dtype=np.int64)  #: physics steps since the robot's reset
        self.tau_sq = np.zeros((num_envs, 18))  #: mean tau^2 over the last period [N^2 m^2]
        self.tau_abs = np.zeros((num_envs, 18))  #: mean |tau| over the last period [N m]
        self.mech_power = np.zeros(num_envs)  #: mean sum |tau qd| over the last period [W]
        self.history_len = max_latency_steps + 1
        self.base_history = np.zeros((num_envs, self.history_len, 7))
        self._rows = np.arange(num_envs)

    # --- episode ------------------------------------------------------------------------

    def reset(self, ids: np.ndarray, q: np.ndarray, T_world_base: np.ndarray) -> None:
        """Place robots ``ids`` at joint angles ``q`` ``(n, 18)`` and base poses ``(n, 4, 4)``, at rest."""
        ix = self.index
        p, quat = geo.transform_to_pose(T_world_base)
        self.qpos[ids, ix.base_qpos : ix.base_qpos + 3] = p
        self.qpos[ids, ix.base_qpos + 3 : ix.base_qpos + 7] = quat
        self.qpos[np.ix_(ids, ix.qpos_adr)] = q
        self.qpos[np.ix_(ids, ix.finger_qpos)] = self.gripper_width / 2.0
        self.qvel[ids] = 0.0
        self.ctrl[ids] = 0.0
        self.ctrl[ids, ix.gripper_ctrl] = self.gripper_width
        self.targets[ids] = q[:, None, :]
        self.active_at[ids] = -1
        self.steps[ids] = 0
        self.base_history[ids] = self.qpos[ids, None, ix.base_qpos : ix.base_qpos + 7]
        self.tau_sq[ids] = self.tau_abs[ids] = 0.0
        self.mech_power[ids] = 0.0
        self.batch.forward(ids, stage=mujoco.mjtStage.mjSTAGE_ACC)

    def push_targets(self, q_target: np.ndarray, delay_steps: np.ndarray | int) -> None:
        """Latch new PD targets ``(N, 18)``; each takes effect ``delay_steps`` physics steps from now."""
        self.targets[:, :-1] = self.targets[:, 1:]
        self.targets[:, -1] = q_target
        self.active_at[:, :-1] = self.active_at[:, 1:]
        self.active_at[:, -1] = self.steps + delay_steps

    # --- physics ------------------------------------------------------------------------

    def step(self) -> None:
        """One policy period of physics (see the module docstring)."""
        ix = self.index
        self.tau_sq[:] = 0.0
        self.tau_abs[:] = 0.0
        self.mech_power[:] = 0.0
        for sub in range(self.decimation):
            # newest target already in force (the oldest slot is always in force by construction)
            live = self.active_at <= self.steps[:, None]
            newest = _HISTORY - 1 - np.argmax(live[:, ::-1], axis=1)
            target = self.targets[self._rows, newest]
            q = self.qpos[:, ix.qpos_adr]
            qd = self.qvel[:, ix.dof_adr]
            tau = self.kp * (target - q) - self.kd * qd
            np.clip(tau, -self.torque_clip, self.torque_clip, out=tau)
            self.ctrl[:, ix.ctrl_adr] = tau
            self.tau_sq += tau * tau
            self.tau_abs += np.abs(tau)
            self.mech_power += np.abs(tau * qd).sum(axis=1)
            last = sub == self.decimation - 1
            self.batch.step(stage=mujoco.mjtStage.mjSTAGE_VEL if last else mujoco.mjtStage.mjSTAGE_NONE)
            self.steps += 1
            slot = self.steps % self.history_len
            self.base_history[self._rows, slot] = self.qpos[:, ix.base_qpos : ix.base_qpos + 7]
        self.tau_sq /= self.decimation
        self.tau_abs /= self.decimation
        self.mech_power /= self.decimation

    # --- state --------------------------------------------------------------------------

    @property
    def q(self) -> np.ndarray:
        return self.qpos[:, self.index.qpos_adr]

    @property
    def qd(self) -> np.ndarray:
        return self.qvel[:, self.index.dof_adr]

    def T_world_base(self) -> np.ndarray:
        b = self.index.base_body
        return geo.make_transform(self.xmat[:, b].reshape(-1, 3, 3), self.xpos[:, b])

    def T_world_tcp(self) -> np.ndarray:
        s = self.index.tcp_site
        return geo.make_transform(self.site_xmat[:, s].reshape(-1, 3, 3), self.site_xpos[:, s])

    def angvel_base(self) -> np.ndarray:
        """Base angular velocity in the base frame [rad/s] ``(N, 3)`` (free-joint qvel is body-local)."""
        d = self.index.base_dof
        return self.qvel[:, d + 3 : d + 6].copy()

    def linvel_world(self) -> np.ndarray:
        d = self.index.base_dof
        return self.qvel[:, d : d + 3].copy()

    def contact_forces(self) -> np.ndarray:
        """Norm of the external (contact) force on every body [N] ``(N, nbody)``."""
        return np.linalg.norm(self.cfrc_ext[:, :, 3:6], axis=-1)

    def delayed_base_pose(self, latency_steps: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(T_world_base (N, 4, 4), valid (N,))`` as measured ``latency_steps`` physics steps ago.

        ``valid`` is False while the robot has existed for fewer steps than its latency (no
        pose has arrived yet); the transform is then the identity.
        """
        age = self.steps - latency_steps
        valid = age >= 0
        row = self.base_history[self._rows, np.where(valid, age, 0) % self.history_len]
        T = geo.pose_to_transform(row[:, :3], row[:, 3:])
        T[~valid] = np.eye(4)
        return T, valid

    def finite(self) -> np.ndarray:
        """Robots whose state is finite and not exploding ``(N,)`` bool."""
        return np.all(np.isfinite(self.qpos), axis=1) & np.all(np.abs(self.qvel) < 1e3, axis=1)
