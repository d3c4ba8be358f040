"""Hold once an object is put down and left (``[run] hold_after_release_m``).

A pick-and-place policy with no memory (UMI's: one or two observations 50 ms apart) does not
know that it has already placed the object: from above, a placed cup looks much like a cup to
pick, and the demonstrations it learnt from include re-grasps after a placement the
demonstrator judged wrong. So it sometimes goes down again and re-grasps a cup it placed right.
An operator would stop the robot once it has let go and withdrawn; :class:`HoldAfterRelease`
does that from the policy's own commands and the robot's proprioception alone (no task state):

* **grasped**: the width the policy commands at the observation's time is at most
  ``closed_below_m`` while the measured width is at least ``object_width_m`` (the fingers
  stopped on something; closing on nothing is not a grasp);
* **released**: after a grasp, the commanded width is at least ``open_above_m``; the TCP's
  height (task z) there is remembered; a new grasp before the withdrawal starts over;
* **done**: after a release, the measured TCP is ``withdraw_m`` or more above that height,
  whatever the prediction made there commands (a policy going back to re-grasp closes the
  fingers while still up there). From then on every prediction holds the TCP pose observed at
  that moment, with the fingers at the open width commanded at the release, for the rest of
  the episode; the policy is no longer run.

It suits a task that ends with one put-down. A policy that puts the object down on the way
(to re-grasp it turned, say) and withdraws as far in between would be held there: set
``withdraw_m`` above such an intermediate withdrawal, or leave the option off.

Widths are the policy's commands (metres, the body the policy was trained on) and the measured
finger opening; heights are along the task frame's z axis (up).
"""

from __future__ import annotations

import numpy as np

from core.errors import ConfigError
from core.interfaces.policy import PolicyWrapper, TrajectoryPolicy
from core.trajectory import Trajectory
from core.values import Observation


class HoldAfterRelease(PolicyWrapper):
    """``inner`` until it has released an object and withdrawn, then a hold (module docstring)."""

    def __init__(self, inner: TrajectoryPolicy, withdraw_m: float, closed_below_m: float = 0.02,
                 open_above_m: float = 0.07, object_width_m: float = 0.01) -> None:  # fmt: skip
        super().__init__(inner)
        if withdraw_m <= 0:
            raise ConfigError(f"[run] hold_after_release_m must be positive [m], got {withdraw_m}")
        if not 0 <= closed_below_m < open_above_m:
            raise ConfigError("hold after release: need 0 <= closed_below_m < open_above_m, got "
                              f"{closed_below_m} and {open_above_m}")  # fmt: skip
        self.withdraw_m = withdraw_m
        self.closed_below_m, self.open_above_m, self.object_width_m = closed_below_m, open_above_m, object_width_m
        self._clear_state()

    def _clear_state(self) -> None:
        #: "free" (no object held), "grasped", "released" or "done"
        self.phase = "free"
        #: task z [m] of the TCP where the policy let go (None before a release)
        self.release_height_m: float | None = None
        #: the open width [m] the policy commanded there, which the hold keeps
        self.release_width_m = self.open_above_m
        #: the hold once done: (T_task_tcp (4, 4), gripper width [m])
        self.hold: tuple[np.ndarray, float] | None = None
        #: when the hold began [s on the run's clock]; None: not (yet)
        self.done_at: float | None = None

    @property
    def finished_at(self) -> float | None:
        """When the hold began (the withdrawal was seen), else the inner policy's."""
        return self.done_at if self.done_at is not None else self.inner.finished_at

    def reset(self, seed: int) -> None:
        super().reset(seed)
        self._clear_state()

    def observe(self, obs: Observation) -> None:
        if self.phase != "done":
            self.inner.observe(obs)

    def predict(self, obs: Observation) -> Trajectory:
        if self.phase == "done":
            return self._held(obs)
        traj = self.inner.predict(obs)
        width_now = float(traj.sample(obs.t)[2])
        height = float(obs.T_task_tcp[2, 3])
        closed = width_now <= self.closed_below_m
        # the withdrawal is measured first: once the TCP is up there, a new chunk that closes
        # the fingers again (to go back for the object) does not undo it
        if self.phase == "released" and height >= self.release_height_m + self.withdraw_m:
            self.phase, self.done_at = "done", obs.t
            self.hold = (obs.T_task_tcp.copy(), self.release_width_m)
            return self._held(obs)
        if closed and obs.gripper_width >= self.object_width_m:
            self.phase, self.release_height_m = "grasped", None
        elif self.phase == "grasped" and width_now >= self.open_above_m:
            self.phase, self.release_height_m, self.release_width_m = "released", height, width_now
        elif self.phase == "released" and closed:
            self.phase, self.release_height_m = "free", None
        return traj

    def _held(self, obs: Observation) -> Trajectory:
        T_task_tcp, width = self.hold
        return Trajectory.hold(obs.t, T_task_tcp, width)
