"""The vectorised training environment: ``N`` Go2 + ARX5 robots tracking TCP trajectories.

Implements :class:`rsl_rl.env.VecEnv`. One ``step(actions)`` is one 20 ms policy step:

1. due pushes and pose jumps are applied (:mod:`.randomization`);
2. the actions (``(N, 18)``) become PD targets ``q_default + 0.25 a`` (:mod:`..action`), latched
   with the 20 ms motor delay (plus jitter) and simulated for 4 physics steps (:mod:`.physics`);
3. reward (:mod:`.rewards`, sigmas from :mod:`.curriculum`) against the target at the current
   time; termination on a forbidden contact (over 1 N on base, hips, thighs, arm links 1-5), a
   non-finite state, and optionally a fall (base too low or tilted, off in the paper's setup);
   time-out after ``episode_length_s`` (``extras["time_outs"]``);
4. finished robots reset themselves (new randomisation, new trajectory); the returned
   observations of those robots are their first of the new episode.

Frames: the world of the training scene is the task frame. Targets are the bank's
trajectories (:mod:`.trajectory_bank`), fixed in the task frame, or with
``env.target_frame = "body"`` carried along with the base: ``T_world_base(now) @
inv(T_world_base_nominal) @ T_traj(t)``. The actor sees them relative to its TCP *estimate*
``T_odom_base @ T_base_tcp`` where the odometry pose is delayed by the pose latency (targets
``-1`` until it has arrived); the reward uses the true TCP pose.

Observations: ``"actor"`` (:func:`..observation.actor_observation`, the controller's own) and
``"critic"``: actor + base velocity in the base frame x2 (3), base height - target (1), foot
forces / weight (4), the current target relative to the true TCP (9) when
``env.critic_privileged``, else the actor observation.
"""

from __future__ import annotations

import numpy as np
import torch
from rsl_rl.env import VecEnv
from tensordict import TensorDict

from core import geometry as geo
from core.errors import ConfigError
from core.sim.scene import PHYSICS_DT
from embodiments.go2_arx5.embodiment import Go2Arx5
from embodiments.go2_arx5.rl_wbc import observation as ob
from embodiments.go2_arx5.rl_wbc.action import ACTION_CLIP, ACTION_SCALE, joint_targets
from embodiments.go2_arx5.rl_wbc.training import rewards as rw
from embodiments.go2_arx5.rl_wbc.training.config import TrainingConfig
from embodiments.go2_arx5.rl_wbc.training.curriculum import SigmaCurriculum
from embodiments.go2_arx5.rl_wbc.training.metrics import EpisodeMetrics
from embodiments.go2_arx5.rl_wbc.training.physics import BatchedRobots
from embodiments.go2_arx5.rl_wbc.training.randomization import DomainRandomizer, max_latency_steps
from embodiments.go2_arx5.rl_wbc.training.samplers import build_bank
from embodiments.go2_arx5.rl_wbc.training.scene import nominal_tcp_pose
from embodiments.go2_arx5.rl_wbc.training.trajectory_bank import TrajectoryBank
from embodiments.go2_arx5.stance import floor_frame

LINVEL_SCALE = 2.0  # critic: base linear velocity factor [1/(m/s)]


