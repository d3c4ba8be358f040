"""core.runtime.metrics: the paper's tracking error definitions (facts §5) on hand-computed cases."""

from __future__ import annotations

import math
import warnings
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from core import geometry as geo
from core.runtime.metrics import EpisodeResult, RunSummary, TrackingMetrics, wilson_interval


def pose(rotvec=(0.0, 0.0, 0.0), p=(0.0, 0.0, 0.0)) -> np.ndarray:
    return geo.make_transform(geo.rotvec_to_matrix(np.asarray(rotvec, float)), np.asarray(p, float))


def result(seed: int, pos: float, orn: float, success: bool = True, survived: bool = True) -> EpisodeResult:
    return EpisodeResult(
        seed=seed,
        success=success,
        survived=survived,
        duration_s=17.0,
        position_error=pos,
        orientation_error=orn,
        wall_time_s=1.0,
    )


def test_position_error_is_the_euclidean_distance():
    m = TrackingMetrics()
    dp, da = m.add(pose(p=(1.0, 2.0, 3.0)), pose(p=(4.0, 6.0, 3.0)))  # 3-4-5 triangle
    assert dp == 5.0 and da == 0.0


def test_orientation_error_is_the_geodesic_angle_of_R_tcp_R_target_T():
    m = TrackingMetrics()
    Rx = geo.rotvec_to_matrix([0.4, 0.0, 0.0])
    # R_tcp = Rz(0.3) Rx(0.4), R_target = Rx(0.4): R_tcp R_target^T = Rz(0.3), so 0.3 rad
    T_tcp = geo.make_transform(geo.yaw_rotation(0.3) @ Rx)
    T_target = geo.make_transform(Rx)
    dp, da = m.add(T_tcp, T_target)
    assert dp == 0.0
    assert abs(da - 0.3) < 1e-12
    # arccos((tr - 1) / 2) by hand: tr(Rz(0.3)) = 1 + 2 cos 0.3
    M = T_tcp[:3, :3] @ T_target[:3, :3].T
    assert abs(da - math.acos((np.trace(M) - 1.0) / 2.0)) < 1e-7
    # position error does not mix in rotation; a translation offset in the rotated frame still counts fully
    dp, da = m.add(pose((0.0, 0.0, math.pi / 2), (0.1, 0.0, 0.0)), pose((0.0, 0.0, 0.0), (0.0, 0.0, 0.0)))
    assert abs(dp - 0.1) < 1e-15 and abs(da - math.pi / 2) < 1e-12


def test_half_turn_and_symmetry():
    m = TrackingMetrics()
    _, da = m.add(pose((0.0, math.pi, 0.0)), pose())
    assert abs(da - math.pi) < 1e-12
    a = pose((0.1, -0.2, 0.3), (0.1, 0.2, 0.3))
    b = pose((-0.4, 0.5, 0.1), (-0.1, 0.0, 0.2))
    assert m.add(a, b) == pytest.approx(m.add(b, a), abs=1e-12)


def test_means_over_the_episode():
    m = TrackingMetrics()
    assert math.isnan(m.mean_position_error) and math.isnan(m.mean_orientation_error)
    steps = [
        m.add(pose(p=(0.03, 0.0, 0.0)), pose()),  # 3 cm, 0 rad
        m.add(pose((0.0, 0.0, 0.2), (0.0, 0.01, 0.0)), pose()),  # 1 cm, 0.2 rad
        m.add(pose((0.1, 0.0, 0.0), (0.0, 0.0, 0.02)), pose()),  # 2 cm, 0.1 rad
    ]
    assert [dp for dp, _ in steps] == pytest.approx([0.03, 0.01, 0.02], abs=1e-15)
    assert [da for _, da in steps] == pytest.approx([0.0, 0.2, 0.1], abs=1e-12)
    assert m.count == 3 and m.max_position_error == pytest.approx(0.03, abs=1e-15)
    assert m.mean_position_error == pytest.approx(0.02, abs=1e-15)
    assert m.mean_orientation_error == pytest.approx(0.1, abs=1e-12)


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_orientation_error_agrees_with_scipy(seed):
    rng = np.random.default_rng(seed)
    ra, rb = Rotation.random(random_state=rng), Rotation.random(random_state=rng)
    pa, pb = rng.normal(size=3), rng.normal(size=3)
    m = TrackingMetrics()
    dp, da = m.add(geo.make_transform(ra.as_matrix(), pa), geo.make_transform(rb.as_matrix(), pb))
    assert abs(da - (ra * rb.inv()).magnitude()) < 1e-9
    assert abs(dp - float(np.sqrt(np.sum((pa - pb) ** 2)))) < 1e-12


def test_run_summary_aggregates():
    summary = RunSummary(
        [
            result(0, 0.02, 0.05),
            result(1, 0.04, 0.07, success=False),
            result(2, float("nan"), float("nan"), success=False, survived=False),  # died before a target
            result(3, 0.03, 0.06, survived=True),
        ]
    )
    assert summary.success_rate == 0.5
    assert summary.survival_rate == 0.75
    assert summary.position_error == pytest.approx(0.03, abs=1e-15)
    assert summary.orientation_error == pytest.approx(0.06, abs=1e-15)


