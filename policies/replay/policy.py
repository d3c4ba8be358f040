"""``replay``: emits windows of a recorded task-frame trajectory.

At each call with observation time ``t`` it returns the file's trajectory resampled at its own
waypoint times inside ``[t, t + horizon_s]``, with a first waypoint exactly at ``t``. It ignores
the observation: a baseline, and the way to replay recorded demonstrations.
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
        self.trajectory = load_trajectory(options.path).shifted(options.time_offset_s)

    def predict(self, obs: Observation) -> Trajectory:
        t0, t1 = obs.t, obs.t + self.options.horizon_s
        inside = self.trajectory.times[(self.trajectory.times > t0) & (self.trajectory.times < t1)]
        times = np.concatenate([[t0], inside, [t1]])
        return self.trajectory.resample(times)
