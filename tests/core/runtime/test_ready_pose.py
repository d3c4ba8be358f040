"""``[run] start_at_ready_pose``: the TCP goes to the task's ready pose, then the policy starts."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from core import geometry as geo
from core.config import parse_config, resolve
from core.errors import ConfigError
from core.interfaces.policy import ObservationSpec, PolicyWrapper, TrajectoryPolicy
from core.registry import default_registry
from core.runtime.episode import Episode, EpisodeSettings
from core.runtime.ready_pose import MIN_MOVE_S, ReadyPoseFirst
from core.runtime.run import build_parts
from core.trajectory import Trajectory
from core.umi import R_TCP_DOWN
from core.values import Observation

READY = geo.make_transform(R_TCP_DOWN, np.array([-0.2, 0.0, 0.22]))


class _Recorder(TrajectoryPolicy):
    """Holds still; records what it is shown."""

    rate_hz = 5.0
    observation_spec = ObservationSpec()
    observation_period_s = None

    def __init__(self) -> None:
        self.seen: list[tuple[str, float]] = []

    def reset(self, seed: int) -> None:
        self.seen.append(("reset", float(seed)))

    def observe(self, obs: Observation) -> None:
        self.seen.append(("observe", obs.t))

    def predict(self, obs: Observation) -> Trajectory:
        self.seen.append(("predict", obs.t))
        return Trajectory.from_transforms(np.array([obs.t, obs.t + 1.0]), np.stack([obs.T_task_tcp] * 2), np.zeros(2))


def _pose(p, rotvec) -> np.ndarray:
    return geo.make_transform(geo.rotvec_to_matrix(np.asarray(rotvec, float)) @ READY[:3, :3], np.asarray(p, float))


@settings(max_examples=40, deadline=None)
@given(p=st.lists(st.floats(-0.5, 0.5), min_size=3, max_size=3), r=st.lists(st.floats(-1.0, 1.0), min_size=3, max_size=3),
       t=st.floats(0.0, 10.0))  # fmt: skip
def test_the_move_runs_from_the_observed_tcp_to_the_ready_pose_at_the_set_speeds(p, r, t):
    inner = _Recorder()
    policy = ReadyPoseFirst(inner, READY, speed_m_s=0.15, turn_rad_s=0.6)
    start = _pose(np.array(p) + READY[:3, 3] + [0.0, 0.0, 0.05], r)
    traj = policy.predict(Observation(t, start, 0.07))
    assert traj.frame == "task" and traj.times[0] == pytest.approx(t)
    T = traj.transforms()
    np.testing.assert_allclose(T[0], start, atol=1e-9)
    np.testing.assert_allclose(T[-1], READY, atol=1e-9)
    d = np.linalg.norm(READY[:3, 3] - start[:3, 3])
    a = np.linalg.norm(geo.matrix_to_rotvec(start[:3, :3].T @ READY[:3, :3]))
    assert traj.times[-1] - t == pytest.approx(max(MIN_MOVE_S, d / 0.15, a / 0.6))
    np.testing.assert_allclose(traj.gripper, 0.07)
    steps = np.linalg.norm(np.diff(T[:, :3, 3], axis=0), axis=-1) / np.diff(traj.times)
    assert steps.max() <= 1.5 * 0.15 + 1e-9, "smoothstep peaks at 1.5x the mean speed"
    assert policy.handed_over_at is None and inner.seen == []


def test_the_policy_takes_over_within_the_tolerance_and_keeps_going():
    inner = _Recorder()
    policy = ReadyPoseFirst(inner, READY, tolerance_m=0.01, tolerance_rad=0.05)
    far = _pose(READY[:3, 3] + [0.1, 0.0, 0.0], [0.0, 0.0, 0.0])
    policy.observe(Observation(0.1, far, 0.08))
    move = policy.predict(Observation(0.2, far, 0.08))
    later = policy.predict(Observation(0.5, far, 0.08))  # the robot lags: the rest of the same move
    np.testing.assert_allclose(later.transforms()[0], move.sample_transforms(0.5)[0], atol=1e-9)
    assert later.end == move.end
    held = policy.predict(Observation(move.end + 0.1, far, 0.08))  # past its end: hold the ready pose
    np.testing.assert_allclose(held.transforms()[-1], READY, atol=1e-9)
    assert inner.seen == []
    near = _pose(READY[:3, 3] + [0.006, 0.0, 0.0], [0.0, 0.03, 0.0])
    policy.predict(Observation(1.5, near, 0.08))
    assert policy.handed_over_at == 1.5 and inner.seen == [("predict", 1.5)]
    policy.observe(Observation(1.6, far, 0.08))  # the inner policy drives now, wherever it goes
    policy.predict(Observation(1.7, far, 0.08))
    assert inner.seen[1:] == [("observe", 1.6), ("predict", 1.7)]
    policy.reset(4)
    assert policy.handed_over_at is None and inner.seen[-1] == ("reset", 4.0)
    with pytest.raises(ConfigError, match="positive"):
        ReadyPoseFirst(inner, READY, speed_m_s=0.0)


def _cup_config(embodiment: str, **run) -> dict:
    return {"run": run, "embodiment": {"name": embodiment}, "policy": {"name": "scripted"},
            "task": {"name": "cup_rearrangement"}}  # fmt: skip


def test_a_fixed_arm_reaches_the_ready_pose_before_the_policy_starts():
    """The UR5e starts 0.2 m from where the hand-held gripper does; with the option its TCP is
    at the cup task's ready pose when the policy first sees an observation."""
    resolved = resolve(parse_config(_cup_config("ur5e", start_at_ready_pose=True)), default_registry())
    parts = build_parts(resolved, 0)
    assert isinstance(parts.policy, ReadyPoseFirst)
    episode = Episode(parts, EpisodeSettings(seed=0, episode_length_s=4.0))
    first: dict[str, np.ndarray] = {}
    predict = parts.policy.inner.predict

    def spy(obs: Observation) -> Trajectory:
        first.setdefault("T", episode.true_T_task_tcp())
        return predict(obs)

    parts.policy.inner.predict = spy
    episode.reset()
    start = episode.true_T_task_tcp()
    assert np.linalg.norm(start[:3, 3] - READY[:3, 3]) > 0.1
    result = episode.run()
    assert parts.policy.handed_over_at is not None and 0.5 < parts.policy.handed_over_at < 3.0
    assert np.linalg.norm(first["T"][:3, 3] - parts.task.ready_tcp_pose()[:3, 3]) < 0.015
    # the policy gets the whole episode length: the time limit counts from the hand-over
    assert parts.policy.started_at == parts.policy.handed_over_at
    assert result.termination == "time_limit"
    assert result.duration_s == pytest.approx(parts.policy.handed_over_at + 4.0, abs=1e-9)


