"""Go to the task's ready pose first, then hand over to the policy (``[run] start_at_ready_pose``).

A policy trained on hand-held demonstrations has only seen episodes that start where the
person held the gripper: the task's ready pose (``Task.ready_tcp_pose``, task frame). A robot
starts wherever its default posture puts the TCP (the Go2 + ARX5's is 0.3 m higher, pointing
forward), and from a first view it never saw the policy does not know what to do. As on a real
robot, :class:`ReadyPoseFirst` first moves the TCP to the ready pose, then starts the policy:

* the first prediction plans one move: a straight line (position lerp, orientation slerp, a
  smoothstep in time: it starts and ends at rest) from the observed TCP to the ready pose,
  timed at ``speed_m_s`` and ``turn_rad_s`` on average (at least :data:`MIN_MOVE_S`), the
  gripper held at its observed width;
* until the TCP is within ``tolerance_m`` and ``tolerance_rad`` of the ready pose, every
  prediction is the rest of that move (re-planning from rest at every prediction would crawl),
  then the ready pose held while a lagging controller catches up; the inner policy sees none
  of these observations;
* from the first observation within the tolerance on, every observation and prediction is
  the inner policy's, which thus starts from the ready pose, as in its demonstrations; that
  observation's time is ``started_at``, and the task's time limit counts from it (the inner
  policy gets the whole episode length on every body).

A floating gripper starts at the ready pose, so for it this changes nothing.
"""

from __future__ import annotations

import numpy as np

from core import geometry as geo
from core.errors import ConfigError
from core.interfaces.policy import PolicyWrapper, TrajectoryPolicy
from core.trajectory import Trajectory
from core.values import Observation

#: shortest move to the ready pose [s] (a near-zero distance still gets a smooth command)
MIN_MOVE_S = 0.5
#: waypoints of one move
MOVE_WAYPOINTS = 20


class ReadyPoseFirst(PolicyWrapper):
    """``inner``, after a move to ``T_task_ready`` ``(4, 4)`` (see the module docstring)."""

    def __init__(self, inner: TrajectoryPolicy, T_task_ready: np.ndarray, speed_m_s: float = 0.15,
                 turn_rad_s: float = 0.6, tolerance_m: float = 0.01, tolerance_rad: float = 0.05) -> None:  # fmt: skip
        super().__init__(inner)
        if min(speed_m_s, turn_rad_s, tolerance_m, tolerance_rad) <= 0:
            raise ConfigError("the ready-pose move needs positive speeds and tolerances, got "
                              f"{speed_m_s} m/s, {turn_rad_s} rad/s, {tolerance_m} m, {tolerance_rad} rad")  # fmt: skip
        self.T_task_ready = np.asarray(T_task_ready, dtype=np.float64)
        if not geo.is_rigid(self.T_task_ready):
            raise ConfigError("the ready pose must be a rigid (4, 4) transform")
        self.speed_m_s, self.turn_rad_s = speed_m_s, turn_rad_s
        self.tolerance_m, self.tolerance_rad = tolerance_m, tolerance_rad
        #: time [s] the inner policy took over (None: still moving to the ready pose)
        self.handed_over_at: float | None = None
        self._move: Trajectory | None = None

    @property
    def started_at(self) -> float | None:
        """The hand-over: the move to the ready pose is not the policy's time."""
        return self.handed_over_at

    def reset(self, seed: int) -> None:
        super().reset(seed)
        self.handed_over_at = None
        self._move = None

    def _offsets(self, T_task_tcp: np.ndarray) -> tuple[float, float]:
        """Distance [m] and rotation angle [rad] from ``T_task_tcp`` to the ready pose."""
        d = float(np.linalg.norm(self.T_task_ready[:3, 3] - T_task_tcp[:3, 3]))
        a = float(geo.geodesic_angle(T_task_tcp[:3, :3], self.T_task_ready[:3, :3]))
        return d, a

    def _ready(self, obs: Observation) -> bool:
        if self.handed_over_at is None:
            d, a = self._offsets(obs.T_task_tcp)
            if d <= self.tolerance_m and a <= self.tolerance_rad:
                self.handed_over_at = obs.t
        return self.handed_over_at is not None

    def observe(self, obs: Observation) -> None:
        if self._ready(obs):
            self.inner.observe(obs)

    def predict(self, obs: Observation) -> Trajectory:
        if self._ready(obs):
            return self.inner.predict(obs)
        if self._move is None:
            self._move = self._plan(obs)
        if obs.t >= self._move.end:
            return Trajectory.hold(obs.t, self.T_task_ready, float(self._move.gripper[-1]))
        return self._move.resample(np.concatenate([[obs.t], self._move.times[self._move.times > obs.t]]))

    def _plan(self, obs: Observation) -> Trajectory:
        """The move from ``obs.T_task_tcp`` to the ready pose (see the module docstring)."""
        d, a = self._offsets(obs.T_task_tcp)
        duration = max(MIN_MOVE_S, d / self.speed_m_s, a / self.turn_rad_s)
        s = np.linspace(0.0, 1.0, MOVE_WAYPOINTS)
        line = Trajectory.from_transforms(np.array([0.0, 1.0]), np.stack([obs.T_task_tcp, self.T_task_ready]),
                                          np.full(2, obs.gripper_width))  # fmt: skip
        along = line.resample(s * s * (3.0 - 2.0 * s))  # lerp + slerp at smoothstep times: starts and ends at rest
        return Trajectory(obs.t + duration * s, along.positions, along.quats, along.gripper, frame="task")
