"""Fault injection for simulated episodes: wrappers around plugins, and step hooks.

Each fault is active on ``[start_s, start_s + duration_s)`` of the run clock and is applied
by wrapping a plugin instance before the episode is built (:func:`inject`), so the runtime
under test is the real one. Used by ``tests/faults/`` and the soak benchmark; plugin authors
can run the same matrix on their own embodiments.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import mujoco
import numpy as np

from core import geometry as geo
from core.interfaces import OdometrySource, TrajectoryPolicy
from core.runtime.episode import Episode, EpisodeParts
from core.trajectory import Trajectory
from core.values import Observation, OdometryReading


@dataclass(frozen=True)
class Fault:
    """One fault: ``kind`` (see :data:`KINDS`), when, and its size."""

    kind: str
    start_s: float
    duration_s: float = float("inf")
    magnitude: float = 0.0  #: m, rad, s, N or a factor, depending on the kind

    def active(self, t: float) -> bool:
        return self.start_s <= t < self.start_s + self.duration_s


class FaultyOdometry(OdometrySource):
    """Wraps a source: ``odometry_dropout`` (no new samples), ``latency_spike`` (+magnitude s),
    ``pose_jump_position`` (+magnitude m along x), ``pose_jump_yaw`` (+magnitude rad)."""

    def __init__(self, inner: OdometrySource, faults: list[Fault]) -> None:
        self.inner = inner
        self.faults = faults
        self.rate_hz = inner.rate_hz
        self.latency_s = inner.latency_s
        self._history: list[tuple[float, OdometryReading]] = []

    def reset(self, t, T_task_base, rng) -> None:
        self.inner.reset(t, T_task_base, rng)
        self._history.clear()

    def observe(self, t: float, T_task_base: np.ndarray) -> None:
        if any(f.kind == "odometry_dropout" and f.active(t) for f in self.faults):
            return
        self.inner.observe(t, T_task_base)

    def read(self, now: float) -> OdometryReading:
        reading = self.inner.read(now)
        self._history.append((now, reading))
        del self._history[:-400]
        for f in self.faults:
            if not f.active(now):
                continue
            if f.kind == "latency_spike":
                older = [r for t, r in self._history if t <= now - f.magnitude]
                base = older[-1] if older else reading
                reading = replace(base, age=now - base.stamp)
            elif f.kind == "pose_jump_position":
                T = reading.T_task_base @ geo.make_transform(np.eye(3), np.array([f.magnitude, 0.0, 0.0]))
                reading = replace(reading, T_task_base=T)
            elif f.kind == "pose_jump_yaw":
                T = reading.T_task_base @ geo.make_transform(geo.yaw_rotation(f.magnitude))
                reading = replace(reading, T_task_base=T)
        return reading

    def close(self) -> None:
        self.inner.close()


class FaultyPolicy(TrajectoryPolicy):
    """Wraps a policy: ``policy_crash`` (raises), ``policy_stall`` (returns nothing new: the
    last trajectory again, re-stamped in the past), ``nan_action`` (NaN positions)."""

    def __init__(self, inner: TrajectoryPolicy, faults: list[Fault]) -> None:
        self.inner = inner
        self.faults = faults
        self.rate_hz = inner.rate_hz
        self.observation_spec = inner.observation_spec
        self.stalled_calls = 0

    def reset(self, seed: int) -> None:
        self.inner.reset(seed)

    def predict(self, obs: Observation) -> Trajectory:
        for f in self.faults:
            if not f.active(obs.t):
                continue
            if f.kind == "policy_crash":
                raise RuntimeError("injected policy crash")
            if f.kind == "policy_stall":
                self.stalled_calls += 1
                raise TimeoutError("injected policy stall: no trajectory this period")
        traj = self.inner.predict(obs)
        if any(f.kind == "nan_action" and f.active(obs.t) for f in self.faults):
            positions = traj.positions.copy()
            positions[len(positions) // 2] = np.nan
            # what a network emitting NaN does: building the Trajectory refuses it
            return Trajectory(traj.times, positions, traj.quats, traj.gripper, traj.frame)
        return traj


def inject(parts: EpisodeParts, faults: list[Fault]) -> EpisodeParts:
    """Wrap the odometry source and policy of ``parts`` with the given faults."""
    return replace(parts, odometry=FaultyOdometry(parts.odometry, faults), policy=FaultyPolicy(parts.policy, faults))


class BasePush:
    """Step hook: a force of ``magnitude`` N along world +x on a body's centre of mass while
    active (through ``qfrc_applied``, which no actuator writes)."""

    def __init__(self, fault: Fault, body: str) -> None:
        self.fault = fault
        self.body = body
        self._id: int | None = None

    def __call__(self, episode: Episode) -> None:
        m, d = episode.model, episode.data
        if self._id is None:
            self._id = m.body(self.body).id
        d.qfrc_applied[:] = 0.0
        if self.fault.active(d.time):
            force = np.array([self.fault.magnitude, 0.0, 0.0])
            mujoco.mj_applyFT(m, d, force, np.zeros(3), d.xipos[self._id], self._id, d.qfrc_applied)


def scale_motor_delay(episode: Episode, factor: float) -> None:
    """Multiply the embodiment actuator's motor delay (``motor_delay_doubling``: factor 2)."""
    episode.actuator.delay.delay_s *= factor


#: every fault kind the matrix knows
KINDS = (
    "odometry_dropout", "latency_spike", "pose_jump_position", "pose_jump_yaw",
    "policy_crash", "policy_stall", "nan_action", "motor_delay_doubling", "base_push",
)