def test_reached_rate_counts_successes_reached_at_any_time():
    """A success reached and then undone (the cup picked up again) counts as reached, not as a
    success; one reached and kept counts as both."""
    reached_and_kept = replace(result(0, 0.02, 0.05), success_reached_s=8.5)
    reached_then_undone = replace(result(1, 0.02, 0.05, success=False), success_reached_s=9.0)
    never = result(2, 0.02, 0.05, success=False)
    summary = RunSummary([reached_and_kept, reached_then_undone, never, never])
    assert summary.success_rate == 0.25 and summary.reached_rate == 0.5
    assert math.isnan(RunSummary([]).reached_rate)


def test_empty_summary_is_nan_without_warnings():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        empty = RunSummary([])
        assert math.isnan(empty.success_rate) and math.isnan(empty.survival_rate)
        assert math.isnan(empty.position_error) and math.isnan(empty.orientation_error)
        all_nan = RunSummary([result(0, float("nan"), float("nan"))])
        assert math.isnan(all_nan.position_error) and math.isnan(all_nan.orientation_error)
        assert all_nan.success_rate == 1.0


def test_failure_reasons_count_unmet_conditions_and_early_terminations():
    def failed(unmet=(), termination="time_limit"):
        r = result(0, 0.01, 0.01, success=False, survived=termination == "time_limit")
        r.unmet, r.termination = list(unmet), termination
        return r

    summary = RunSummary([
        result(1, 0.01, 0.01),
        failed(["handle not to the left"]),
        failed(["cup not centred on the saucer", "handle not to the left"]),
        failed(termination="cup fell off the table"),
        failed(),  # a task without a breakdown reports none here: nothing is made up
    ])  # fmt: skip
    assert summary.failure_reasons() == {"handle not to the left": 2, "cup fell off the table": 1,
                                         "cup not centred on the saucer": 1}  # fmt: skip
    assert list(summary.failure_reasons())[0] == "handle not to the left"
    assert RunSummary([result(0, 0.0, 0.0)]).failure_reasons() == {}


def test_outcome_names_the_first_unmet_condition_and_counts_the_rest():
    from core.runtime.run import outcome

    r = result(0, 0.01, 0.01, success=False)
    assert outcome(r) == "failure (time_limit)"
    r.unmet = ["handle not to the left"]
    assert outcome(r) == "failure (time_limit: handle not to the left)"
    r.unmet = ["cup not centred on the saucer", "cup moving", "handle not to the left"]
    assert outcome(r) == "failure (time_limit: cup not centred on the saucer, +2 more)"
    assert outcome(result(0, 0.01, 0.01)) == "success"


def test_policy_faults_count_episodes_per_reason_once_each():
    def faulted(*reasons):
        r = result(0, 0.01, 0.01, success=False)
        r.events = [(0.1 * k, "policy_fault", reason) for k, reason in enumerate(reasons)] + [(2.0, "hold", "watchdog")]
        return r

    summary = RunSummary([
        result(1, 0.01, 0.01),
        faulted("policy raised ValueError: bad", "policy raised ValueError: bad"),  # twice in one episode: counted once
        faulted("policy raised ValueError: bad", "policy output rejected: NaN"),
        faulted(),
    ])  # fmt: skip
    assert summary.policy_faults() == {"policy raised ValueError: bad": 2, "policy output rejected: NaN": 1}
    assert summary.policy_fault_episodes == 2
    assert RunSummary([result(0, 0.0, 0.0)]).policy_faults() == {}


@settings(max_examples=60, deadline=None)
@given(st.integers(1, 400).flatmap(lambda n: st.tuples(st.integers(0, n), st.just(n))))
def test_the_success_interval_is_scipys_wilson_interval(kn):
    """Cross-check against scipy's binomial test (an independent implementation)."""
    from scipy.stats import binomtest

    k, n = kn
    low, high = wilson_interval(k, n)
    ref = binomtest(k, n).proportion_ci(confidence_level=0.95, method="wilson")
    assert low == pytest.approx(ref.low, abs=2e-4) and high == pytest.approx(ref.high, abs=2e-4)
    assert 0.0 <= low <= k / n <= high <= 1.0


def test_the_success_interval_by_hand_and_of_a_summary():
    # 21 of 50: p = 0.42, centre (p + z²/2n) / (1 + z²/n) = 0.4257, half width 0.1320
    low, high = wilson_interval(21, 50)
    assert (round(low, 3), round(high, 3)) == (0.294, 0.558)
    assert wilson_interval(0, 10)[0] == 0.0 and wilson_interval(0, 10)[1] > 0.25  # not empty at 0 of 10
    summary = RunSummary([result(k, 0.01, 0.01, success=k < 21) for k in range(50)])
    assert summary.success_interval == pytest.approx((low, high))
    assert all(math.isnan(x) for x in wilson_interval(0, 0))
    with pytest.raises(ValueError, match="successes <= n"):
        wilson_interval(5, 4)
