"""core.trajectory with ``interpolation = "pchip"``: the monotone cubic spline between waypoints.

Checked against scipy's own ``PchipInterpolator`` (an independent implementation) on positions,
widths and turns about a fixed axis, for the shape-preserving property (no axis leaves its
neighbouring waypoints' range), for continuous linear and angular velocity at the waypoints
where ``"linear"`` steps, and through the buffer.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.interpolate import PchipInterpolator
from scipy.spatial.transform import Rotation

from core import geometry as geo
from core.errors import TrajectoryError
from core.trajectory import Trajectory, TrajectoryBuffer, pchip_slopes

PROP = settings(max_examples=60, deadline=None)
seeds = st.integers(0, 2**32 - 1)


def random_waypoints(rng: np.random.Generator, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``(times, positions, quats, widths)``: gaps 0.01-0.2 s, some repeated values (flat runs)."""
    times = np.concatenate([[0.0], np.cumsum(rng.uniform(0.01, 0.2, n - 1))])
    positions = rng.uniform(-0.5, 0.5, (n, 3))
    widths = rng.uniform(0.0, 0.085, n)
    if n > 3:  # a flat run and a repeated width: the spline must stay flat there
        positions[1:3, 0] = positions[1, 0]
        widths[-2:] = widths[-2]
    q = rng.normal(size=(n, 4))
    return times, positions, q / np.linalg.norm(q, axis=-1, keepdims=True), widths


def pchip(rng: np.random.Generator, n: int) -> Trajectory:
    times, p, q, g = random_waypoints(rng, n)
    return Trajectory(times, p, q, g, interpolation="pchip")


@PROP
@given(seed=seeds, n=st.integers(2, 20))
def test_slopes_and_samples_equal_scipys_pchip(seed, n):
    rng = np.random.default_rng(seed)
    traj = pchip(rng, n)
    values = np.concatenate([traj.positions, traj.gripper[:, None]], axis=1)
    reference = PchipInterpolator(traj.times, values, axis=0)
    np.testing.assert_allclose(pchip_slopes(traj.times, values), reference.derivative()(traj.times), atol=1e-9)
    t = rng.uniform(traj.start, traj.end, 50)
    p, _, g = traj.sample(t)
    np.testing.assert_allclose(p, reference(t)[:, :3], atol=1e-12)
    np.testing.assert_allclose(g, reference(t)[:, 3], atol=1e-12)


def test_passes_through_the_waypoints_and_holds_outside():
    traj = pchip(np.random.default_rng(1), 9)
    p, q, g = traj.sample(traj.times)
    np.testing.assert_allclose(p, traj.positions, atol=1e-15)
    np.testing.assert_allclose(g, traj.gripper, atol=1e-15)
    p_out, _, g_out = traj.sample(np.array([traj.start - 1.0, traj.end + 1.0]))
    np.testing.assert_allclose(p_out, traj.positions[[0, -1]], atol=1e-15)
    np.testing.assert_allclose(g_out, traj.gripper[[0, -1]], atol=1e-15)


@PROP
@given(seed=seeds, n=st.integers(2, 20))
def test_no_axis_overshoots_its_neighbouring_waypoints(seed, n):
    traj = pchip(np.random.default_rng(seed), n)
    values = np.concatenate([traj.positions, traj.gripper[:, None]], axis=1)
    for i in range(n - 1):
        t = np.linspace(traj.times[i], traj.times[i + 1], 41)
        p, _, g = traj.sample(t)
        v = np.concatenate([p, g[:, None]], axis=1)
        lo, hi = np.minimum(values[i], values[i + 1]), np.maximum(values[i], values[i + 1])
        assert np.all(v >= lo - 1e-12) and np.all(v <= hi + 1e-12), f"segment {i} leaves [{lo}, {hi}]"


