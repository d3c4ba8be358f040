"""TCP trajectories and the buffer that merges a policy's successive predictions.

A :class:`Trajectory` is ``N`` waypoints of the TCP in one named frame:

* ``times`` ``(N,)`` [s], strictly increasing, on the run's clock;
* ``positions`` ``(N, 3)`` [m];
* ``quats`` ``(N, 4)`` unit quaternions, **wxyz**;
* ``gripper`` ``(N,)`` gripper width [m].

Sampling is vectorised: positions and widths are lerped, rotations slerped, and times outside
``[times[0], times[-1]]`` hold the first / last waypoint.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from core import geometry as geo
from core.errors import TrajectoryError
from core.values import PreviewTargets

#: Largest deviation of a quaternion norm from 1 that is silently renormalised.
UNIT_QUAT_TOLERANCE = 1e-3

#: Merge knots closer than this [s] to the previous knot are dropped (round-off duplicates).
_KNOT_EPS = 1e-9


@dataclass(frozen=True)
class Trajectory:
    """Timestamped TCP waypoints in ``frame`` (``"task"`` or ``"tcp"``: relative to the TCP)."""

    times: np.ndarray
    positions: np.ndarray
    quats: np.ndarray
    gripper: np.ndarray
    frame: str = "task"

    def __post_init__(self) -> None:
        times = np.asarray(self.times, dtype=np.float64).reshape(-1)
        n = times.shape[0]
        positions = np.asarray(self.positions, dtype=np.float64)
        quats = np.asarray(self.quats, dtype=np.float64)
        gripper = np.asarray(self.gripper, dtype=np.float64).reshape(-1)
        if n == 0:
            raise TrajectoryError("a trajectory needs at least one waypoint")
        for name, arr, shape in (
            ("positions", positions, (n, 3)),
            ("quats", quats, (n, 4)),
            ("gripper", gripper, (n,)),
        ):
            if arr.shape != shape:
                raise TrajectoryError(f"trajectory {name} must have shape {shape}, got {arr.shape}")
        for name, arr in (("times", times), ("positions", positions), ("quats", quats), ("gripper", gripper)):
            if not np.all(np.isfinite(arr)):
                raise TrajectoryError(f"trajectory {name} contains NaN or Inf; refusing it")
        if n > 1 and np.any(np.diff(times) <= 0.0):
            i = int(np.argmax(np.diff(times) <= 0.0))
            raise TrajectoryError(
                f"trajectory timestamps must be strictly increasing: times[{i}]={times[i]:.6f} s, "
                f"times[{i + 1}]={times[i + 1]:.6f} s; sort the waypoints or drop duplicates"
            )
        norms = np.linalg.norm(quats, axis=-1)
        if np.any(np.abs(norms - 1.0) > UNIT_QUAT_TOLERANCE):
            i = int(np.argmax(np.abs(norms - 1.0)))
            raise TrajectoryError(
                f"trajectory quaternion {i} has norm {norms[i]:.6f}; quaternions must be unit "
                f"(wxyz) within {UNIT_QUAT_TOLERANCE}; normalise them before building the trajectory"
            )
        object.__setattr__(self, "times", times)
        object.__setattr__(self, "positions", positions)
        object.__setattr__(self, "quats", quats / norms[:, None])
        object.__setattr__(self, "gripper", gripper)

    # --- construction -------------------------------------------------------------------

    @classmethod
    def from_transforms(cls, times: np.ndarray, T: np.ndarray, gripper: np.ndarray, frame: str = "task") -> Trajectory:
        """Build from ``(N, 4, 4)`` transforms."""
        p, q = geo.transform_to_pose(np.asarray(T))
        return cls(times, p, q, gripper, frame)

    def __len__(self) -> int:
        return self.times.shape[0]

    @property
    def start(self) -> float:
        return float(self.times[0])

    @property
    def end(self) -> float:
        return float(self.times[-1])

    # --- sampling -----------------------------------------------------------------------

    def sample(self, t: np.ndarray | float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Positions ``(..., 3)``, quaternions ``(..., 4)`` and widths ``(...)`` at times ``t``."""
        t = np.asarray(t, dtype=np.float64)
        if len(self) == 1:
            shape = t.shape
            return (
                np.broadcast_to(self.positions[0], (*shape, 3)).copy(),
                np.broadcast_to(self.quats[0], (*shape, 4)).copy(),
                np.full(shape, self.gripper[0]),
            )
        tc = np.clip(t, self.times[0], self.times[-1])
        i1 = np.clip(np.searchsorted(self.times, tc, side="right"), 1, len(self) - 1)
        i0 = i1 - 1
        t0, t1 = self.times[i0], self.times[i1]
        alpha = (tc - t0) / (t1 - t0)
        p = self.positions[i0] + alpha[..., None] * (self.positions[i1] - self.positions[i0])
        q = geo.quat_slerp(self.quats[i0], self.quats[i1], alpha)
        g = self.gripper[i0] + alpha * (self.gripper[i1] - self.gripper[i0])
        return p, q, g

    def sample_transforms(self, t: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
        """``(T (..., 4, 4), width (...))`` at times ``t``."""
        p, q, g = self.sample(t)
        return geo.pose_to_transform(p, q), g

    def transforms(self) -> np.ndarray:
        """All waypoints as ``(N, 4, 4)`` transforms."""
        return geo.pose_to_transform(self.positions, self.quats)

    # --- transformation -----------------------------------------------------------------

    def in_frame(self, T_new_old: np.ndarray, new_frame: str) -> Trajectory:
        """The same waypoints expressed in another frame: ``T_new = T_new_old @ T_old``."""
        return Trajectory.from_transforms(self.times, T_new_old @ self.transforms(), self.gripper, new_frame)

    def resample(self, times: np.ndarray) -> Trajectory:
        """Waypoints at the given (strictly increasing) times."""
        p, q, g = self.sample(times)
        return Trajectory(times, p, q, g, self.frame)

    def after(self, t: float) -> Trajectory | None:
        """Waypoints strictly later than ``t``, or ``None`` if there are none."""
        keep = self.times > t
        if not np.any(keep):
            return None
        return Trajectory(self.times[keep], self.positions[keep], self.quats[keep], self.gripper[keep], self.frame)

    def shifted(self, dt: float) -> Trajectory:
        """The same trajectory ``dt`` seconds later."""
        return Trajectory(self.times + dt, self.positions, self.quats, self.gripper, self.frame)

    @classmethod
    def hold(cls, t: float, T: np.ndarray, gripper: float, frame: str = "task") -> Trajectory:
        """A one-waypoint trajectory that holds pose ``T`` from time ``t`` on."""
        return cls.from_transforms(np.array([t]), np.asarray(T)[None], np.array([gripper]), frame)


class TrajectoryBuffer:
    """The trajectory the controller tracks, updated by each new policy prediction.

    ``merge(new, now)`` keeps the current target at ``now`` as the one past sample, drops the
    new prediction's waypoints at or before ``now`` (they are in the past: the old trajectory
    already decided them), and cross-fades from the old to the new trajectory over
    ``smoothing_window`` seconds ``w``: at time ``t`` the weight of the new trajectory is
    ``alpha = (t - now) / w`` clipped to [0, 1] (linear blend for positions and widths, slerp
    for rotations, so the blend stays a unit quaternion). With an empty buffer the new
    trajectory is taken as is.

    The merged waypoints (knots) are ``now``, every waypoint of the old and of the new
    trajectory inside ``(now, now + w)``, ``now + w`` itself, and the new waypoints after it.
    The blend is exact at the knots and interpolated between them; from ``now + w`` on the
    merged trajectory samples exactly like the new one (its knot at ``now + w`` lies on the new
    trajectory, so a sparse new trajectory is not smeared out to its first future waypoint).
    With ``w = 0`` the knots are ``now`` and the new waypoints after it.
    """

    def __init__(self, smoothing_window: float = 0.1) -> None:
        if smoothing_window < 0.0:
            raise TrajectoryError(f"smoothing_window must be >= 0 s, got {smoothing_window}")
        self.smoothing_window = float(smoothing_window)
        self.current: Trajectory | None = None

    def reset(self) -> None:
        self.current = None

    def merge(self, new: Trajectory, now: float) -> Trajectory:
        """Merge ``new`` (task frame) into the buffer at time ``now``; returns the result."""
        if new.frame != "task":
            raise TrajectoryError(
                f"the buffer holds task-frame trajectories, got frame {new.frame!r}; convert it with Trajectory.in_frame first"
            )
        old = self.current
        if old is None:
            self.current = new
            return new
        future = new.after(now)
        if future is None:  # nothing new lies ahead: keep what we have
            return old
        p_now, q_now, g_now = old.sample(now)
        w = self.smoothing_window
        end = now + w
        if w > 0.0:
            inside = [ts[(ts > now) & (ts < end)] for ts in (old.times, future.times)]
            times = np.concatenate([*inside, [end], future.times[future.times > end]])
        else:
            times = future.times
        times = np.unique(times)
        # drop knots closer than _KNOT_EPS to the previous one (float round-off of now + w)
        gaps = np.diff(np.concatenate([[now], times]))
        times = times[gaps > _KNOT_EPS]
        p_old, q_old, g_old = old.sample(times)
        p_new, q_new, g_new = new.sample(times)
        alpha = np.clip((times - now) / w, 0.0, 1.0) if w > 0.0 else np.ones_like(times)
        p = p_old + alpha[:, None] * (p_new - p_old)
        q = geo.quat_slerp(q_old, q_new, alpha)
        g = g_old + alpha * (g_new - g_old)
        merged = Trajectory(
            np.concatenate([[now], times]),
            np.concatenate([p_now[None], p]),
            np.concatenate([q_now[None], q]),
            np.concatenate([[g_now], g]),
        )
        self.current = merged
        return merged

    def preview(self, now: float, offsets: np.ndarray) -> PreviewTargets | None:
        """Targets at ``now + offsets`` [s]; ``None`` while the buffer is empty."""
        if self.current is None:
            return None
        times = now + np.asarray(offsets, dtype=np.float64)
        T, g = self.current.sample_transforms(times)
        return PreviewTargets(now=now, times=times, T_task_tcp=T, gripper_width=g)
