"""Simulated odometry: ground truth through a configurable tracker model, on the sim clock only.

The runtime calls :meth:`SimOdometry.observe` with the true ``T_task_base`` every physics step.
The model turns that stream into what a tracker would report:

1. **Rate** – a measurement is taken at the first physics step at or after each tick of a
   ``rate_hz`` clock started at reset (phase kept; no rate = every physics step). Its
   ``stamp`` is the physics time it was taken at.
2. **Error** – ``T_meas = D @ T_true`` then white noise: ``R = exp(n_r) R``, ``p = p + n_p``
   (both in the task frame). ``D = [R_z(yaw_d) | p_d]`` is the slowly drifting world error of a
   visual-inertial tracker: ``p_d`` and ``yaw_d`` are random walks (std ``sigma * sqrt(dt)`` per
   sample) and take a random step at each **jump** (relocalisation, Poisson in time).
3. **Dropouts** – at each sample, with ``dropout_probability`` a dropout of uniform duration
   starts. ``stale``: no samples are produced meanwhile (readers see the age grow);
   ``invalid``: samples keep coming, marked invalid, carrying the last valid pose.
4. **Latency** – a sample becomes readable at ``stamp + latency + U(0, jitter)``; delivery
   order is kept (a sample is never readable before an older one).

``read(now)`` returns the newest sample readable at ``now`` (``now`` must not go backwards).
All randomness comes from a child of the generator given to :meth:`reset` (``rng.spawn``, which
does not advance the parent's stream); no wall-clock time is used.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from core.errors import GeometryError, MobilizeError
from core.geometry import make_transform, rotvec_to_matrix, yaw_rotation
from core.interfaces.odometry import OdometrySource
from core.values import OdometryReading
from odometry.sim.config import SimOdometryOptions

#: pending samples kept if ``read`` is never called (at 200 Hz: 20 s); the oldest go first
_MAX_PENDING = 4096
#: slack when comparing a physics time with a rate tick or an availability time [s]
_TICK_EPS_S = 1e-9


@dataclass(frozen=True)
class _Sample:
    stamp: float  #: measurement time [s]
    available: float  #: time from which it can be read [s]
    T_task_base: np.ndarray  #: (4, 4) measured pose
    valid: bool
    reason: str


class SimOdometry(OdometrySource):
    """A tracker model over ground truth; see the module docstring. Build with :func:`build`."""

    def __init__(self, options: SimOdometryOptions) -> None:
        self.options = options
        #: nominal rate [Hz]; inf = one sample per physics step
        self.rate_hz = float(options.rate_hz) if options.rate_hz is not None else math.inf
        self.latency_s = float(options.latency_s)
        #: counters: samples, dropouts, jumps, overflow (pending samples discarded)
        self.stats: dict[str, int] = {"samples": 0, "dropouts": 0, "jumps": 0, "overflow": 0}
        self._period = 1.0 / options.rate_hz if options.rate_hz is not None else 0.0
        self._has_drift = (
            options.drift_position_m_per_sqrt_s > 0.0 or options.drift_yaw_rad_per_sqrt_s > 0.0 or options.jump_rate_hz > 0.0
        )
        self._rng: np.random.Generator | None = None
        self._pending: deque[_Sample] = deque()
        self._current: _Sample | None = None
        self._next_tick = 0.0
        self._last_sample_t = 0.0
        self._last_available = -math.inf
        self._drift_p = np.zeros(3)
        self._drift_yaw = 0.0
        self._dropout_until = -math.inf
        self._last_valid_T = np.eye(4)

    # --- interface ------------------------------------------------------------------------

    def reset(self, t: float, T_task_base: np.ndarray, rng: np.random.Generator) -> None:
        """Forget everything; start the tracker at time ``t`` [s] at the true pose ``T_task_base``."""
        T = _checked_pose(T_task_base)
        # a child stream: the model's draws never shift the random streams of the task or policy
        self._rng = rng.spawn(1)[0]
        self._pending.clear()
        self._current = None
        self._next_tick = t
        self._last_sample_t = t
        self._last_available = -math.inf
        self._drift_p = np.zeros(3)
        self._drift_yaw = 0.0
        self._dropout_until = -math.inf
        self._last_valid_T = T.copy()
        for key in self.stats:
            self.stats[key] = 0
        if self.options.warm_start:
            stamp = t - self.latency_s
            self._current = _Sample(stamp, t, self._measure(T), True, "")
            self._last_valid_T = self._current.T_task_base
            self._last_available = t

    def observe(self, t: float, T_task_base: np.ndarray) -> None:
        """Ground truth ``T_task_base`` (4, 4) at physics time ``t`` [s]; may take a measurement."""
        if self._rng is None:
            raise MobilizeError("SimOdometry.observe() called before reset(); call reset(t, T_task_base, rng) first")
        if self._period > 0.0:
            if t + _TICK_EPS_S < self._next_tick:
                return
            self._next_tick += self._period
            if self._next_tick <= t:  # fell more than a period behind (coarse physics): re-phase
                self._next_tick = t + self._period
        T = _checked_pose(T_task_base)
        opt = self.options
        rng = self._rng
        dt = max(t - self._last_sample_t, 0.0)
        self._last_sample_t = t
        if self._has_drift:
            self._advance_drift(dt)
        if t >= self._dropout_until and opt.dropout_probability > 0.0 and rng.random() < opt.dropout_probability:
            lo, hi = opt.dropout_duration_s
            self._dropout_until = t + rng.uniform(lo, hi)
            self.stats["dropouts"] += 1
        if t < self._dropout_until:
            if opt.dropout_mode == "stale":
                return
            sample_T, valid, reason = self._last_valid_T, False, "dropout"
        else:
            sample_T, valid, reason = self._measure(T), True, ""
            self._last_valid_T = sample_T
        delay = self.latency_s + (rng.uniform(0.0, opt.latency_jitter_s) if opt.latency_jitter_s > 0.0 else 0.0)
        available = max(t + delay, self._last_available)
        self._last_available = available
        if len(self._pending) >= _MAX_PENDING:
            self._pending.popleft()
            self.stats["overflow"] += 1
        self._pending.append(_Sample(t, available, sample_T, valid, reason))
        self.stats["samples"] += 1

    def read(self, now: float) -> OdometryReading:
        """The newest sample readable at ``now`` [s]; invalid (identity) before the first one."""
        # float slack so that stamp + latency == now counts as readable (never a future stamp)
        while self._pending and self._pending[0].available <= now + _TICK_EPS_S and self._pending[0].stamp <= now:
            self._current = self._pending.popleft()
        s = self._current
        if s is None:
            return OdometryReading(stamp=now, T_task_base=np.eye(4), valid=False, age=0.0, reason="no pose yet")
        age = now - s.stamp
        valid, reason = s.valid, s.reason
        if valid and self.options.timeout_s is not None and age > self.options.timeout_s:
            valid, reason = False, "timeout"
        return OdometryReading(stamp=s.stamp, T_task_base=s.T_task_base.copy(), valid=valid, age=age, reason=reason)

    # --- model ----------------------------------------------------------------------------

    def _advance_drift(self, dt: float) -> None:
        opt = self.options
        rng = self._rng
        assert rng is not None
        if opt.drift_position_m_per_sqrt_s > 0.0:
            self._drift_p = self._drift_p + rng.normal(0.0, opt.drift_position_m_per_sqrt_s * math.sqrt(dt), 3)
        if opt.drift_yaw_rad_per_sqrt_s > 0.0:
            self._drift_yaw += float(rng.normal(0.0, opt.drift_yaw_rad_per_sqrt_s * math.sqrt(dt)))
        if opt.jump_rate_hz > 0.0 and rng.random() < -math.expm1(-opt.jump_rate_hz * dt):
            self._drift_p = self._drift_p + rng.normal(0.0, opt.jump_position_m, 3)
            self._drift_yaw += float(rng.normal(0.0, opt.jump_yaw_rad))
            self.stats["jumps"] += 1

    def _measure(self, T_true: np.ndarray) -> np.ndarray:
        """Drift, then white noise, applied to a true pose (a new array)."""
        opt = self.options
        rng = self._rng
        assert rng is not None
        T = make_transform(yaw_rotation(self._drift_yaw), self._drift_p) @ T_true if self._has_drift else T_true.copy()
        if opt.rotation_noise_rad > 0.0:
            T[:3, :3] = rotvec_to_matrix(rng.normal(0.0, opt.rotation_noise_rad, 3)) @ T[:3, :3]
        if opt.position_noise_m > 0.0:
            T[:3, 3] += rng.normal(0.0, opt.position_noise_m, 3)
        return T

    @property
    def drift(self) -> np.ndarray:
        """The current world error ``D`` (4, 4) of the model (identity without drift or jumps)."""
        return make_transform(yaw_rotation(self._drift_yaw), self._drift_p)


def _checked_pose(T_task_base: np.ndarray) -> np.ndarray:
    T = np.asarray(T_task_base, dtype=np.float64)
    if T.shape != (4, 4) or not np.all(np.isfinite(T)):
        raise GeometryError(f"T_task_base must be a finite (4, 4) transform, got shape {T.shape}")
    return T


def build(options: SimOdometryOptions, context: object) -> SimOdometry:
    """Plugin factory for ``sim``, ``sim_arkit`` and ``sim_mocap`` (the context is not needed)."""
    return SimOdometry(options)