class _NeverStarts(_Recorder):
    @property
    def started_at(self) -> float | None:
        return None


def test_the_time_limit_counts_from_the_policys_start_and_is_capped_at_twice_the_length():
    """A policy that starts at once gets the episode length; wrappers forward the inner
    policy's start; one that never starts ends the episode at twice the length."""
    assert _Recorder().started_at == 0.0
    resolved = resolve(parse_config(_cup_config("umi_gripper")), default_registry())
    for policy, length in ((_Recorder(), 1.0), (_NeverStarts(), 2.0)):
        parts = replace(build_parts(resolved, 0), policy=policy)
        assert PolicyWrapper(policy).started_at == policy.started_at
        result = Episode(parts, EpisodeSettings(seed=0, episode_length_s=1.0)).run()
        assert result.termination == "time_limit" and result.duration_s == pytest.approx(length, abs=1e-9)


def test_a_task_without_a_ready_pose_refuses_the_option():
    targets = "tasks/reach/assets/reach_square.npz"
    cfg = parse_config({"run": {"start_at_ready_pose": True}, "embodiment": {"name": "ur5e"},
                        "policy": {"name": "replay", "options": {"path": targets}},
                        "task": {"name": "reach", "options": {"targets": targets}}})  # fmt: skip
    with pytest.raises(ConfigError, match="has no ready pose"):
        build_parts(resolve(cfg, default_registry()), 0)
    plain = build_parts(resolve(parse_config(_cup_config("umi_gripper")), default_registry()), 0)
    assert not isinstance(plain.policy, ReadyPoseFirst)
