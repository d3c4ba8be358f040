"""The simulated odometry sources: ground truth, latency, rate, noise, drift, dropouts, jumps."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import odometry.sim as sim_plugin
from core.errors import MobilizeError
from core.geometry import invert_transform, is_rigid, make_transform, matrix_to_rotvec, rotvec_to_matrix, yaw_rotation
from odometry.sim.config import SimArkitOptions, SimMocapOptions, SimOdometryOptions
from odometry.sim.source import SimOdometry, build

DT = 0.005  # physics step [s] (facts: 200 Hz)


def moving_pose(t: float) -> np.ndarray:
    """A base that walks along x at 1 m/s and turns at 0.5 rad/s: x [m] equals t [s]."""
    return make_transform(yaw_rotation(0.5 * t), np.array([t, 0.2 * t, 0.3]))


def run(source: SimOdometry, seconds: float, t0: float = 0.0, read_every: int = 1):
    """Feed ground truth at the physics rate and read after each step; returns the readings."""
    readings = []
    for k in range(int(round(seconds / DT))):
        t = t0 + k * DT
        source.observe(t, moving_pose(t))
        if k % read_every == 0:
            readings.append((t, source.read(t)))
    return readings


def fresh(options, seed: int = 0, t0: float = 0.0) -> SimOdometry:
    s = SimOdometry(options)
    s.reset(t0, moving_pose(t0), np.random.default_rng(seed))
    return s


def test_ground_truth_is_exact_and_current():
    s = fresh(SimOdometryOptions())
    for t, r in run(s, 1.0):
        assert r.valid and r.reason == ""
        assert r.stamp == t and r.age == 0.0
        np.testing.assert_array_equal(r.T_task_base, moving_pose(t))


def test_read_before_reset_is_invalid_identity_and_observe_refuses():
    s = SimOdometry(SimOdometryOptions())
    r = s.read(3.0)
    assert not r.valid and r.reason == "no pose yet" and r.stamp == 3.0 and r.age == 0.0
    np.testing.assert_array_equal(r.T_task_base, np.eye(4))
    with pytest.raises(MobilizeError, match="reset"):
        s.observe(0.0, np.eye(4))


@pytest.mark.parametrize("latency", [0.008, 0.05, 0.14])
def test_latency_returns_newest_sample_at_or_before_now_minus_latency(latency):
    s = fresh(SimOdometryOptions(latency_s=latency, warm_start=False))
    for t, r in run(s, 1.0):
        target = t - latency
        if target < -1e-12:
            assert not r.valid and r.reason == "no pose yet"
            continue
        expected_stamp = math.floor(target / DT + 1e-9) * DT
        assert r.stamp == pytest.approx(expected_stamp, abs=1e-12)
        assert r.age == pytest.approx(t - r.stamp, abs=1e-12)
        assert r.age >= latency - 1e-12
        assert r.T_task_base[0, 3] == pytest.approx(r.stamp, abs=1e-12)  # x equals the measurement time


def test_warm_start_gives_the_initial_pose_at_once():
    s = SimOdometry(SimOdometryOptions(latency_s=0.14))
    T0 = moving_pose(2.0)
    s.reset(2.0, T0, np.random.default_rng(0))
    r = s.read(2.0)
    assert r.valid and r.stamp == pytest.approx(1.86) and r.age == pytest.approx(0.14)
    np.testing.assert_array_equal(r.T_task_base, T0)


def test_rate_60hz_over_200hz_physics_keeps_phase():
    s = fresh(SimOdometryOptions(rate_hz=60.0, warm_start=False))
    stamps = sorted({r.stamp for _, r in run(s, 10.0) if r.valid})
    assert len(stamps) == pytest.approx(600, abs=1)
    gaps = np.round(np.diff(stamps) / DT).astype(int)
    assert set(gaps.tolist()) <= {3, 4}  # 15 or 20 ms between samples
    assert np.mean(np.diff(stamps)) == pytest.approx(1.0 / 60.0, rel=2e-3)
    assert s.stats["samples"] == len(stamps)


def test_presets_carry_the_published_numbers():
    arkit, mocap = SimArkitOptions(), SimMocapOptions()
    assert (arkit.rate_hz, arkit.latency_s) == (60.0, 0.140)
    assert mocap.latency_s == 0.008 and 120.0 <= mocap.rate_hz <= 240.0
    gt = SimOdometryOptions()
    assert gt.latency_s == 0.0 and gt.rate_hz is None and gt.position_noise_m == 0.0
    assert build(arkit, None).latency_s == 0.140 and build(mocap, None).rate_hz == mocap.rate_hz


def test_plugin_registers_three_sources():
    calls = []
    sim_plugin.register_odometry(register=lambda **kw: calls.append(kw))
    by_name = {c["name"]: c for c in calls}
    assert set(by_name) == {"sim", "sim_arkit", "sim_mocap"}
    assert by_name["sim_arkit"]["options"] is SimArkitOptions
    assert all(c["factory"] == "odometry.sim.source:build" for c in calls)
    with pytest.raises(ValueError):
        SimOdometryOptions(unknown=1)  # extra="forbid"
    with pytest.raises(ValueError):
        SimOdometryOptions(dropout_duration_s=(0.5, 0.1))


def test_white_noise_has_the_configured_std():
    sp, sr = 0.002, 0.004
    s = fresh(SimOdometryOptions(position_noise_m=sp, rotation_noise_rad=sr, warm_start=False))
    dp, dr = [], []
    for _t, r in run(s, 12.0):
        E = invert_transform(moving_pose(r.stamp)) @ r.T_task_base  # noise seen in the base frame
        dp.append(r.T_task_base[:3, 3] - moving_pose(r.stamp)[:3, 3])
        dr.append(matrix_to_rotvec(r.T_task_base[:3, :3] @ moving_pose(r.stamp)[:3, :3].T))
        assert is_rigid(r.T_task_base) and is_rigid(E)
    dp, dr = np.array(dp), np.array(dr)  # 2400 samples x 3 axes
    np.testing.assert_allclose(dp.std(axis=0), sp, rtol=0.08)
    np.testing.assert_allclose(dr.std(axis=0), sr, rtol=0.08)
    np.testing.assert_allclose(dp.mean(axis=0), 0.0, atol=4 * sp / math.sqrt(len(dp)))


def test_drift_is_a_random_walk_with_the_configured_intensity():
    sig_p, sig_y, rate = 0.003, 0.002, 60.0
    s = SimOdometry(SimOdometryOptions(rate_hz=rate, drift_position_m_per_sqrt_s=sig_p, drift_yaw_rad_per_sqrt_s=sig_y))
    s.reset(0.0, np.eye(4), np.random.default_rng(1))
    snapshots = []
    for k in range(int(600 * rate)):  # 600 s, observed exactly at the ticks
        s.observe(k / rate, np.eye(4))
        if k % int(rate) == 0:
            D = s.drift
            snapshots.append((D[:3, 3].copy(), math.atan2(D[1, 0], D[0, 0])))
    p = np.array([x[0] for x in snapshots])
    yaw = np.unwrap(np.array([x[1] for x in snapshots]))
    # increments over 1 s are independent with variance sigma^2 * 1 s (600 x 3 samples)
    np.testing.assert_allclose(np.diff(p, axis=0).std(), sig_p, rtol=0.1)
    assert np.diff(yaw).std() == pytest.approx(sig_y, rel=0.15)
    # the reading is the drifted pose: T_meas = D @ T_true
    r = s.read(1e6)
    np.testing.assert_allclose(r.T_task_base, s.drift, atol=1e-12)


def test_jumps_follow_their_rate_and_step_size():
    s = SimOdometry(SimOdometryOptions(rate_hz=60.0, jump_rate_hz=0.5, jump_position_m=0.05, jump_yaw_rad=0.02))
    s.reset(0.0, np.eye(4), np.random.default_rng(2))
    steps = []
    for k in range(60 * 400):  # 400 s -> about 200 jumps
        before = s.drift
        s.observe(k / 60.0, np.eye(4))
        after = s.drift
        if not np.array_equal(before, after):
            steps.append(after[:3, 3] - before[:3, 3])
    assert s.stats["jumps"] == len(steps)
    assert abs(len(steps) - 200) < 4 * math.sqrt(200)
    assert np.array(steps).std() == pytest.approx(0.05, rel=0.15)


def test_stale_dropouts_stop_samples_and_age_grows_then_time_out():
    opt = SimOdometryOptions(
        rate_hz=60.0, dropout_probability=0.02, dropout_duration_s=(0.3, 0.3), dropout_mode="stale", timeout_s=0.1
    )
    s = fresh(opt, seed=3)
    readings = run(s, 60.0)
    ages = np.array([r.age for _, r in readings])
    timed_out = np.array([r.reason == "timeout" for _, r in readings])
    assert s.stats["dropouts"] > 20
    assert ages.max() >= 0.3  # a whole dropout without samples
    assert np.all(timed_out == (ages > 0.1))
    assert all(not r.valid for _, r in readings if r.reason == "timeout")
    # time fraction in dropout: each sample starts one with p, lasting 0.3 s (then the sampling resumes)
    frac = s.stats["dropouts"] * 0.3 / 60.0
    expected = 0.02 * 60.0 * 0.3 / (1.0 + 0.02 * 60.0 * 0.3)
    assert frac == pytest.approx(expected, rel=0.3)


def test_invalid_dropouts_keep_sending_the_last_valid_pose():
    opt = SimOdometryOptions(rate_hz=120.0, dropout_probability=0.01, dropout_duration_s=(0.05, 0.2), dropout_mode="invalid")
    s = fresh(opt, seed=4, t0=0.0)
    last_valid = None
    n_invalid = 0
    for _, r in run(s, 30.0):
        if r.valid:
            last_valid = r.T_task_base
        else:
            assert r.reason == "dropout"
            np.testing.assert_array_equal(r.T_task_base, last_valid)
            assert r.age < 2 * DT  # samples keep arriving
            n_invalid += 1
    assert s.stats["dropouts"] > 5 and n_invalid > 50


def test_same_seed_same_stream_other_seed_other_stream():
    def stream(seed):
        return np.array([r.T_task_base for _, r in run(fresh(SimArkitOptions(), seed=seed), 5.0)])

    a, b, c = stream(7), stream(7), stream(8)
    np.testing.assert_array_equal(a, b)
    assert np.abs(a - c).max() > 1e-4


def test_the_model_does_not_shift_the_parent_random_stream():
    """The runtime shares one generator between task, policy and odometry: noise must not steal draws."""
    parent_a, parent_b = np.random.default_rng(3), np.random.default_rng(3)
    s = SimOdometry(SimArkitOptions())
    s.reset(0.0, np.eye(4), parent_a)
    for k in range(100):
        s.observe(k * DT, np.eye(4))
    assert parent_a.random() == parent_b.random()


@settings(max_examples=30, deadline=None)
@given(
    steps=st.lists(st.floats(min_value=1e-4, max_value=0.05), min_size=1, max_size=80),
    preset=st.sampled_from([SimArkitOptions, SimMocapOptions]),
    seed=st.integers(0, 2**31),
)
def test_invariants_under_irregular_physics_steps(steps, preset, seed):
    """stamp <= now, age = now - stamp, rigid poses, stamps never go backwards."""
    s = SimOdometry(preset(dropout_probability=0.05))
    s.reset(0.0, moving_pose(0.0), np.random.default_rng(seed))
    t, last_stamp = 0.0, -math.inf
    for dt in steps:
        t += dt
        s.observe(t, moving_pose(t))
        r = s.read(t)
        assert r.stamp <= t and r.age == pytest.approx(t - r.stamp, abs=1e-12)
        assert r.stamp >= last_stamp
        last_stamp = r.stamp
        assert is_rigid(r.T_task_base)
    assert all(v >= 0 for v in s.stats.values())


def test_rotation_noise_composes_through_geometry():
    """The noisy rotation is exp(n) @ R: it stays a proper rotation even for large noise."""
    s = fresh(SimOdometryOptions(rotation_noise_rad=1.0, warm_start=False))
    for _, r in run(s, 0.2):
        assert is_rigid(r.T_task_base)
    assert is_rigid(make_transform(rotvec_to_matrix(np.array([3.0, 0.0, 0.0]))))
