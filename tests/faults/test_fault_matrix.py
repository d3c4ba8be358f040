"""The fault-injection matrix: each fault on a simulated run, with its expected outcome asserted.

Outcomes:

* ``recovers``: the safety layer intervenes (logged with its reason), then tracking resumes and
  the episode still succeeds;
* ``holds``: the robot holds a safe pose while the fault lasts (no NaN, the TCP stays within
  2 cm of where the hold began) and the episode reports why instead of crashing; a persistent
  fault holds to the end (no success), a finite one resumes afterwards.

The scenario is the reach skeleton on the hand-held gripper (the square trajectory, 11 s):
every fault is injected at t = 4 s, mid-motion.
"""

from __future__ import annotations

import numpy as np
import pytest

from core.config import parse_config, resolve
from core.registry import default_registry
from core.runtime.episode import Episode, EpisodeSettings
from core.runtime.run import build_parts
from core.testing.faults import BasePush, Fault, inject, scale_motor_delay

TARGETS = "tasks/reach/assets/reach_square.npz"
T_FAULT = 4.0


@pytest.fixture(scope="module")
def resolved():
    cfg = parse_config({
        "embodiment": {"name": "umi_gripper"},
        "policy": {"name": "replay", "options": {"path": TARGETS}},
        "task": {"name": "reach", "options": {"targets": TARGETS}},
    })
    return resolve(cfg, default_registry())


def run_with(resolved, faults, hooks=(), setup=None):
    parts = inject(build_parts(resolved, 0), faults)
    episode = Episode(parts, EpisodeSettings(seed=0))
    trace = []
    episode.step_hooks.extend(hooks)
    episode.step_hooks.append(lambda ep: trace.append((ep.data.time, ep.true_T_task_tcp()[:3, 3].copy())))
    if setup is not None:
        setup(episode)
    result = episode.run()
    return result, np.array([t for t, _ in trace]), np.array([p for _, p in trace])


def reasons(result, kind):
    return [r for _, k, r in result.events if k == kind]


def assert_held_still(times, positions, start, end, tol=0.02):
    window = positions[(times >= start) & (times <= end)]
    assert np.all(np.isfinite(window))
    drift = np.linalg.norm(window - window[0], axis=1).max()
    assert drift < tol, f"TCP moved {drift * 100:.1f} cm during the hold"


MATRIX = [
    # (id, faults, expected outcome, reason prefix)
    ("odometry_dropout_0.5s", [Fault("odometry_dropout", T_FAULT, 0.5)], "recovers", "stale odometry"),
    ("odometry_dropout_5s", [Fault("odometry_dropout", T_FAULT, 5.0)], "holds", "stale odometry"),
    ("latency_spike_300ms", [Fault("latency_spike", T_FAULT, 0.5, 0.3)], "recovers", "stale odometry"),
    ("pose_jump_0.1m", [Fault("pose_jump_position", T_FAULT, 0.3, 0.1)], "recovers", "odometry jumped"),
    ("pose_jump_0.5rad", [Fault("pose_jump_yaw", T_FAULT, 0.3, 0.5)], "recovers", "odometry jumped"),
    ("policy_crash", [Fault("policy_crash", T_FAULT)], "holds", "policy watchdog"),
    ("policy_stall", [Fault("policy_stall", T_FAULT)], "holds", "policy watchdog"),
    ("nan_action_once", [Fault("nan_action", T_FAULT, 0.05)], "recovers", None),
]


@pytest.mark.parametrize(("faults", "outcome", "reason"), [pytest.param(*m[1:], id=m[0]) for m in MATRIX])
def test_fault(resolved, faults, outcome, reason):
    result, times, positions = run_with(resolved, faults)
    assert np.all(np.isfinite(positions)), "the simulation must never see NaN"
    safety = reasons(result, "safety")
    if reason is not None:
        assert any(r.startswith(reason) for r in safety), f"expected a '{reason}' intervention, got {safety}"
    if outcome == "recovers":
        assert result.success, f"expected recovery and success, got {result.termination}: {result.events}"
        if reason is not None:
            assert any(r.startswith("resumed after") for r in safety), safety
    else:
        fault = faults[0]
        hold_start = T_FAULT + 1.1 if fault.kind.startswith("policy") else T_FAULT + 0.35
        hold_end = min(fault.start_s + fault.duration_s, times[-1])
        assert_held_still(times, positions, hold_start, hold_end)
        if hold_end >= times[-1]:
            assert not result.success
        else:
            assert any(r.startswith("resumed after") for r in safety), safety


def test_nan_action_is_rejected_and_logged(resolved):
    result, _, _ = run_with(resolved, [Fault("nan_action", T_FAULT, 0.05)])
    faults = reasons(result, "policy_fault")
    assert faults and "NaN" in faults[0]


def test_persistent_nan_actions_end_in_a_watchdog_hold(resolved):
    result, times, positions = run_with(resolved, [Fault("nan_action", T_FAULT)])
    assert any(r.startswith("policy watchdog") for r in reasons(result, "safety"))
    assert_held_still(times, positions, T_FAULT + 1.1, times[-1])


def test_push_on_the_hand_recovers(resolved):
    """A 0.2 s, 60 N shove on the hand: the impedance brings the TCP back; the task succeeds."""
    push = BasePush(Fault("base_push", T_FAULT, 0.2, 60.0), "umi_hand")
    result, times, positions = run_with(resolved, [], hooks=[push])
    assert result.success
    during = positions[(times > T_FAULT) & (times < T_FAULT + 0.3)]
    assert np.ptp(during[:, 0]) > 0.005  # the push did move the hand


def test_motor_delay_doubling_is_applied():
    """Doubling the delay of an actuator doubles its CommandDelay (the Go2 runs use 20 -> 40 ms)."""
    from core.sim.actuator import CommandDelay

    class Holder:
        class actuator:  # noqa: N801  (mimics Episode.actuator)
            delay = CommandDelay(0.02)

    scale_motor_delay(Holder, 2.0)
    assert Holder.actuator.delay.delay_s == pytest.approx(0.04)


# --- the legged embodiment: faults that only a floating, delayed, torque-controlled base has ---


@pytest.fixture(scope="module")
def legged():
    cfg = parse_config({
        "embodiment": {"name": "go2_arx5"},
        "policy": {"name": "replay", "options": {"path": TARGETS}},
        "task": {"name": "reach", "options": {"targets": TARGETS}},
    })
    return resolve(cfg, default_registry())


def test_go2_motor_delay_doubling_still_tracks(legged):
    """20 ms -> 40 ms motor delay from the start: the Go2 keeps standing and still reaches the goal."""
    result, _, positions = run_with(legged, [], setup=lambda ep: scale_motor_delay(ep, 2.0))
    assert result.survived and np.all(np.isfinite(positions))
    assert result.success, result.events
    assert result.position_error < 0.03


def test_go2_push_on_the_base_recovers(legged):
    """A 0.2 s, 40 N shove on the base mid-square: the robot stays up and the task succeeds.
    (At 80 N the model-based WBC stays up but loses the target by ~30 cm: a known gap.)"""
    push = BasePush(Fault("base_push", T_FAULT, 0.2, 40.0), "base")
    result, times, positions = run_with(legged, [], hooks=[push])
    assert result.survived, result.termination
    assert result.success, result.events
