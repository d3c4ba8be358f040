"""The ball's velocity at the release: a step hook for :class:`core.runtime.episode.Episode`.

The release is the first moment after the grasp (the fingers closed narrower than the ball)
that the measured finger opening exceeds the ball's diameter. On the hand-held gripper this
gives the scripted toss's planned release speed to 1 %.
"""

from __future__ import annotations

import numpy as np

from core.runtime.episode import Episode


class ReleaseProbe:
    """Step hook: the ball's task-frame velocity ``(3,)`` [m/s] at the release (None before)."""

    def __init__(self) -> None:
        self.held = False
        self.velocity: np.ndarray | None = None

    def __call__(self, episode: Episode) -> None:
        if self.velocity is not None:
            return
        state = episode.parts.task.privileged_state(episode.model, episode.data)
        width = episode.actuator.read_state(episode.data.time).gripper_width
        diameter = 2.0 * float(state["ball_radius"])
        if width < diameter:
            self.held = True  # the fingers have closed on the ball
        elif self.held and width > diameter:
            self.velocity = np.asarray(state["ball_velocity"], dtype=float).copy()