def test_passes_through_the_waypoint_rotations_on_unit_quaternions():
    traj = pchip(np.random.default_rng(2), 12)
    _, q, _ = traj.sample(traj.times)
    assert np.all(geo.quat_angle(q, traj.quats) < 1e-9)
    _, q_between, _ = traj.sample(np.linspace(traj.start, traj.end, 300))
    np.testing.assert_allclose(np.linalg.norm(q_between, axis=-1), 1.0, atol=1e-12)


@PROP
@given(seed=seeds, u=st.floats(0.0, 1.0), rate=st.floats(-3.0, 3.0))
def test_a_turn_at_a_constant_rate_is_the_slerp(seed, u, rate):
    rng = np.random.default_rng(seed)
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    times = np.arange(7) * 0.05
    q0 = Rotation.random(random_state=seed % 2**31)
    q = np.stack([geo.quat_from_xyzw((q0 * Rotation.from_rotvec(axis * rate * t)).as_quat()) for t in times])
    p, g = np.zeros((7, 3)), np.zeros(7)
    t = u * times[-1]
    _, q_linear, _ = Trajectory(times, p, q, g).sample(t)
    _, q_pchip, _ = Trajectory(times, p, q, g, interpolation="pchip").sample(t)
    assert geo.quat_angle(q_pchip, q_linear) < 1e-9


@PROP
@given(seed=seeds, n=st.integers(3, 15))
def test_a_turn_about_a_fixed_axis_follows_scipys_pchip_of_the_angle(seed, n):
    """Waypoints about one axis, the angle increasing or not: the sampled angle about that axis
    is scipy's monotone spline of the waypoint angles (steps below pi, so the short arc is the
    waypoints' own)."""
    rng = np.random.default_rng(seed)
    times = np.concatenate([[0.0], np.cumsum(rng.uniform(0.02, 0.2, n - 1))])
    angles = np.cumsum(rng.uniform(-1.0, 1.0, n))
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    q = geo.rotvec_to_quat(angles[:, None] * axis)
    traj = Trajectory(times, np.zeros((n, 3)), q, np.zeros(n), interpolation="pchip")
    t = rng.uniform(times[0], times[-1], 40)
    _, q_t, _ = traj.sample(t)
    expected = geo.rotvec_to_quat(PchipInterpolator(times, angles)(t)[:, None] * axis)
    assert np.all(geo.quat_angle(q_t, expected) < 1e-9)


def test_angular_velocity_is_continuous_at_waypoints():
    """A wrist turning and tilting at the same time (about changing axes), 0.05 s steps: the
    angular velocity's step across each waypoint, against linear's."""
    times = np.arange(10) * 0.05
    rotvecs = np.stack([0.4 * np.sin(6 * times), 1.2 * times, 0.2 * times**2], axis=1)
    q = geo.rotvec_to_quat(rotvecs)
    p, g = np.zeros((10, 3)), np.zeros(10)
    eps = 1e-6

    def omega(traj, t0, t1):  # body-frame angular velocity [rad/s] from t0 to t1
        qa, qb = traj.sample(t0)[1], traj.sample(t1)[1]
        return geo.quat_to_rotvec(geo.quat_multiply(geo.quat_conjugate(qa), qb)) / (t1 - t0)

    steps = {}
    for mode in ("linear", "pchip"):
        traj = Trajectory(times, p, q, g, interpolation=mode)
        steps[mode] = max(np.linalg.norm(omega(traj, tk, tk + eps) - omega(traj, tk - eps, tk)) for tk in times[1:-1])
    assert steps["linear"] > 0.3, steps
    assert steps["pchip"] < 0.05 * steps["linear"], steps


