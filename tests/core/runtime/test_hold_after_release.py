"""``[run] hold_after_release_m``: once an object is released and left, the TCP holds."""

from __future__ import annotations

import numpy as np
import pytest

from core import geometry as geo
from core.config import parse_config, resolve
from core.errors import ConfigError
from core.interfaces.policy import PolicyWrapper, TrajectoryPolicy, innermost
from core.registry import default_registry
from core.runtime.hold_after_release import HoldAfterRelease
from core.runtime.ready_pose import ReadyPoseFirst
from core.runtime.run import build_parts, run_episodes
from core.trajectory import Trajectory
from core.umi import R_TCP_DOWN
from core.values import Observation

OPEN, CLOSED, CUP = 0.085, 0.0, 0.06
READY = geo.make_transform(R_TCP_DOWN, np.array([0.1, -0.05, 0.08]))


class _Widths(TrajectoryPolicy):
    """Commands the next width of ``widths`` at every prediction, at the observed TCP pose."""

    rate_hz = 2.5

    def __init__(self, widths: list[float]) -> None:
        self.widths = list(widths)
        self.calls: list[str] = []

    def observe(self, obs: Observation) -> None:
        self.calls.append("observe")

    def predict(self, obs: Observation) -> Trajectory:
        self.calls.append("predict")
        w = self.widths.pop(0)
        return Trajectory.from_transforms(np.array([obs.t, obs.t + 0.4]), np.stack([obs.T_task_tcp] * 2), np.full(2, w))


def _obs(t: float, height: float, measured_width: float) -> Observation:
    return Observation(t, geo.make_transform(R_TCP_DOWN, np.array([0.1, -0.05, height])), measured_width)


def _run(policy: HoldAfterRelease, steps: list[tuple[float, float]]) -> list[Trajectory]:
    """Predictions at 0.4 s steps; ``steps``: (TCP height [m], measured width [m]) each."""
    return [policy.predict(_obs(0.4 * k, h, w)) for k, (h, w) in enumerate(steps)]


def test_a_release_then_a_withdrawal_holds_the_pose_of_that_moment_with_the_fingers_open():
    inner = _Widths([OPEN, CLOSED, CLOSED, OPEN, OPEN, OPEN, CLOSED, CLOSED])
    policy = HoldAfterRelease(inner, withdraw_m=0.04)
    trajs = _run(policy, [(0.10, OPEN), (0.02, 0.07), (0.05, CUP), (0.03, CUP), (0.05, OPEN), (0.08, OPEN),
                          (0.02, OPEN), (0.01, OPEN)])  # fmt: skip
    assert policy.phase == "done" and policy.done_at == pytest.approx(0.4 * 5)
    assert policy.finished_at == policy.done_at and ReadyPoseFirst(policy, READY).finished_at == policy.done_at
    assert policy.release_height_m == pytest.approx(0.03)  # where the command opened
    assert inner.calls.count("predict") == 6  # not run once done
    held = trajs[5:]
    for k, traj in enumerate(held):
        assert len(traj) == 1 and traj.times[0] == pytest.approx(0.4 * (5 + k))
        assert traj.positions[0] == pytest.approx([0.1, -0.05, 0.08]) and traj.gripper[0] == OPEN
    policy.observe(_obs(3.3, 0.08, OPEN))
    assert "observe" not in inner.calls


def test_a_withdrawal_holds_even_when_that_prediction_closes_the_fingers_again():
    """The policy let go at 3 cm, rose, and the chunk predicted 5 cm up closes the fingers to
    go back for the cup: the TCP is withdrawn, so it holds there, fingers open as released."""
    inner = _Widths([CLOSED, CLOSED, 0.08, OPEN, CLOSED, CLOSED])
    policy = HoldAfterRelease(inner, withdraw_m=0.04)
    trajs = _run(policy, [(0.02, CUP), (0.05, CUP), (0.03, CUP), (0.05, 0.08), (0.075, OPEN), (0.04, OPEN)])
    assert policy.phase == "done" and policy.done_at == pytest.approx(0.4 * 4)
    assert inner.calls.count("predict") == 5
    for traj in trajs[4:]:
        assert len(traj) == 1 and traj.positions[0] == pytest.approx([0.1, -0.05, 0.075]) and traj.gripper[0] == 0.08


