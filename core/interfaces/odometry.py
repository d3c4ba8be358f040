"""The ``OdometrySource`` interface: where the robot base is in the task frame.

Invariants (checked by :mod:`core.testing.odometry`):

* ``read(now)`` never blocks and never raises on bad input from the outside world; it
  returns an :class:`~core.values.OdometryReading` whose ``stamp <= now`` is the measurement
  time on the run's clock, ``age = now - stamp``, and ``valid`` False until a first good pose.
* Simulated sources are fed ground truth by the runtime through ``observe(t, T_task_base)``
  every physics step; hardware sources ignore it (their poses arrive over the network).
* ``T_task_base`` is a rigid ``(4, 4)`` transform (finite, orthonormal rotation).
"""

from __future__ import annotations

from abc import ABC, abstractmethod

import numpy as np

from core.values import OdometryReading


class OdometrySource(ABC):
    """A stream of base poses in the task frame. See the module docstring."""

    #: nominal measurement rate [Hz] and latency [s], for documentation and the contract suite
    rate_hz: float
    latency_s: float

    def reset(self, t: float, T_task_base: np.ndarray, rng: np.random.Generator) -> None:
        """Start an episode at time ``t`` with the true initial pose (sim sources use it)."""

    def observe(self, t: float, T_task_base: np.ndarray) -> None:
        """Ground truth at time ``t`` (simulation only; hardware sources ignore it)."""

    @abstractmethod
    def read(self, now: float) -> OdometryReading:
        """The latest pose available at ``now``."""

    def close(self) -> None:
        """Release sockets and threads (hardware sources)."""