def test_velocity_is_continuous_at_waypoints_where_linear_steps():
    """A 0.05 s chunk bending at its waypoints (a policy's actions): the finite-difference velocity
    just before and after each interior waypoint."""
    times = np.arange(8) * 0.05
    positions = np.stack([0.1 * times, 0.02 * np.sin(12 * times), 0.3 * times**2], axis=1)
    q = np.tile([1.0, 0.0, 0.0, 0.0], (8, 1))
    widths = np.full(8, 0.05)
    eps = 1e-6
    for mode, expect_step in (("linear", True), ("pchip", False)):
        traj = Trajectory(times, positions, q, widths, interpolation=mode)
        steps = []
        for tk in times[1:-1]:
            before = (traj.sample(tk)[0] - traj.sample(tk - eps)[0]) / eps
            after = (traj.sample(tk + eps)[0] - traj.sample(tk)[0]) / eps
            steps.append(np.linalg.norm(after - before))
        if expect_step:
            assert max(steps) > 0.05, f"linear should step at the waypoints, max step {max(steps)} m/s"
        else:
            assert max(steps) < 1e-4, f"pchip should not step at the waypoints, max step {max(steps)} m/s"


def test_by_hand_three_points():
    """Times 0, 1, 2, values 0, 1, 3: interior slope is the harmonic mean of 1 and 2 = 4/3;
    end slopes (3*1 - 2)/2 = 0.5 and (3*2 - 1)/2 = 2.5; at t = 0.5 the Hermite cubic gives
    0.5 * 0 + 0.125 * 0.5 + 0.5 * 1 - 0.125 * 4/3."""
    traj = Trajectory([0.0, 1.0, 2.0], [[0, 0, 0], [1, 0, 0], [3, 0, 0]], np.tile([1.0, 0, 0, 0], (3, 1)),
                      [0.0, 0.0, 0.0], interpolation="pchip")  # fmt: skip
    np.testing.assert_allclose(pchip_slopes(traj.times, traj.positions[:, :1])[:, 0], [0.5, 4 / 3, 2.5])
    p, _, _ = traj.sample(0.5)
    assert p[0] == pytest.approx(0.125 * 0.5 + 0.5 - 0.125 * 4 / 3)


def test_derived_trajectories_keep_the_interpolation():
    traj = pchip(np.random.default_rng(4), 7)
    derived = [
        traj.after(traj.times[2]), traj.shifted(0.3), traj.resample(np.linspace(traj.start, traj.end, 5)),
        traj.in_frame(np.eye(4), "tcp"), Trajectory.from_transforms(traj.times, traj.transforms(), traj.gripper,
                                                                    interpolation="pchip"),
    ]  # fmt: skip
    assert all(d.interpolation == "pchip" for d in derived)
    assert traj.interpolated("pchip") is traj
    linear = traj.interpolated("linear")
    assert linear.interpolation == "linear" and np.array_equal(linear.positions, traj.positions)


def test_unknown_interpolation_is_refused_naming_the_choices():
    with pytest.raises(TrajectoryError, match=r"unknown trajectory interpolation 'cubic'; choose one of linear, pchip"):
        Trajectory([0.0], [[0, 0, 0]], [[1.0, 0, 0, 0]], [0.0], interpolation="cubic")
    with pytest.raises(TrajectoryError, match="unknown trajectory interpolation"):
        TrajectoryBuffer(0.1, interpolation="spline")


def test_buffer_samples_everything_it_holds_with_its_interpolation():
    rng = np.random.default_rng(5)
    buffer = TrajectoryBuffer(0.1, interpolation="pchip")
    times, p, q, g = random_waypoints(rng, 10)
    first = buffer.merge(Trajectory(times, p, q, g), now=0.0)
    assert first.interpolation == "pchip"
    times2, p2, q2, g2 = random_waypoints(rng, 10)
    merged = buffer.merge(Trajectory(times2 + 0.2, p2, q2, g2), now=0.25)
    assert merged.interpolation == "pchip"
    # from the second new waypoint after now + window on, the merged trajectory is the new one's spline
    new = Trajectory(times2 + 0.2, p2, q2, g2, interpolation="pchip")
    later = new.times[new.times > 0.35][1:]
    t = np.linspace(later[0], later[-1], 30)
    np.testing.assert_allclose(merged.sample(t)[0], new.sample(t)[0], atol=1e-12)
