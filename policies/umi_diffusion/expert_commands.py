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
planning; the recorded states are the learner's, the commands the expert's. A scripted expert
follows its own plan in time and does not re-plan from wherever the learner went, so its
command is a good label only near the learner. As in HG-DAgger (Kelly et al. 2019) the expert
takes over while the learner is farther than ``takeover_m`` / ``takeover_rad`` from the
expert's command, and hands back once it is within half of that again: the data then hold the
learner's own mistakes up to that distance and the expert's way back from them.
"""

from __future__ import annotations

import numpy as np

from core import geometry as geo
from core.errors import ConfigError
from core.interfaces.policy import ObservationSpec, PolicyWrapper, TrajectoryPolicy
from core.trajectory import Trajectory
from core.values import Observation


class CommandRecorder(PolicyWrapper):
    """``inner`` unchanged, remembering the last trajectory it returned (see :meth:`command`)."""

    def __init__(self, inner: TrajectoryPolicy) -> None:
        super().__init__(inner)
        self.last: Trajectory | None = None

    def reset(self, seed: int) -> None:
        super().reset(seed)
        self.last = None

    def predict(self, obs: Observation) -> Trajectory:
        traj = self.inner_task_trajectory(obs, "recording commands")
        self.last = traj
        return traj

    def command(self, t: float) -> tuple[np.ndarray, float]:
        """``(T_task_tcp (4, 4), width [m])`` the last trajectory commands at ``t`` [s]."""
        if self.last is None:
            raise RuntimeError("no expert trajectory yet: commands are sampled after the first prediction")
        T, w = self.last.sample_transforms(t)
        return T, float(w)


class ShadowedPolicy(TrajectoryPolicy):
    """DAgger: ``learner`` drives; ``expert`` (a :class:`CommandRecorder`) sees every observation
    and takes over while the learner strays (see the module docstring).

    The observation asks for what either needs (the learner's cameras, the expert's privileged
    state); both are called at the learner's rate, the expert first. :attr:`expert_share` is the
    fraction of predictions the expert drove this episode.
    """

    def __init__(self, learner: TrajectoryPolicy, expert: CommandRecorder, takeover_m: float = 0.03,
                 takeover_rad: float = 0.3) -> None:  # fmt: skip
        if takeover_m <= 0 or takeover_rad <= 0:
            raise ConfigError(f"takeover distances must be > 0, got {takeover_m} m and {takeover_rad} rad")
        self.learner, self.expert = learner, expert
        self.takeover_m, self.takeover_rad = takeover_m, takeover_rad
        self.expert_driving = False
        self.predictions = self.expert_predictions = 0
        self.rate_hz = learner.rate_hz
        ls, es = learner.observation_spec, expert.observation_spec
        self.observation_spec = ObservationSpec(cameras={**es.cameras, **ls.cameras}, privileged=ls.privileged or es.privileged)
        self.observation_period_s = learner.observation_period_s

    def reset(self, seed: int) -> None:
        self.expert.reset(seed)
        self.learner.reset(seed)
        self.expert_driving = False
        self.predictions = self.expert_predictions = 0

    @property
    def expert_share(self) -> float:
        return expert_share(self.expert_predictions, self.predictions)

    def observe(self, obs: Observation) -> None:
        self.learner.observe(obs)

    def predict(self, obs: Observation) -> Trajectory:
        expert_traj = self.expert.predict(obs)
        T_cmd, _ = self.expert.command(obs.t)
        dp = float(np.linalg.norm(T_cmd[:3, 3] - obs.T_task_tcp[:3, 3]))
        da = float(geo.geodesic_angle(T_cmd[:3, :3], obs.T_task_tcp[:3, :3]))
        scale = 0.5 if self.expert_driving else 1.0  # hysteresis: hand back within half the distance
        self.expert_driving = dp > scale * self.takeover_m or da > scale * self.takeover_rad
        learner_traj = self.learner.predict(obs)  # always called, so its observation history stays whole
        self.predictions += 1
        self.expert_predictions += self.expert_driving
        return expert_traj if self.expert_driving else learner_traj


def expert_share(expert_predictions: int, predictions: int) -> float:
    """The fraction of ``predictions`` the expert drove (0 without predictions): of one episode or a round."""
    return expert_predictions / predictions if predictions else 0.0
