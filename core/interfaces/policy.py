"""The ``TrajectoryPolicy`` interface: observations in, a TCP trajectory out.

Invariants (checked by :mod:`core.testing.policy`):

* ``rate_hz`` (1-12 Hz) is how often the runtime calls ``predict``.
* ``observation_spec`` says which cameras (and image size) and whether privileged task state
  is needed; the runtime only renders what is asked for.
* with ``observation_period_s`` set, the runtime also calls ``observe(obs)`` at that period
  (rendering the cameras each time), so a policy can keep an observation history at its own
  rate (UMI: 2 steps ~50 ms apart) while ``predict`` runs at ``rate_hz``;
* ``predict(obs)`` returns a :class:`~core.trajectory.Trajectory` with timestamps on the run's
  clock, starting no earlier than ``obs.t``, either in the ``"task"`` frame or in the
  ``"tcp"`` frame (relative to the TCP pose ``obs.T_task_tcp`` at ``obs.t``), with gripper
  widths in metres.
* ``started_at`` is when the policy began the task [s on the run's clock]: 0 for a policy that
  works from the first tick; a wrapper that first does something else (the move to the ready
  pose) gives the time it handed over, ``None`` until then. The task's time limit counts from
  there.
* ``finished_at`` is when the policy declared its task done and began to hold [s on the run's
  clock], ``None`` while it is not (the default: a policy that runs to the time limit). The
  runtime logs it once as a ``policy_finished`` event.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass, field

from core.errors import ConfigError
from core.trajectory import Trajectory
from core.values import Observation


@dataclass(frozen=True)
class ObservationSpec:
    """What a policy needs: ``cameras`` name -> (height, width) px; ``privileged`` state."""

    cameras: dict[str, tuple[int, int]] = field(default_factory=dict)
    privileged: bool = False


class TrajectoryPolicy(ABC):
    """Predicts TCP trajectories. See the module docstring."""

    rate_hz: float = 5.0
    observation_spec: ObservationSpec = ObservationSpec()
    #: period [s] of ``observe`` calls between predictions; ``None``: observations only at predict
    observation_period_s: float | None = None

    @property
    def started_at(self) -> float | None:
        """When the policy began the task [s]; ``None``: not yet (see the module docstring)."""
        return 0.0

    @property
    def finished_at(self) -> float | None:
        """When the policy declared its task done [s]; ``None``: not (see the module docstring)."""
        return None

    def reset(self, seed: int) -> None:
        """Start a new episode (scripted experts clear their plan, diffusion models reseed)."""

    def observe(self, obs: Observation) -> None:
        """An observation between predictions (only when ``observation_period_s`` is set)."""

    @abstractmethod
    def predict(self, obs: Observation) -> Trajectory:
        """A trajectory starting at or after ``obs.t``."""


class PolicyWrapper(TrajectoryPolicy):
    """Runs ``inner`` at its rate with its observations, forwarding ``reset``, ``observe`` and
    ``predict``; subclasses change what they need (noise injection, command recording)."""

    def __init__(self, inner: TrajectoryPolicy) -> None:
        self.inner = inner
        self.rate_hz = inner.rate_hz
        self.observation_spec = inner.observation_spec
        self.observation_period_s = inner.observation_period_s

    @property
    def started_at(self) -> float | None:
        return self.inner.started_at

    @property
    def finished_at(self) -> float | None:
        return self.inner.finished_at

    def reset(self, seed: int) -> None:
        self.inner.reset(seed)

    def observe(self, obs: Observation) -> None:
        self.inner.observe(obs)

    def predict(self, obs: Observation) -> Trajectory:
        return self.inner.predict(obs)

    def inner_task_trajectory(self, obs: Observation, purpose: str) -> Trajectory:
        """``inner.predict(obs)``, which must be in the task frame (``purpose`` names the wrapper
        in the error)."""
        traj = self.inner.predict(obs)
        if traj.frame != "task":
            raise ConfigError(f"{purpose} needs task-frame trajectories, the wrapped policy returned frame {traj.frame!r}")
        return traj


def innermost(policy: TrajectoryPolicy) -> TrajectoryPolicy:
    """The policy plugin a chain of :class:`PolicyWrapper` runs (``policy`` itself if it wraps none)."""
    while isinstance(policy, PolicyWrapper):
        policy = policy.inner
    return policy