class WbcEnv(VecEnv):
    """See the module docstring. ``config`` is a validated :class:`TrainingConfig`."""

    def __init__(
        self, config: TrainingConfig, *, device: str = "cpu", num_envs: int | None = None, seed: int | None = None,
        bank: TrajectoryBank | None = None, embodiment: Go2Arx5 | None = None,
    ) -> None:  # fmt: skip
        c = self.config = config
        self.cfg = config.model_dump(mode="json")
        self.device = torch.device(device)
        self.embodiment = emb = embodiment if embodiment is not None else Go2Arx5()
        self.num_envs = n = int(num_envs or c.env.num_envs)
        self.num_actions = emb.num_joints
        self.dt = PHYSICS_DT * c.env.decimation  #: policy period [s]
        self.max_episode_length = int(round(c.env.episode_length_s / self.dt))
        self.episode_length_buf = torch.zeros(n, dtype=torch.long, device=self.device)
        self.rng = np.random.default_rng(c.runner.seed if seed is None else seed)
        self.delay_steps = int(round(c.env.motor_delay_s / PHYSICS_DT))
        jitter = c.randomization.control_jitter.max_substeps if c.randomization.control_jitter.enabled else 0
        if self.delay_steps - jitter < 0 or self.delay_steps + jitter > 2 * c.env.decimation:
            raise ConfigError(f"motor delay {self.delay_steps} +- jitter {jitter} physics steps must stay within "
                              f"[0, {2 * c.env.decimation}]")  # fmt: skip
        self.robots = r = BatchedRobots(
            emb, n, decimation=c.env.decimation, num_threads=c.env.num_threads,
            max_latency_steps=max_latency_steps(c.randomization, PHYSICS_DT), gripper_width=c.env.gripper_width_m,
        )  # fmt: skip
        self.randomizer = DomainRandomizer(c.randomization, r, self.rng)
        self.layout = c.env.actor_layout()
        self.preview_times = np.asarray(self.layout.preview_times, float)
        self.q_default = emb.default_joint_positions()
        self.lower, self.upper = emb.joint_limits()
        self.soft_lower, self.soft_upper = rw.soft_limits(self.lower, self.upper, c.rewards.soft_limit_ratio)
        self.T_start_tcp = nominal_tcp_pose(r.model, r.index, self.q_default)
        self.T_base_nominal = emb.standing_base_transform()
        self.bank = bank if bank is not None else build_bank(
            c.trajectories, self.T_start_tcp, floor_frame(self.T_base_nominal, emb.nominal_base_height())
        )
        self.curriculum = SigmaCurriculum(c.curriculum)
        try:
            self.term_ids = r.index.bodies(r.model, c.termination.bodies)
            self.coll_ids = r.index.bodies(r.model, c.rewards.collision_bodies)
        except ValueError as exc:
            raise ConfigError(f"training config: {exc}") from None
        self.robot_weight = float(r.model.body_mass.sum()) * rw.GRAVITY
        self.arm_yaw_roll = np.array([emb.joint_names.index("joint1"), emb.joint_names.index("joint5")])
        self.traj_ids = np.zeros(n, dtype=np.int64)
        self.ep_steps = np.zeros(n, dtype=np.int64)  #: policy steps since each robot's reset
        self.last_action = np.zeros((n, self.num_actions))
        self.last_qd = np.zeros((n, self.num_actions))
        self.metrics = EpisodeMetrics(n, emb.joint_names)
        self._reset(np.arange(n))
        self._obs = self._observations()

    # --- VecEnv ---------------------------------------------------------------------------

    def get_observations(self) -> TensorDict:
        return self._obs

    def step(self, actions: torch.Tensor) -> tuple[TensorDict, torch.Tensor, torch.Tensor, dict]:
        c, r = self.config, self.robots
        a = np.clip(actions.detach().to("cpu", torch.float64).numpy(), -ACTION_CLIP, ACTION_CLIP)
        self.randomizer.apply_events(self.ep_steps)
        q_target = joint_targets(a, self.q_default, self.lower, self.upper)
        r.push_targets(q_target, self.delay_steps + self.randomizer.delay_jitter())
        r.step()
        self.ep_steps += 1
        self.episode_length_buf += 1

        T_wb, T_wt = r.T_world_base(), r.T_world_tcp()
        T_target = self._targets(np.zeros((self.num_envs, 1)), T_wb)[:, 0]
        pos_err = np.linalg.norm(T_wt[:, :3, 3] - T_target[:, :3, 3], axis=1)
        orn_err = geo.geodesic_angle(T_wt[:, :3, :3], T_target[:, :3, :3])
        finite = r.finite()
        if finite.any():  # a diverged robot must not poison the EMA
            self.curriculum.update(pos_err[finite], orn_err[finite])
        forces = r.contact_forces()
        q, qd = r.q, r.qd
        state = rw.StepState(
            pos_err=pos_err, orn_err=orn_err, sigma_p=self.curriculum.sigma_p, sigma_o=self.curriculum.sigma_o,
            action=a, last_action=self.last_action, qd=qd, last_qd=self.last_qd, dt=self.dt, q=q,
            soft_lower=self.soft_lower, soft_upper=self.soft_upper, tau_sq=r.tau_sq,
            collisions=np.sum(forces[:, self.coll_ids] > c.rewards.collision_force_n, axis=1),
            foot_forces=forces[:, r.index.foot_bodies], robot_weight=self.robot_weight,
            feet_xy=r.xpos[:, r.index.foot_bodies, :2], hips_xy=r.xpos[:, r.index.hip_bodies, :2],
            arm_yaw_roll=q[:, self.arm_yaw_roll], base_height=T_wb[:, 2, 3],
            height_target=c.rewards.base_height_target_m, gravity_base=-T_wb[:, 2, :3],
        )  # fmt: skip
        reward, parts = rw.total_reward(c.rewards, state)
        finite &= np.isfinite(reward)
        reward = np.where(finite, reward, 0.0)
        terminated = np.any(forces[:, self.term_ids] > c.termination.contact_force_n, axis=1) | ~finite
        if c.termination.min_base_height_m is not None:
            terminated |= T_wb[:, 2, 3] < c.termination.min_base_height_m
        if c.termination.max_base_tilt_rad is not None:
            terminated |= T_wb[:, 2, 2] < np.cos(c.termination.max_base_tilt_rad)
        timeouts = (self.episode_length_buf.cpu().numpy() >= self.max_episode_length) & ~terminated
        self.metrics.add(pos_err, orn_err, r.tau_abs, r.mech_power, finite)
        self.last_action = a
        self.last_qd = qd.copy()

        log = {f"Reward/{k}": float(v.mean()) for k, v in parts.items()}
        log.update({"Tracking/pos_err_cm": 100.0 * float(pos_err.mean()),
                    "Tracking/orn_err_deg": float(np.degrees(orn_err.mean())),
                    "Curriculum/sigma_p": state.sigma_p, "Curriculum/sigma_o": state.sigma_o})  # fmt: skip
        done = np.flatnonzero(terminated | timeouts)
        if done.size:
            finished = self.metrics.finish(done, survived=timeouts[done])
            log.update({f"Episode/{k}": v for k, v in finished.items()})
            self._reset(done)
        self._obs = self._observations()
        extras = {"time_outs": torch.as_tensor(timeouts, device=self.device), "log": log}
        dones = torch.as_tensor(terminated | timeouts, dtype=torch.long, device=self.device)
        return self._obs, torch.as_tensor(reward, dtype=torch.float32, device=self.device), dones, extras

    # --- internals ----------------------------------------------------------------------

    def _targets(self, offsets: np.ndarray, T_world_base: np.ndarray) -> np.ndarray:
        """Targets ``(N, K, 4, 4)`` in the task frame at ``now + offsets (N, K)`` [s]."""
        T = self.bank.sample(self.traj_ids, self.ep_steps[:, None] * self.dt + offsets)
        if self.config.env.target_frame == "body":
            T = ob.carried_with_base(T_world_base, self.T_base_nominal, T)
        return T

    def _reset(self, ids: np.ndarray) -> None:
        k = ids.size
        self.randomizer.on_reset(ids)
        dxy, dyaw = self.randomizer.initial_base_offsets(k)
        T = np.repeat(self.T_base_nominal[None], k, axis=0)
        T[:, :3, :3] = np.stack([geo.yaw_rotation(y) for y in dyaw]) @ T[:, :3, :3]
        T[:, :2, 3] += dxy
        self.robots.reset(ids, np.repeat(self.q_default[None], k, axis=0), T)
        self.traj_ids[ids] = self.rng.integers(0, self.bank.count, k)
        self.ep_steps[ids] = 0
        self.episode_length_buf[torch.as_tensor(ids, device=self.device)] = 0
        self.last_action[ids] = 0.0
        self.last_qd[ids] = 0.0

    def _observations(self) -> TensorDict:
        r = self.robots
        T_wb, T_wt = r.T_world_base(), r.T_world_tcp()
        T_odom, valid = r.delayed_base_pose(self.randomizer.latency_steps)
        T_base_tcp = geo.relative_transform(T_wb, T_wt)
        targets = self._targets(np.broadcast_to(self.preview_times, (self.num_envs, self.preview_times.size)), T_wb)
        actor = ob.actor_observation(
            self.layout, q=r.q, qd=r.qd, q_default=self.q_default, gravity_base=-T_wb[:, 2, :3],
            angvel_base=r.angvel_base(), T_task_tcp=T_odom @ T_base_tcp, T_task_targets=targets,
            targets_valid=valid, last_action=self.last_action,
        )  # fmt: skip
        critic = actor
        if self.config.env.critic_privileged:
            now = self._targets(np.zeros((self.num_envs, 1)), T_wb)
            true_error = ob.target_block(self.layout.model_copy(update={"preview_times": (0.0,)}), T_wt, now,
                                         np.ones(self.num_envs, bool))  # fmt: skip
            linvel = np.einsum("nji,nj->ni", T_wb[:, :3, :3], r.linvel_world()) * LINVEL_SCALE
            height = T_wb[:, 2:3, 3] - self.config.rewards.base_height_target_m
            feet = r.contact_forces()[:, r.index.foot_bodies] / self.robot_weight
            critic = np.concatenate([actor, linvel, height, feet, true_error], axis=1)
        as_t = lambda x: torch.as_tensor(x, dtype=torch.float32, device=self.device)  # noqa: E731
        return TensorDict({"actor": as_t(actor), "critic": as_t(critic)}, batch_size=[self.num_envs], device=self.device)

    # --- evaluation helpers -------------------------------------------------------------

    def reset_all(self) -> TensorDict:
        """Start a fresh episode on every robot (evaluation); clears the finished-episode records."""
        self._reset(np.arange(self.num_envs))
        self.metrics = EpisodeMetrics(self.num_envs, self.embodiment.joint_names)
        self._obs = self._observations()
        return self._obs

    def policy_spec_fields(self) -> dict:
        """The parts of an exported :class:`~..policy_file.PolicySpec` this environment fixes."""
        return dict(observation=self.layout, action_scale=ACTION_SCALE, action_clip=ACTION_CLIP,
                    joint_names=tuple(self.embodiment.joint_names), default_joint_positions=tuple(self.q_default),
                    control_rate_hz=1.0 / self.dt, target_frame=self.config.env.target_frame)  # fmt: skip
