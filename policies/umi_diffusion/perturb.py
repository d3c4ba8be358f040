"""Noise injection for demonstration collection (``mobilize collect --perturb-m ...``).

A policy trained on clean demonstrations has never seen itself a little off the demonstrated
path, and from there its errors compound (behaviour cloning's covariate shift). Injecting noise
into the expert's *executed* commands while recording (DART, Laskey et al. 2017) puts such
states in the data, followed by the expert's way back.

:class:`PerturbedPolicy` wraps the expert: every trajectory it returns is moved by a smooth
random offset of the time, an Ornstein-Uhlenbeck process (stationary standard deviation
``std_m`` per axis [m] for the position and ``std_rad`` per axis [rad] for a task-frame rotation
vector, correlation time ``time_constant_s``, starting from zero at ``t = 0``) drawn from the
episode seed. The expert itself is unchanged and plans from its own (privileged) state, so the
recorded poses wander off its plan and are pulled back as the offset decays; the gripper
commands are not perturbed. Episodes that fail because of the noise are dropped by ``collect``.
"""

from __future__ import annotations

import numpy as np

from core import geometry as geo
from core.errors import ConfigError
from core.interfaces.policy import PolicyWrapper, TrajectoryPolicy
from core.trajectory import Trajectory
from core.values import Observation

#: step of the sampled offset process [s] (offsets in between are interpolated linearly)
GRID_DT_S = 0.01


class OrnsteinUhlenbeck:
    """A seeded ``(dim,)``-valued OU process on a :data:`GRID_DT_S` grid, extended as needed."""

    def __init__(self, dim: int, std: float, time_constant_s: float, seed: int) -> None:
        if std < 0 or time_constant_s <= 0:
            raise ConfigError(f"OU noise needs std >= 0 and time constant > 0, got {std} and {time_constant_s}")
        self.std, self.decay = std, float(np.exp(-GRID_DT_S / time_constant_s))
        self.rng = np.random.default_rng(seed)
        self.values = np.zeros((1, dim))

    def __call__(self, t: np.ndarray) -> np.ndarray:
        """Offsets ``(N, dim)`` at times ``t`` ``(N,)`` [s] (``t < 0`` gives zero)."""
        t = np.maximum(np.asarray(t, dtype=np.float64), 0.0)
        need = int(np.ceil(t.max() / GRID_DT_S)) + 2 if t.size else 1
        if need > len(self.values):
            n = need - len(self.values)
            eps = self.rng.standard_normal((n, self.values.shape[1])) * self.std * np.sqrt(1.0 - self.decay**2)
            new = np.empty_like(eps)
            x = self.values[-1]
            for k in range(n):
                x = self.decay * x + eps[k]
                new[k] = x
            self.values = np.concatenate([self.values, new])
        grid = np.arange(len(self.values)) * GRID_DT_S
        return np.stack([np.interp(t, grid, self.values[:, d]) for d in range(self.values.shape[1])], axis=-1)


class PerturbedPolicy(PolicyWrapper):
    """``inner``'s trajectories moved by smooth random offsets (see the module docstring)."""

    def __init__(self, inner: TrajectoryPolicy, std_m: float, std_rad: float, time_constant_s: float = 0.5) -> None:
        super().__init__(inner)
        self.std_m, self.std_rad, self.time_constant_s = std_m, std_rad, time_constant_s
        self.reset(0)

    def reset(self, seed: int) -> None:
        super().reset(seed)
        rng = np.random.default_rng([int(seed), 0x5EED])
        self.position_noise = OrnsteinUhlenbeck(3, self.std_m, self.time_constant_s, int(rng.integers(2**31)))
        self.rotation_noise = OrnsteinUhlenbeck(3, self.std_rad, self.time_constant_s, int(rng.integers(2**31)))

    def predict(self, obs: Observation) -> Trajectory:
        traj = self.inner_task_trajectory(obs, "noise injection")
        dq = geo.rotvec_to_quat(self.rotation_noise(traj.times))
        return Trajectory(traj.times, traj.positions + self.position_noise(traj.times),
                          geo.quat_multiply(dq, traj.quats), traj.gripper, frame="task")  # fmt: skip
