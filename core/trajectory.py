"""TCP trajectories and the buffer that merges a policy's successive predictions.

A :class:`Trajectory` is ``N`` waypoints of the TCP in one named frame:

* ``times`` ``(N,)`` [s], strictly increasing, on the run's clock;
* ``positions`` ``(N, 3)`` [m];
* ``quats`` ``(N, 4)`` unit quaternions, **wxyz**;
* ``gripper`` ``(N,)`` gripper width [m].

Sampling is vectorised, and times outside ``[times[0], times[-1]]`` hold the first / last
waypoint. Between waypoints, ``interpolation`` says how:

* ``"linear"`` (UMI's own interpolator): positions and widths lerped, rotations slerped; the
  velocity steps at every waypoint;
* ``"pchip"``: a monotone cubic Hermite spline (Fritsch-Carlson tangents, as
  ``scipy.interpolate.PchipInterpolator``) through each axis of the positions, the widths and
  the accumulated rotation: the rotation vectors of the waypoint-to-waypoint steps (body frame,
  short arc) summed from the first waypoint, ``r_k``; between waypoints ``i`` and ``i + 1`` the
  rotation is ``q_i * exp(r(t) - r_i)``, which reaches ``q_{i+1}`` exactly. The velocity is
  continuous at the waypoints (the angular velocity too, up to the small rotation of one step;
  exactly for turns about a fixed axis), no axis overshoots its neighbouring waypoints (a width
  never leaves the commanded range), and a turn at a constant rate is the slerp of ``"linear"``.
  The limiter acts per axis, so the path between waypoints depends on the frame the
  trajectory is expressed in (the buffer's: the task frame); the linear path does not.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from functools import cached_property
from typing import Literal

import numpy as np

from core import geometry as geo
from core.errors import TrajectoryError
from core.values import PreviewTargets

#: Largest deviation of a quaternion norm from 1 that is silently renormalised.
UNIT_QUAT_TOLERANCE = 1e-3

#: How a trajectory is sampled between its waypoints (see the module docstring).
Interpolation = Literal["linear", "pchip"]
INTERPOLATIONS: tuple[str, ...] = ("linear", "pchip")


def check_interpolation(interpolation: str) -> None:
    """Raise :class:`~core.errors.TrajectoryError` unless ``interpolation`` is one of :data:`INTERPOLATIONS`."""
    if interpolation not in INTERPOLATIONS:
        raise TrajectoryError(
            f"unknown trajectory interpolation {interpolation!r}; choose one of {', '.join(INTERPOLATIONS)}"
        )


#: Merge knots closer than this [s] to the previous knot are dropped (round-off duplicates).
_KNOT_EPS = 1e-9


@dataclass(frozen=True)
class Trajectory:
    """Timestamped TCP waypoints in ``frame`` (``"task"`` or ``"tcp"``: relative to the TCP),
    sampled between them by ``interpolation``."""

    times: np.ndarray
    positions: np.ndarray
    quats: np.ndarray
    gripper: np.ndarray
    frame: str = "task"
    interpolation: Interpolation = "linear"

    def __post_init__(self) -> None:
        times = np.asarray(self.times, dtype=np.float64).reshape(-1)
        n = times.shape[0]
        positions = np.asarray(self.positions, dtype=np.float64)
        quats = np.asarray(self.quats, dtype=np.float64)
        gripper = np.asarray(self.gripper, dtype=np.float64).reshape(-1)
        if n == 0:
            raise TrajectoryError("a trajectory needs at least one waypoint")
        check_interpolation(self.interpolation)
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
    def from_transforms(
        cls, times: np.ndarray, T: np.ndarray, gripper: np.ndarray, frame: str = "task",
        interpolation: Interpolation = "linear",
    ) -> Trajectory:  # fmt: skip
        """Build from ``(N, 4, 4)`` transforms."""
        p, q = geo.transform_to_pose(np.asarray(T))
        return cls(times, p, q, gripper, frame, interpolation)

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
        if self.interpolation == "pchip":
            values = self._spline_values
            h = (t1 - t0)[..., None]
            m0, m1 = self._spline_slopes[i0] * h, self._spline_slopes[i1] * h
            s1 = alpha[..., None]
            s2, s3 = s1 * s1, s1 * s1 * s1
            v = ((2 * s3 - 3 * s2 + 1) * values[i0] + (s3 - 2 * s2 + s1) * m0
                 + (3 * s2 - 2 * s3) * values[i1] + (s3 - s2) * m1)  # fmt: skip
            q = geo.quat_multiply(self.quats[i0], geo.rotvec_to_quat(v[..., 4:] - values[i0][..., 4:]))
            return v[..., :3], q, v[..., 3]
        p = self.positions[i0] + alpha[..., None] * (self.positions[i1] - self.positions[i0])
        q = geo.quat_slerp(self.quats[i0], self.quats[i1], alpha)
        g = self.gripper[i0] + alpha * (self.gripper[i1] - self.gripper[i0])
        return p, q, g

    @cached_property
    def _spline_values(self) -> np.ndarray:
        """``(N, 7)``: positions [m], width [m] and accumulated rotation [rad] side by side, the
        components the ``"pchip"`` spline runs through (see the module docstring)."""
        steps = geo.quat_multiply(geo.quat_conjugate(self.quats[:-1]), self.quats[1:])
        steps = np.where(steps[:, :1] < 0.0, -steps, steps)  # the short arc
        accumulated = np.concatenate([np.zeros((1, 3)), np.cumsum(geo.quat_to_rotvec(steps), axis=0)])
        return np.concatenate([self.positions, self.gripper[:, None], accumulated], axis=1)

    @cached_property
    def _spline_slopes(self) -> np.ndarray:
        """``(N, 7)`` derivatives [unit/s] of :attr:`_spline_values` at the waypoints."""
        return pchip_slopes(self.times, self._spline_values)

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
        return Trajectory.from_transforms(self.times, T_new_old @ self.transforms(), self.gripper, new_frame,
                                          self.interpolation)  # fmt: skip

    def resample(self, times: np.ndarray) -> Trajectory:
        """Waypoints at the given (strictly increasing) times."""
        p, q, g = self.sample(times)
        return replace(self, times=times, positions=p, quats=q, gripper=g)

    def after(self, t: float) -> Trajectory | None:
        """Waypoints strictly later than ``t``, or ``None`` if there are none."""
        keep = self.times > t
        if not np.any(keep):
            return None
        return replace(self, times=self.times[keep], positions=self.positions[keep], quats=self.quats[keep],
                       gripper=self.gripper[keep])  # fmt: skip

    def shifted(self, dt: float) -> Trajectory:
        """The same trajectory ``dt`` seconds later."""
        return replace(self, times=self.times + dt)

    def interpolated(self, interpolation: Interpolation) -> Trajectory:
        """The same waypoints, sampled by ``interpolation`` between them."""
        return self if interpolation == self.interpolation else replace(self, interpolation=interpolation)

    @classmethod
    def hold(cls, t: float, T: np.ndarray, gripper: float, frame: str = "task") -> Trajectory:
        """A one-waypoint trajectory that holds pose ``T`` from time ``t`` on."""
        return cls.from_transforms(np.array([t]), np.asarray(T)[None], np.array([gripper]), frame)


def pchip_slopes(times: np.ndarray, values: np.ndarray) -> np.ndarray:
    """Derivatives ``(N, D)`` of a monotone cubic Hermite spline through ``values`` ``(N, D)`` at
    ``times`` ``(N,)`` [s], each column on its own (Fritsch and Carlson, 1980).

    Interior waypoints get the weighted harmonic mean of the two neighbouring secant slopes, or
    0 where those differ in sign or one is 0 (a local extremum stays one); the end waypoints the
    one-sided three-point estimate, limited so as not to overshoot. Two waypoints: the secant.
    The same slopes as ``scipy.interpolate.PchipInterpolator``.
    """
    times = np.asarray(times, dtype=np.float64)
    values = np.asarray(values, dtype=np.float64)
    n = times.shape[0]
    if n < 2:
        return np.zeros_like(values)
    h = np.diff(times)[:, None]
    delta = np.diff(values, axis=0) / h
    if n == 2:
        return np.repeat(delta, 2, axis=0)
    slopes = np.zeros_like(values)
    w1 = 2.0 * h[1:] + h[:-1]
    w2 = h[1:] + 2.0 * h[:-1]
    d0, d1 = delta[:-1], delta[1:]
    same_sign = (np.sign(d0) * np.sign(d1)) > 0
    with np.errstate(divide="ignore", invalid="ignore"):
        harmonic = (w1 + w2) / (w1 / d0 + w2 / d1)
    slopes[1:-1] = np.where(same_sign, harmonic, 0.0)
    slopes[0] = _pchip_end_slope(h[0], h[1], delta[0], delta[1])
    slopes[-1] = _pchip_end_slope(h[-1], h[-2], delta[-1], delta[-2])
    return slopes


def _pchip_end_slope(h0: np.ndarray, h1: np.ndarray, d0: np.ndarray, d1: np.ndarray) -> np.ndarray:
    """End slope of :func:`pchip_slopes`: the three-point estimate, kept from overshooting."""
    m = ((2.0 * h0 + h1) * d0 - h0 * d1) / (h0 + h1)
    m = np.where(np.sign(m) != np.sign(d0), 0.0, m)
    return np.where((np.sign(d0) != np.sign(d1)) & (np.abs(m) > np.abs(3.0 * d0)), 3.0 * d0, m)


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

    Everything the buffer holds is sampled by its ``interpolation`` (the new trajectories are
    taken with it, whatever they carried). With ``"pchip"`` the merged trajectory samples like
    the new one from its second waypoint after ``now + w`` on (a spline's slope at a waypoint
    depends on its neighbours).
    """

    def __init__(self, smoothing_window: float = 0.1, interpolation: Interpolation = "linear") -> None:
        if smoothing_window < 0.0:
            raise TrajectoryError(f"smoothing_window must be >= 0 s, got {smoothing_window}")
        check_interpolation(interpolation)
        self.smoothing_window = float(smoothing_window)
        self.interpolation: Interpolation = interpolation
        self.current: Trajectory | None = None

    def reset(self) -> None:
        self.current = None

    def merge(self, new: Trajectory, now: float) -> Trajectory:
        """Merge ``new`` (task frame) into the buffer at time ``now``; returns the result."""
        if new.frame != "task":
            raise TrajectoryError(
                f"the buffer holds task-frame trajectories, got frame {new.frame!r}; convert it with Trajectory.in_frame first"
            )
        new = new.interpolated(self.interpolation)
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
            interpolation=self.interpolation,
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
