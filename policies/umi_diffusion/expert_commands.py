"""Expert commands for demonstrations: where the demonstrator *commanded* the TCP, frame by frame.

UMI's actions are the recorded future poses: right for a person's hand, which is where the
person meant it to be, but a simulated controller lags its command, and a position-controlled
gripper closed on a cup stops at the cup's width, so the recorded future of a robot is its
command delayed and never squeezed. A policy cloned from it and composed onto the observed
pose falls short at every re-plan and touches the cup without holding it. So ``mobilize
collect`` also records, for every frame at time ``t``, the demonstrator's command at ``t``: its
latest trajectory sampled there. Training builds the action chunks from those commands instead
of the measured poses when a dataset has them (:func:`policies.umi_diffusion.dataset.make_sample`);
the chunk of frame ``i`` is then the commands of frames ``i + k * d``, relative to the measured
pose of frame ``i`` (so it still starts with the controller's lag, which it is meant to make up).

The same commands make DAgger possible (Ross et al. 2011): :class:`ShadowedPolicy` lets a
*learner* (a trained policy) drive the robot while the expert sees every observation and keeps
planning; the recorded states are the learner's, the commands the expert's.
"""

from __future__ import annotations

import numpy as np

from core.errors import ConfigError
from core.interfaces.policy import ObservationSpec, TrajectoryPolicy
from core.trajectory import Trajectory
from core.values import Observation


class CommandRecorder(TrajectoryPolicy):
    """``inner`` unchanged, remembering the last trajectory it returned (see :meth:`command`)."""

    def __init__(self, inner: TrajectoryPolicy) -> None:
        self.inner = inner
        self.rate_hz = inner.rate_hz
        self.observation_spec = inner.observation_spec
        self.observation_period_s = inner.observation_period_s
        self.last: Trajectory | None = None

    def reset(self, seed: int) -> None:
        self.inner.reset(seed)
        self.last = None

    def observe(self, obs: Observation) -> None:
        self.inner.observe(obs)

    def predict(self, obs: Observation) -> Trajectory:
        traj = self.inner.predict(obs)
        if traj.frame != "task":
            raise ConfigError(f"recording commands needs task-frame trajectories, the expert returned frame {traj.frame!r}")
        self.last = traj
        return traj

    def command(self, t: float) -> tuple[np.ndarray, float]:
        """``(T_task_tcp (4, 4), width [m])`` the last trajectory commands at ``t`` [s]."""
        if self.last is None:
            raise RuntimeError("no expert trajectory yet: commands are sampled after the first prediction")
        T, w = self.last.sample_transforms(t)
        return T, float(w)


class ShadowedPolicy(TrajectoryPolicy):
    """DAgger: ``learner`` drives; ``expert`` (a :class:`CommandRecorder`) sees every observation.

    The observation asks for what either needs (the learner's cameras, the expert's privileged
    state); both are called at the learner's rate, the expert first, and only the learner's
    trajectory is returned.
    """

    def __init__(self, learner: TrajectoryPolicy, expert: CommandRecorder) -> None:
        self.learner, self.expert = learner, expert
        self.rate_hz = learner.rate_hz
        ls, es = learner.observation_spec, expert.observation_spec
        self.observation_spec = ObservationSpec(cameras={**es.cameras, **ls.cameras}, privileged=ls.privileged or es.privileged)
        self.observation_period_s = learner.observation_period_s

    def reset(self, seed: int) -> None:
        self.expert.reset(seed)
        self.learner.reset(seed)

    def observe(self, obs: Observation) -> None:
        self.learner.observe(obs)

    def predict(self, obs: Observation) -> Trajectory:
        self.expert.predict(obs)
        return self.learner.predict(obs)
