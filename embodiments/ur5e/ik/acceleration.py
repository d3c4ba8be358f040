"""A per-joint acceleration limit on a sequence of joint position targets.

The IK solution of each control step jumps wherever the TCP target does: at a new policy chunk,
at a cross-fade, at a hand-over. A stiff position servo follows such a jump with an
acceleration the hand-held gripper (a compliant hand) never produces, and a cup held between
the fingers swings. :class:`AccelerationLimiter` moves the command towards the solution at
most ``limit`` [rad/s²] faster or slower than the last step, and no faster than it could stop
in the distance left, so it arrives without overshooting; a command
that would leave the joint range stops on its bound.

Shapes: joint vectors ``(n,)`` [rad], velocities [rad/s]; one call per control period ``dt`` [s].
"""

from __future__ import annotations

import numpy as np


class AccelerationLimiter:
    """``step(q_goal)`` -> the next command; ``reset(q)`` starts at rest at ``q``."""

    def __init__(self, limit: float, dt: float, lower: np.ndarray, upper: np.ndarray) -> None:
        if not (limit > 0.0 and dt > 0.0):
            raise ValueError(f"acceleration limit and period must be > 0, got {limit} rad/s² and {dt} s")
        self.limit, self.dt = float(limit), float(dt)
        self.lower, self.upper = np.asarray(lower, dtype=np.float64), np.asarray(upper, dtype=np.float64)
        self.q: np.ndarray | None = None
        self.velocity: np.ndarray | None = None

    def reset(self, q: np.ndarray) -> None:
        self.q = np.array(q, dtype=np.float64)
        self.velocity = np.zeros_like(self.q)

    def stoppable_speed(self, distance: np.ndarray) -> np.ndarray:
        """The highest speed [rad/s] from which slowing by ``limit * dt`` per period stops
        within ``distance`` [rad]: for ``v = (n + f) limit dt`` (n whole, 0 <= f < 1) the periods
        cover ``limit dt² (n + 1)(n / 2 + f)``."""
        unit = self.limit * self.dt * self.dt
        n = np.floor((np.sqrt(1.0 + 8.0 * distance / unit) - 1.0) / 2.0)
        f = np.clip(distance / (unit * (n + 1.0)) - n / 2.0, 0.0, 1.0)
        return (n + f) * self.limit * self.dt

    def step(self, q_goal: np.ndarray) -> np.ndarray:
        """The command this period, given the unlimited target ``q_goal`` ``(n,)`` [rad]."""
        assert self.q is not None and self.velocity is not None, "reset() first"
        error = np.asarray(q_goal, dtype=np.float64) - self.q
        wanted = np.sign(error) * np.minimum(np.abs(error) / self.dt, self.stoppable_speed(np.abs(error)))
        dv = self.limit * self.dt
        velocity = np.clip(wanted, self.velocity - dv, self.velocity + dv)
        q = np.clip(self.q + velocity * self.dt, self.lower, self.upper)
        self.velocity = (q - self.q) / self.dt
        self.q = q
        return q.copy()
