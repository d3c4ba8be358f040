"""``replay``: emits windows of a recorded task-frame trajectory.

The file's times count from the episode start. On the first call after ``reset`` (at time
``t0``) the policy prepends the observed TCP pose and plays the file ``approach_s`` later, so
the robot moves from wherever it is to the first waypoint (and passes the start gate). Each
call returns the waypoints inside ``[t, t + horizon_s]``, with a first one exactly at ``t``.
Beyond the observed start pose it ignores the observation: a baseline, and the way to replay
recorded demonstrations.
"""

from __future__ import annotations

import numpy as np

from core.interfaces.policy import ObservationSpec, TrajectoryPolicy
from core.trajectory import Trajectory
from core.trajectory_io import load_trajectory
from core.values import Observation
from policies.replay.config import ReplayOptions


class ReplayPolicy(TrajectoryPolicy):
    observation_spec = ObservationSpec()

    def __init__(self, options: ReplayOptions, context: object = None) -> None:
        self.options = options
        self.rate_hz = options.rate_hz
        self.recording = load_trajectory(options.path)
        self.trajectory: Trajectory | None = None

    def reset(self, seed: int) -> None:
        self.trajectory = None

    def _plan(self, obs: Observation) -> Trajectory:
        """The observed start pose, then the file shifted to begin ``approach_s`` later."""
        shifted = self.recording.shifted(obs.t + self.options.approach_s - self.recording.start)
        if self.options.approach_s == 0.0:
            return shifted
        start = Trajectory.hold(obs.t, obs.T_task_tcp, self.recording.gripper[0])
        return Trajectory(
            np.concatenate([start.times, shifted.times]),
            np.concatenate([start.positions, shifted.positions]),
            np.concatenate([start.quats, shifted.quats]),
            np.concatenate([start.gripper, shifted.gripper]),
        )

    def predict(self, obs: Observation) -> Trajectory:
        if self.trajectory is None:
            self.trajectory = self._plan(obs)
        t0, t1 = obs.t, obs.t + self.options.horizon_s
        inside = self.trajectory.times[(self.trajectory.times > t0) & (self.trajectory.times < t1)]
        times = np.concatenate([[t0], inside, [t1]])
        return self.trajectory.resample(times)
