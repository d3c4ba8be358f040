"""Contract checks for trajectory policies (see :mod:`core.interfaces.policy`)."""

from __future__ import annotations

import numpy as np

from core import geometry as geo
from core.interfaces.policy import ObservationSpec
from core.testing.checks import check
from core.trajectory import Trajectory
from core.values import CameraFrame, Observation


def _observation(spec: ObservationSpec, t: float) -> Observation:
    images = {
        name: CameraFrame(t, name, np.full((h, w, 3), 127, np.uint8)) for name, (h, w) in spec.cameras.items()
    }
    T = geo.make_transform(np.diag([1.0, -1.0, -1.0]), np.array([0.45, 0.0, 0.35]))
    return Observation(t, T, 0.08, images, {})


@check("policies")
def check_rate_in_range(subject) -> None:
    rate = subject.instance.rate_hz
    assert 0.5 <= rate <= 100.0, f"rate_hz {rate} outside 0.5-100 Hz"


@check("policies")
def check_observation_spec(subject) -> None:
    spec = subject.instance.observation_spec
    assert isinstance(spec, ObservationSpec), "observation_spec must be a core.interfaces.ObservationSpec"
    for name, size in spec.cameras.items():
        assert len(size) == 2 and all(int(s) > 0 for s in size), f"camera {name}: size must be (height, width) px"


@check("policies")
def check_started_at_is_a_time_or_none(subject) -> None:
    """The task's time limit counts from ``started_at``: a time [s] >= 0, or None (not yet)."""
    policy = subject.instance
    policy.reset(0)
    start = policy.started_at
    assert start is None or (isinstance(start, (int, float)) and np.isfinite(start) and start >= 0.0), (
        f"started_at must be None or a time >= 0 s on the run's clock, got {start!r}"
    )


@check("policies")
def check_a_new_episode_is_not_finished(subject) -> None:
    """``finished_at`` says when the policy declared its task done: a new episode is not."""
    policy = subject.instance
    policy.reset(0)
    assert policy.finished_at is None, f"finished_at must be None after reset, got {policy.finished_at!r}"


@check("policies", only_if=lambda s: not s.instance.observation_spec.privileged)
def check_predict_returns_a_future_trajectory(subject) -> None:
    """Policies that need a task's privileged state are checked by their task's episode tests."""
    policy = subject.instance
    policy.reset(0)
    for t in (0.0, 0.5, 1.0):
        traj = policy.predict(_observation(policy.observation_spec, t))
        assert isinstance(traj, Trajectory), f"predict returned {type(traj).__name__}, not a Trajectory"
        assert traj.frame in ("task", "tcp"), f"frame must be 'task' or 'tcp', got {traj.frame!r}"
        assert traj.start >= t - 1e-9, f"trajectory starts at {traj.start} s, before the observation at {t} s"
        assert np.all(traj.gripper >= 0.0), "gripper widths must be non-negative metres"