def test_closing_on_nothing_is_not_a_grasp():
    policy = HoldAfterRelease(_Widths([CLOSED, OPEN, OPEN, OPEN]), withdraw_m=0.04)
    _run(policy, [(0.02, 0.001), (0.02, 0.0), (0.06, OPEN), (0.12, OPEN)])
    assert policy.phase == "free" and policy.done_at is None


def test_a_regrasp_before_the_withdrawal_starts_over():
    widths = [CLOSED, OPEN, CLOSED, CLOSED, OPEN, OPEN, OPEN]
    policy = HoldAfterRelease(_Widths(widths), withdraw_m=0.04)
    _run(policy, [(0.02, CUP), (0.03, CUP), (0.02, 0.07), (0.02, CUP), (0.04, CUP), (0.06, OPEN)])
    assert policy.phase == "released" and policy.release_height_m == pytest.approx(0.04)
    assert policy.done_at is None  # 2 cm above the second release: not yet
    _run(policy, [(0.09, OPEN)])
    assert policy.phase == "done"


def test_reset_runs_the_policy_again():
    inner = _Widths([CLOSED, OPEN, OPEN, CLOSED])
    policy = HoldAfterRelease(inner, withdraw_m=0.04)
    _run(policy, [(0.02, CUP), (0.02, CUP), (0.07, OPEN)])
    assert policy.phase == "done"
    policy.reset(1)
    assert policy.phase == "free" and policy.done_at is None and policy.hold is None and policy.finished_at is None
    policy.predict(_obs(0.0, 0.07, OPEN))
    assert inner.calls.count("predict") == 4  # 3 before the hold (the last found it), 1 after the reset


@pytest.mark.parametrize("kwargs", [{"withdraw_m": 0.0}, {"withdraw_m": 0.04, "closed_below_m": 0.08}])
def test_bad_settings_are_refused(kwargs):
    with pytest.raises(ConfigError, match="hold"):
        HoldAfterRelease(_Widths([]), **kwargs)


def _cup_run(**run) -> dict:
    return {"run": {"log_mcap": False, **run}, "embodiment": {"name": "umi_gripper"}, "policy": {"name": "scripted"},
            "task": {"name": "cup_rearrangement"}}  # fmt: skip


def test_the_option_wraps_the_policy_inside_the_ready_pose_move():
    resolved = resolve(parse_config(_cup_run(hold_after_release_m=0.05, start_at_ready_pose=True)), default_registry())
    policy = build_parts(resolved, 0).policy
    assert isinstance(policy, ReadyPoseFirst) and isinstance(policy.inner, HoldAfterRelease)
    assert policy.inner.withdraw_m == 0.05
    assert innermost(policy) is policy.inner.inner and not isinstance(innermost(policy), PolicyWrapper)
    with pytest.raises(ConfigError, match="hold_after_release_m"):
        parse_config(_cup_run(hold_after_release_m=-0.01))


def test_the_scripted_expert_placing_a_cup_is_held_after_its_retreat_and_still_succeeds():
    resolved = resolve(parse_config(_cup_run(hold_after_release_m=0.04, end_on_success=False)), default_registry())
    holds: list[float | None] = []
    summary = run_episodes(resolved, 1, on_start=lambda k, episode: holds.append(episode.parts.policy))
    (policy,) = holds
    (result,) = summary.results
    assert result.success
    assert policy.done_at is not None and policy.release_height_m is not None
    assert [(t, kind) for t, kind, _ in result.events if kind == "policy_finished"] == [(policy.done_at, "policy_finished")]
    assert policy.hold[0][2, 3] >= policy.release_height_m + 0.04
