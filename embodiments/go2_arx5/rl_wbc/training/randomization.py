"""Domain randomisation of the training robots (facts section 5, paper table 6).

Per episode (at each robot's reset), uniformly in the configured ranges:

* ``friction``: sliding friction of every geom, floor included (MuJoCo takes the larger of the
  two geoms' values, so both get the sample);
* ``added_mass_kg`` / ``com_offset_m`` on the listed bodies (base and arm links); a mass never
  drops below half its nominal value (an arm link of 0.064 kg cannot lose 0.25 kg);
* ``kp_scale`` / ``kd_scale``: per-joint factors on the PD gains;
* ``joint_damping`` [N m s/rad] and ``joint_friction`` (friction loss) [N m] of the 18 joints;
* ``pose_latency_s``: the odometry's age, rounded to physics steps (5 ms);
* ``init_pose``: start position +-xy and heading +-yaw around the nominal stance.

During the episode, on each robot's own clock: ``push`` adds a uniform random base velocity
every ``interval_s``; ``pose_jump`` teleports the robot every ``interval_s`` (horizontal
offset and yaw from normal distributions, about the base's vertical axis, velocities rotated
along) while its targets stay where they are in the task frame -- the recovery the paper
trains for odometry re-localisation jumps. ``control_jitter`` shifts the time each command
takes effect by a uniform integer number of physics steps in ``[-max_substeps, max_substeps]``,
the controller-period jitter.
"""

from __future__ import annotations

import math

import numpy as np

from core import geometry as geo
from embodiments.go2_arx5.rl_wbc.training.config import RandomizationConfig
from embodiments.go2_arx5.rl_wbc.training.physics import BatchedRobots

MIN_MASS_RATIO = 0.5


def max_latency_steps(cfg: RandomizationConfig, physics_dt: float) -> int:
    """Longest odometry latency in physics steps (sizes the pose history)."""
    return int(math.ceil(cfg.pose_latency_s.high / physics_dt - 1e-9)) if cfg.pose_latency_s.enabled else 0


