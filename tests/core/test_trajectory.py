"""core.trajectory.Trajectory: validation, lerp/slerp sampling, hold, frames, resampling."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation, Slerp

from core import geometry as geo
from core.errors import TrajectoryError
from core.trajectory import UNIT_QUAT_TOLERANCE, Trajectory

PROP = settings(max_examples=50, deadline=None)
seeds = st.integers(0, 2**32 - 1)


def random_trajectory(rng: np.random.Generator, n: int, t0: float = 0.0, frame: str = "task") -> Trajectory:
    """``n`` waypoints with random gaps 0.01-0.5 s, positions within 1 m, random rotations."""
    times = t0 + np.concatenate([[0.0], np.cumsum(rng.uniform(0.01, 0.5, n - 1))])
    q = rng.normal(size=(n, 4))
    q /= np.linalg.norm(q, axis=-1, keepdims=True)
    return Trajectory(times, rng.uniform(-1, 1, (n, 3)), q, rng.uniform(0.0, 0.085, n), frame)


def same_rotation(qa, qb, tol=1e-9) -> bool:
    return bool(np.all(geo.quat_angle(qa, qb) < tol))


# --- construction -------------------------------------------------------------------------


def test_fields_shapes_and_normalisation():
    q = np.array([[1.0, 0, 0, 0], [1.0 + 0.5 * UNIT_QUAT_TOLERANCE, 0, 0, 0]])  # within tolerance
    traj = Trajectory([0.0, 1.0], [[0, 0, 0], [1, 2, 3]], q, [0.01, 0.02])
    assert traj.times.shape == (2,) and traj.positions.shape == (2, 3)
    assert traj.quats.shape == (2, 4) and traj.gripper.shape == (2,)
    np.testing.assert_allclose(np.linalg.norm(traj.quats, axis=-1), 1.0, atol=1e-15)
    assert traj.frame == "task" and len(traj) == 2 and traj.start == 0.0 and traj.end == 1.0
    assert traj.times.dtype == np.float64


def test_from_transforms_and_transforms_round_trip():
    rng = np.random.default_rng(3)
    traj = random_trajectory(rng, 6)
    back = Trajectory.from_transforms(traj.times, traj.transforms(), traj.gripper, "tcp")
    np.testing.assert_allclose(back.positions, traj.positions, atol=1e-15)
    assert same_rotation(back.quats, traj.quats)
    assert back.frame == "tcp"


# --- sampling -----------------------------------------------------------------------------


def test_sample_at_waypoints_returns_waypoints():
    traj = random_trajectory(np.random.default_rng(0), 8)
    p, q, g = traj.sample(traj.times)
    np.testing.assert_allclose(p, traj.positions, atol=1e-12)
    assert same_rotation(q, traj.quats)
    np.testing.assert_allclose(g, traj.gripper, atol=1e-15)


def test_sample_by_hand():
    """Position 0 -> 2 m along x over 2 s, rotation 0 -> 1 rad about z, width 0.08 -> 0.02 m."""
    traj = Trajectory(
        [1.0, 3.0],
        [[0, 0, 0], [2, 0, 0]],
        [[1, 0, 0, 0], geo.rotvec_to_quat([0, 0, 1.0])],
        [0.08, 0.02],
    )
    p, q, g = traj.sample(1.5)
    np.testing.assert_allclose(p, [0.5, 0, 0], atol=1e-15)
    np.testing.assert_allclose(geo.quat_to_rotvec(q), [0, 0, 0.25], atol=1e-12)
    assert abs(g - 0.065) < 1e-15
    assert p.shape == (3,) and q.shape == (4,) and g.shape == ()


@PROP
@given(seeds, st.floats(0.0, 1.0))
def test_sample_lerps_positions_and_slerps_rotations(seed, u):
    rng = np.random.default_rng(seed)
    traj = random_trajectory(rng, 5)
    t = traj.start + u * (traj.end - traj.start)
    i = min(int(np.searchsorted(traj.times, t, side="right")) - 1, len(traj) - 2)
    a = (t - traj.times[i]) / (traj.times[i + 1] - traj.times[i])
    p, q, g = traj.sample(t)
    np.testing.assert_allclose(p, (1 - a) * traj.positions[i] + a * traj.positions[i + 1], atol=1e-12)
    assert abs(g - ((1 - a) * traj.gripper[i] + a * traj.gripper[i + 1])) < 1e-12
    # rotations: scipy's Slerp over the same key rotations (independent implementation, xyzw)
    ref = Slerp(traj.times, Rotation.from_quat(geo.quat_to_xyzw(traj.quats)))([t])[0]
    assert same_rotation(q, geo.quat_from_xyzw(ref.as_quat()), 1e-8)
    # constant angular speed along the segment
    total = geo.quat_angle(traj.quats[i], traj.quats[i + 1])
    assert abs(geo.quat_angle(traj.quats[i], q) - a * total) < 1e-8


def test_sample_is_vectorised():
    traj = random_trajectory(np.random.default_rng(1), 6)
    t = np.linspace(traj.start - 1, traj.end + 1, 12).reshape(3, 4)
    p, q, g = traj.sample(t)
    assert p.shape == (3, 4, 3) and q.shape == (3, 4, 4) and g.shape == (3, 4)
    for idx in np.ndindex(3, 4):
        pi, qi, gi = traj.sample(t[idx])
        np.testing.assert_allclose(p[idx], pi, atol=1e-15)
        np.testing.assert_allclose(q[idx], qi, atol=1e-15)
        assert g[idx] == gi
    T, w = traj.sample_transforms(t)
    assert T.shape == (3, 4, 4, 4) and w.shape == (3, 4)
    np.testing.assert_allclose(T, geo.pose_to_transform(p, q), atol=0)


def test_hold_outside_the_time_range():
    traj = random_trajectory(np.random.default_rng(2), 4, t0=10.0)
    for t, k in ((traj.start - 5.0, 0), (traj.start - 1e-9, 0), (traj.end + 1e-9, -1), (traj.end + 100.0, -1)):
        p, q, g = traj.sample(t)
        np.testing.assert_allclose(p, traj.positions[k], atol=1e-15)
        assert same_rotation(q, traj.quats[k])
        assert g == traj.gripper[k]


def test_single_waypoint_trajectory_holds_everywhere():
    T = geo.make_transform(geo.rotvec_to_matrix([0.1, 0.2, 0.3]), [0.4, 0.5, 0.6])
    traj = Trajectory.hold(2.0, T, 0.05)
    assert len(traj) == 1 and traj.start == traj.end == 2.0
    for t in (-1.0, 2.0, 7.5):
        Ts, g = traj.sample_transforms(t)
        np.testing.assert_allclose(Ts, T, atol=1e-15)
        assert g == 0.05
    p, q, g = traj.sample(np.zeros((2, 3)))
    assert p.shape == (2, 3, 3) and q.shape == (2, 3, 4) and g.shape == (2, 3)
    np.testing.assert_allclose(p, np.broadcast_to([0.4, 0.5, 0.6], (2, 3, 3)), atol=0)


# --- transformation -----------------------------------------------------------------------


@PROP
@given(seeds, st.floats(-1.0, 3.0))
def test_in_frame_equals_manual_transform(seed, t):
    rng = np.random.default_rng(seed)
    traj = random_trajectory(rng, 5, frame="tcp")
    T_new_old = geo.make_transform(geo.rotvec_to_matrix(rng.normal(size=3)), rng.normal(size=3))
    moved = traj.in_frame(T_new_old, "task")
    assert moved.frame == "task"
    np.testing.assert_array_equal(moved.times, traj.times)
    np.testing.assert_array_equal(moved.gripper, traj.gripper)
    manual = np.stack([T_new_old @ T for T in traj.transforms()])
    np.testing.assert_allclose(moved.transforms(), manual, atol=1e-12)
    # a rigid change of frame commutes with lerp/slerp, so it holds between waypoints too
    np.testing.assert_allclose(moved.sample_transforms(t)[0], T_new_old @ traj.sample_transforms(t)[0], atol=1e-9)


def test_in_frame_by_hand():
    """A TCP-frame waypoint 0.1 m ahead (+z) of a TCP at (1, 0, 0) yawed 90 deg is at (1, 0, 0.1)."""
    traj = Trajectory([0.0], [[0.0, 0.0, 0.1]], [[1.0, 0, 0, 0]], [0.0], "tcp")
    T_task_tcp = geo.make_transform(geo.yaw_rotation(math.pi / 2), [1.0, 0.0, 0.0])
    moved = traj.in_frame(T_task_tcp, "task")
    np.testing.assert_allclose(moved.positions[0], [1.0, 0.0, 0.1], atol=1e-15)
    np.testing.assert_allclose(geo.quat_to_matrix(moved.quats[0]), geo.yaw_rotation(math.pi / 2), atol=1e-15)


def test_resample_and_shifted():
    traj = random_trajectory(np.random.default_rng(4), 6, frame="tcp")
    times = np.linspace(traj.start - 0.5, traj.end + 0.5, 17)
    res = traj.resample(times)
    assert res.frame == "tcp" and len(res) == 17
    p, q, g = traj.sample(times)
    np.testing.assert_allclose(res.positions, p, atol=1e-15)
    assert same_rotation(res.quats, q)
    np.testing.assert_allclose(res.gripper, g, atol=0)
    late = traj.shifted(2.5)
    np.testing.assert_allclose(late.times, traj.times + 2.5, atol=1e-15)
    assert late.frame == "tcp"
    for t in np.linspace(traj.start - 1, traj.end + 1, 9):
        np.testing.assert_allclose(late.sample(t + 2.5)[0], traj.sample(t)[0], atol=1e-12)
        assert same_rotation(late.sample(t + 2.5)[1], traj.sample(t)[1], 1e-8)


def test_after_keeps_strictly_later_waypoints():
    traj = Trajectory([0.0, 1.0, 2.0], np.zeros((3, 3)), [[1.0, 0, 0, 0]] * 3, [0.0, 0.01, 0.02], "tcp")
    later = traj.after(1.0)
    np.testing.assert_array_equal(later.times, [2.0])
    np.testing.assert_array_equal(later.gripper, [0.02])
    assert later.frame == "tcp"
    assert traj.after(2.0) is None
    assert len(traj.after(-1.0)) == 3


# --- bad input ----------------------------------------------------------------------------

I4 = [1.0, 0.0, 0.0, 0.0]


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"times": [0.0, 1.0, 1.0]}, r"strictly increasing: times\[1\]=1\.000000 s, times\[2\]=1\.000000"),
        ({"times": [0.0, 2.0, 1.0]}, r"strictly increasing: times\[1\]=2\.000000 s"),
        ({"times": [0.0, np.nan, 2.0]}, "times contains NaN"),
        ({"positions": [[0, 0, 0], [np.nan, 0, 0], [0, 0, 0]]}, "positions contains NaN"),
        ({"quats": [I4, [np.inf, 0, 0, 0], I4]}, "quats contains NaN or Inf"),
        ({"gripper": [0.0, np.nan, 0.0]}, "gripper contains NaN"),
        ({"quats": [I4, [1.01, 0, 0, 0], I4]}, r"quaternion 1 has norm 1\.010000.*unit"),
        ({"quats": [I4, I4, [0.0, 0, 0, 0]]}, "quaternion 2 has norm 0.000000"),
        ({"positions": np.zeros((3, 2))}, r"positions must have shape \(3, 3\), got \(3, 2\)"),
        ({"positions": np.zeros((2, 3))}, r"positions must have shape \(3, 3\), got \(2, 3\)"),
        ({"quats": np.tile([1.0, 0, 0], (3, 1))}, r"quats must have shape \(3, 4\), got \(3, 3\)"),
        ({"gripper": [0.0, 0.0]}, r"gripper must have shape \(3,\), got \(2,\)"),
        ({"times": [], "positions": np.zeros((0, 3)), "quats": np.zeros((0, 4)), "gripper": []}, "at least one"),
    ],
)
def test_bad_input_raises_trajectory_error_naming_the_problem(kwargs, message):
    args = {"times": [0.0, 1.0, 2.0], "positions": np.zeros((3, 3)), "quats": [I4] * 3, "gripper": np.zeros(3)}
    args.update(kwargs)
    with pytest.raises(TrajectoryError, match=message):
        Trajectory(**args)


def test_error_is_also_a_value_error():
    with pytest.raises(ValueError):
        Trajectory([1.0, 0.0], np.zeros((2, 3)), [I4, I4], [0.0, 0.0])
