"""The ``Controller`` interface: turns task-frame TCP targets into joint commands.

Invariants (checked by :mod:`core.testing.controller`):

* ``rate_hz`` is the rate ``step`` is called at on the run's clock (50 Hz for the Go2 WBC).
* ``preview_offsets`` ``(k,)`` [s] are the times relative to now at which the runtime samples
  the trajectory buffer for each ``step``; they are non-decreasing.
* ``step(state, odometry, preview)`` returns a ``JointCommand`` whose vectors have the
  embodiment's ``n`` joints, all finite, inside the joint limits. ``preview`` is ``None``
  before the first trajectory arrives: the controller then holds.
* ``odometry.T_task_base`` places the base in the task frame; a controller must not use it
  when ``odometry.valid`` is False (the runtime's safety layer holds before that happens).
"""

from __future__ import annotations

from abc import ABC, abstractmethod

import numpy as np

from core.values import JointCommand, OdometryReading, PreviewTargets, RobotState


class Controller(ABC):
    """Tracks task-frame TCP targets on one embodiment. See the module docstring."""

    rate_hz: float = 50.0
    preview_offsets: np.ndarray = np.array([0.0])

    @abstractmethod
    def reset(self, state: RobotState) -> None:
        """Start a new episode from ``state``."""

    @abstractmethod
    def step(
        self, state: RobotState, odometry: OdometryReading, preview: PreviewTargets | None
    ) -> JointCommand:
        """One control step at ``state.t``."""