class DomainRandomizer:
    """See the module docstring."""

    def __init__(self, cfg: RandomizationConfig, robots: BatchedRobots, rng: np.random.Generator) -> None:
        self.cfg = cfg
        self.robots = robots
        self.rng = rng
        b, ix, m = robots.batch, robots.index, robots.model
        self.physics_dt = float(m.opt.timestep)
        n = robots.n
        self.latency_steps = np.zeros(n, dtype=np.int64)  #: (N,) odometry age [physics steps]
        self._friction = b.expand("geom_friction") if cfg.friction.enabled else None
        self._mass_ids = ix.bodies(m, cfg.added_mass_kg.bodies) if cfg.added_mass_kg.enabled else None
        self._com_ids = ix.bodies(m, cfg.com_offset_m.bodies) if cfg.com_offset_m.enabled else None
        self._mass = b.expand("body_mass") if self._mass_ids is not None else None
        self._ipos = b.expand("body_ipos") if self._com_ids is not None else None
        self._mass0, self._ipos0 = m.body_mass.copy(), m.body_ipos.copy()
        self._damping = b.expand("dof_damping") if cfg.joint_damping.enabled else None
        self._frictionloss = b.expand("dof_frictionloss") if cfg.joint_friction.enabled else None
        steps = lambda s: max(1, int(round(s / robots.dt)))  # noqa: E731
        self.push_every = steps(cfg.push.interval_s)  #: policy steps between pushes
        self.jump_every = steps(cfg.pose_jump.interval_s)

    # --- per episode ----------------------------------------------------------------------

    def on_reset(self, ids: np.ndarray) -> None:
        """Sample every per-episode parameter of robots ``ids`` (before their state is set)."""
        c, r, rng, k = self.cfg, self.robots, self.rng, len(ids)
        if k == 0:
            return
        ix = r.index
        if self._friction is not None:
            self._friction[ids, :, 0] = rng.uniform(c.friction.low, c.friction.high, size=(k, 1))
        const = False
        if self._mass is not None:
            m0 = self._mass0[self._mass_ids]
            dm = rng.uniform(-c.added_mass_kg.magnitude, c.added_mass_kg.magnitude, size=(k, len(m0)))
            self._mass[np.ix_(ids, self._mass_ids)] = np.maximum(m0 + dm, MIN_MASS_RATIO * m0)
            const = True
        if self._ipos is not None:
            d = rng.uniform(-c.com_offset_m.magnitude, c.com_offset_m.magnitude, size=(k, len(self._com_ids), 3))
            self._ipos[np.ix_(ids, self._com_ids)] = self._ipos0[self._com_ids] + d
            const = True
        if const:
            r.batch.set_const(ids)
        if self._damping is not None:
            self._damping[np.ix_(ids, ix.dof_adr)] = rng.uniform(c.joint_damping.low, c.joint_damping.high, (k, 18))
        if self._frictionloss is not None:
            self._frictionloss[np.ix_(ids, ix.dof_adr)] = rng.uniform(c.joint_friction.low, c.joint_friction.high, (k, 18))
        kp = rng.uniform(c.kp_scale.low, c.kp_scale.high, (k, 18)) if c.kp_scale.enabled else 1.0
        kd = rng.uniform(c.kd_scale.low, c.kd_scale.high, (k, 18)) if c.kd_scale.enabled else 1.0
        r.kp[ids] = r.kp_nominal * kp
        r.kd[ids] = r.kd_nominal * kd
        if c.pose_latency_s.enabled:
            lat = rng.uniform(c.pose_latency_s.low, c.pose_latency_s.high, k)
            self.latency_steps[ids] = np.rint(lat / self.physics_dt).astype(np.int64)

    def initial_base_offsets(self, k: int) -> tuple[np.ndarray, np.ndarray]:
        """``(xy (k, 2) [m], yaw (k,) [rad])`` offsets of the start pose."""
        c = self.cfg.init_pose
        if not c.enabled:
            return np.zeros((k, 2)), np.zeros(k)
        return self.rng.uniform(-c.xy_m, c.xy_m, (k, 2)), self.rng.uniform(-c.yaw_rad, c.yaw_rad, k)

    # --- per step -----------------------------------------------------------------------

    def delay_jitter(self) -> np.ndarray | int:
        """Per-robot shift [physics steps] of the command about to be pushed."""
        j = self.cfg.control_jitter
        if not j.enabled or j.max_substeps == 0:
            return 0
        return self.rng.integers(-j.max_substeps, j.max_substeps + 1, self.robots.n)

    def apply_events(self, episode_steps: np.ndarray) -> None:
        """Pushes and pose jumps due at this policy step (``episode_steps (N,)`` since reset)."""
        c, r, rng = self.cfg, self.robots, self.rng
        started = episode_steps > 0
        if c.push.enabled:
            ids = np.flatnonzero(started & (episode_steps % self.push_every == 0))
            if ids.size:
                d = r.index.base_dof
                r.qvel[ids, d : d + 2] += rng.uniform(-c.push.linear_m_s, c.push.linear_m_s, (ids.size, 2))
                r.qvel[ids, d + 3 : d + 6] += rng.uniform(-c.push.angular_rad_s, c.push.angular_rad_s, (ids.size, 3))
        if c.pose_jump.enabled:
            ids = np.flatnonzero(started & (episode_steps % self.jump_every == 0))
            if ids.size:
                self.jump(ids, rng.normal(0.0, c.pose_jump.xy_sigma_m, (ids.size, 2)),
                          rng.normal(0.0, c.pose_jump.yaw_sigma_rad, ids.size))  # fmt: skip

    def jump(self, ids: np.ndarray, dxy: np.ndarray, dyaw: np.ndarray) -> None:
        """Teleport robots ``ids`` by ``dxy`` [m] and ``dyaw`` [rad] about their base's vertical axis."""
        r = self.robots
        a, d = r.index.base_qpos, r.index.base_dof
        r.qpos[ids, a : a + 2] += dxy
        half = 0.5 * dyaw
        q_yaw = np.stack([np.cos(half), np.zeros_like(half), np.zeros_like(half), np.sin(half)], axis=-1)
        r.qpos[ids, a + 3 : a + 7] = geo.quat_normalize(geo.quat_multiply(q_yaw, r.qpos[ids, a + 3 : a + 7]))
        Rz = geo.quat_to_matrix(q_yaw)
        r.qvel[ids, d : d + 3] = np.einsum("nij,nj->ni", Rz, r.qvel[ids, d : d + 3])
