"""Motion plans of the scripted experts: keyframes in absolute time, smooth in between.

A :class:`Plan` is a list of keyframes ``(t [s], T_task_tcp (4, 4), gripper width [m],
linear velocity v (3,) [m/s])`` on the run's clock, in the task frame. Between two keyframes:

* position: cubic Hermite through the end points with the keyframe velocities (zero
  velocities give the smoothstep ``3 s^2 - 2 s^3``, whose peak speed is 1.5 x the mean);
* rotation: ``R(s) = exp(smoothstep(s) * turn) @ R_start``, where ``turn`` is the segment's
  rotation vector in the task frame: the short way for :meth:`Plan.move` (a slerp), any
  amount and direction for :meth:`Plan.turn_and_move` (a cup turned by 180 deg the chosen way);
* gripper width: linear in time.

Before the first keyframe the plan holds it, after the last one it holds the last.
:meth:`Plan.trajectory` samples ``steps`` waypoints ``dt`` apart from a time on, which is what
a policy emits.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from core import geometry as geo
from core.errors import TrajectoryError
from core.trajectory import Trajectory

#: peak / mean speed of a segment that starts and ends at rest (smoothstep)
PEAK_TO_MEAN_SPEED = 1.5


@dataclass(frozen=True)
class Keyframe:
    """One plan keyframe (see the module docstring); ``turn`` leads here from the previous one."""

    t: float
    T: np.ndarray
    width: float
    v: np.ndarray
    turn: np.ndarray


class Plan:
    """A keyframed TCP plan in the task frame. Build it with chained :meth:`move` / :meth:`hold` calls."""

    def __init__(self, t0: float, T0: np.ndarray, width0: float, v0: np.ndarray | None = None) -> None:
        self.keys: list[Keyframe] = [Keyframe(float(t0), np.asarray(T0, float).copy(), float(width0), _vec(v0), np.zeros(3))]
        #: name -> time [s] of notable instants (a phase machine reads them)
        self.marks: dict[str, float] = {}

    @property
    def start(self) -> float:
        return self.keys[0].t

    @property
    def end(self) -> float:
        return self.keys[-1].t

    @property
    def last(self) -> Keyframe:
        return self.keys[-1]

    # --- building -----------------------------------------------------------------------

    def move(
        self, T: np.ndarray, *, speed: float, angular_speed: float, width: float | None = None,
        min_duration: float = 0.0,
    ) -> Plan:
        """Go to ``T`` (turning the short way) and stop there; the duration keeps the peak speeds
        under ``speed`` [m/s] and ``angular_speed`` [rad/s]."""
        T = np.asarray(T, float)
        turn = geo.matrix_to_rotvec(T[:3, :3] @ self.last.T[:3, :3].T)
        return self.turn_and_move(T[:3, 3], turn, speed=speed, angular_speed=angular_speed, width=width,
                                  min_duration=min_duration)

    def turn_and_move(
        self, p: np.ndarray, turn: np.ndarray, *, speed: float, angular_speed: float, width: float | None = None,
        min_duration: float = 0.0,
    ) -> Plan:
        """Go to position ``p`` [m] while turning by rotation vector ``turn`` (task frame, any
        angle) and stop there; speeds as in :meth:`move`."""
        p, turn = np.asarray(p, float), np.asarray(turn, float)
        dist = float(np.linalg.norm(p - self.last.T[:3, 3]))
        angle = float(np.linalg.norm(turn))
        duration = max(PEAK_TO_MEAN_SPEED * dist / speed, PEAK_TO_MEAN_SPEED * angle / angular_speed, min_duration, 1e-3)
        return self.move_in(p, duration, width, turn=turn)

    def move_in(
        self, p: np.ndarray, duration: float, width: float | None = None, v: np.ndarray | None = None,
        turn: np.ndarray | None = None,
    ) -> Plan:
        """Go to position ``p`` in ``duration`` [s], turning by ``turn`` (default none), arriving
        with velocity ``v`` [m/s] (default at rest)."""
        last = self.last
        turn = np.zeros(3) if turn is None else np.asarray(turn, float).reshape(3)
        R = geo.rotvec_to_matrix(turn) @ last.T[:3, :3]
        width = last.width if width is None else float(width)
        T = geo.make_transform(R, np.asarray(p, float))
        self.keys.append(Keyframe(last.t + float(duration), T, width, _vec(v), turn.copy()))
        return self

    def hold(self, duration: float, width: float | None = None) -> Plan:
        """Stay at the last pose for ``duration`` [s], moving the gripper to ``width`` [m] meanwhile."""
        last = self.last
        if np.any(last.v):
            raise TrajectoryError("hold() needs the plan to be at rest; end the previous segment with v = 0")
        return self.move_in(last.T[:3, 3], duration, width)

    def mark(self, name: str) -> Plan:
        """Remember the current end time under ``name``."""
        self.marks[name] = self.end
        return self

    # --- sampling -----------------------------------------------------------------------

    def sample(self, times: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
        """``(T (n, 4, 4), width (n,))`` at ``times`` [s]."""
        times = np.atleast_1d(np.asarray(times, float))
        kt = np.array([k.t for k in self.keys])
        if len(self.keys) == 1:
            return np.repeat(self.keys[0].T[None], len(times), 0), np.full(len(times), self.keys[0].width)
        tc = np.clip(times, kt[0], kt[-1])
        i = np.clip(np.searchsorted(kt, tc, side="right") - 1, 0, len(kt) - 2)
        out_T = np.empty((len(times), 4, 4))
        out_w = np.empty(len(times))
        for j, (t, seg) in enumerate(zip(tc, i)):
            a, b = self.keys[seg], self.keys[seg + 1]
            h = b.t - a.t
            s = (t - a.t) / h
            h00, h10, h01, h11 = 2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s, -2 * s**3 + 3 * s**2, s**3 - s**2
            p = h00 * a.T[:3, 3] + h10 * h * a.v + h01 * b.T[:3, 3] + h11 * h * b.v
            smooth = 3 * s**2 - 2 * s**3
            out_T[j] = geo.make_transform(geo.rotvec_to_matrix(smooth * b.turn) @ a.T[:3, :3], p)
            out_w[j] = a.width + s * (b.width - a.width)
        return out_T, out_w

    def pose_at(self, t: float) -> tuple[np.ndarray, float]:
        """``(T (4, 4), width)`` at time ``t``."""
        T, w = self.sample(t)
        return T[0], float(w[0])

    def trajectory(self, t: float, steps: int, dt: float) -> Trajectory:
        """``steps`` waypoints ``dt`` [s] apart from ``t`` on, in the task frame."""
        times = t + dt * np.arange(steps)
        T, w = self.sample(times)
        return Trajectory.from_transforms(times, T, w, "task")


def _vec(v: np.ndarray | None) -> np.ndarray:
    return np.zeros(3) if v is None else np.asarray(v, float).reshape(3).copy()
