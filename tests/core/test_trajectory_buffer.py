"""core.trajectory.TrajectoryBuffer: merging successive predictions with a cross-fade, and preview."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from core import geometry as geo
from core.errors import TrajectoryError
from core.trajectory import Trajectory, TrajectoryBuffer
from core.values import PreviewTargets

PROP = settings(max_examples=60, deadline=None)
seeds = st.integers(0, 2**32 - 1)
I4 = [1.0, 0.0, 0.0, 0.0]


def random_trajectory(rng: np.random.Generator, n: int, t0: float) -> Trajectory:
    """``n`` waypoints from ``t0`` with gaps 0.01-0.3 s, positions within 1 m, random rotations."""
    times = t0 + np.concatenate([[0.0], np.cumsum(rng.uniform(0.01, 0.3, n - 1))])
    q = rng.normal(size=(n, 4))
    q /= np.linalg.norm(q, axis=-1, keepdims=True)
    return Trajectory(times, rng.uniform(-1, 1, (n, 3)), q, rng.uniform(0.0, 0.085, n))


def linear(times, p0, v, rotvec=(0.0, 0.0, 0.0), width=0.05) -> Trajectory:
    """Constant velocity ``v`` [m/s] from ``p0`` at t = 0, fixed rotation and gripper width."""
    times = np.asarray(times, float)
    q = np.tile(geo.rotvec_to_quat(np.asarray(rotvec, float)), (len(times), 1))
    return Trajectory(times, np.asarray(p0) + times[:, None] * np.asarray(v), q, np.full(len(times), width))


def assert_same_pose(a: tuple, b: tuple, tol: float = 1e-9) -> None:
    np.testing.assert_allclose(a[0], b[0], atol=tol)
    assert np.all(geo.quat_angle(a[1], b[1]) < tol)
    np.testing.assert_allclose(a[2], b[2], atol=tol)


def test_negative_window_is_refused():
    with pytest.raises(TrajectoryError, match="smoothing_window"):
        TrajectoryBuffer(-0.1)


def test_empty_buffer_takes_the_new_trajectory_as_is():
    buf = TrajectoryBuffer(0.1)
    assert buf.current is None and buf.preview(0.0, [0.0]) is None
    new = linear([1.0, 2.0, 3.0], [0, 0, 0], [1, 0, 0])
    assert buf.merge(new, now=2.5) is new  # even waypoints before now are kept
    assert buf.current is new
    buf.reset()
    assert buf.current is None


def test_frames_other_than_task_are_refused():
    buf = TrajectoryBuffer(0.1)
    tcp = Trajectory([0.0, 1.0], np.zeros((2, 3)), [I4, I4], [0.0, 0.0], "tcp")
    with pytest.raises(TrajectoryError, match="frame 'tcp'.*in_frame"):
        buf.merge(tcp, 0.0)
    buf.merge(linear([0.0, 1.0], [0, 0, 0], [0, 0, 0]), 0.0)
    with pytest.raises(TrajectoryError, match="frame 'tcp'"):
        buf.merge(tcp, 0.5)


def test_new_trajectory_entirely_in_the_past_keeps_the_old_one():
    buf = TrajectoryBuffer(0.1)
    old = linear([0.0, 5.0], [0, 0, 0], [1, 0, 0])
    buf.merge(old, 0.0)
    assert buf.merge(linear([0.0, 1.0], [5, 5, 5], [0, 0, 0]), now=1.0) is old
    assert buf.current is old


def test_linear_blend_by_hand():
    """Old: x = t m, y = 0. New: x = t, y = 1 m, waypoints every 0.02 s. Window 0.1 s from now = 0.5 s.

    At knot t the weight of the new trajectory is (t - 0.5) / 0.1, so y(t) = (t - 0.5) / 0.1.
    """
    buf = TrajectoryBuffer(0.1)
    buf.merge(linear([0.0, 2.0], [0, 0, 0], [1, 0, 0], width=0.08), 0.0)
    new = linear(np.round(np.arange(0.0, 1.001, 0.02), 12), [0, 1, 0], [1, 0, 0], width=0.02)
    merged = buf.merge(new, now=0.5)
    assert merged.times[0] == 0.5
    assert np.all(merged.times[1:] > 0.5)
    inside = (merged.times > 0.5) & (merged.times < 0.6)
    np.testing.assert_allclose(merged.times[inside], [0.52, 0.54, 0.56, 0.58], atol=1e-12)
    alpha = np.clip((merged.times - 0.5) / 0.1, 0.0, 1.0)
    np.testing.assert_allclose(merged.positions[:, 0], merged.times, atol=1e-12)
    np.testing.assert_allclose(merged.positions[:, 1], alpha, atol=1e-12)
    np.testing.assert_allclose(merged.gripper, 0.08 + alpha * (0.02 - 0.08), atol=1e-12)
    # between knots the blend stays between old (y = 0) and new (y = 1)
    t = np.linspace(0.5, 0.6, 101)
    y = merged.sample(t)[0][:, 1]
    assert np.all(y >= -1e-12) and np.all(y <= 1.0 + 1e-12)
    assert np.all(np.diff(y) >= -1e-12)


def test_rotation_blend_by_hand():
    """Old holds identity, new holds 1 rad about z: at weight alpha the blend is alpha rad about z."""
    buf = TrajectoryBuffer(0.2)
    buf.merge(linear([0.0, 3.0], [0, 0, 0], [0, 0, 0]), 0.0)
    new = linear(np.arange(0.0, 3.0, 0.05), [0, 0, 0], [0, 0, 0], rotvec=(0, 0, 1.0))
    merged = buf.merge(new, now=1.0)
    alpha = np.clip((merged.times - 1.0) / 0.2, 0.0, 1.0)
    assert 0.0 < alpha[1] < 1.0  # knots inside the window exist
    np.testing.assert_allclose(np.linalg.norm(merged.quats, axis=-1), 1.0, atol=1e-14)
    rotvecs = geo.quat_to_rotvec(merged.quats)
    np.testing.assert_allclose(rotvecs, alpha[:, None] * [0.0, 0.0, 1.0], atol=1e-12)


def test_sparse_new_trajectory_is_followed_from_now_plus_window():
    """New waypoints 1 s apart: after the window the merged one must follow the new one's own
    interpolation, not a straight line from the old pose to the first future waypoint."""
    buf = TrajectoryBuffer(0.1)
    buf.merge(linear([0.0, 10.0], [0, 0, 0], [0, 0, 0]), 0.0)
    new = linear([0.0, 1.0, 2.0], [0, 1, 0], [1, 0, 0])
    merged = buf.merge(new, now=0.5)
    for t in (0.6, 0.7, 0.9, 1.0, 1.5, 2.0, 4.0):
        assert_same_pose(merged.sample(t), new.sample(t), 1e-12)
    # knots 0.5 (old pose, origin) and 0.6 (new pose (0.6, 1, 0)): half way is their midpoint
    np.testing.assert_array_equal(merged.times, [0.5, 0.6, 1.0, 2.0])
    np.testing.assert_allclose(merged.sample(0.55)[0], [0.3, 0.5, 0.0], atol=1e-12)


def test_new_ending_inside_the_window_ends_on_the_new_pose():
    buf = TrajectoryBuffer(0.3)
    buf.merge(linear([0.0, 10.0], [0, 0, 0], [1, 0, 0]), 0.0)
    new = linear([0.9, 1.05, 1.1], [0, 2, 0], [0, 0, 0])
    merged = buf.merge(new, now=1.0)
    assert abs(merged.end - 1.3) < 1e-12
    for t in (1.3, 1.31, 5.0):
        assert_same_pose(merged.sample(t), new.sample(t), 1e-12)


def test_zero_window_switches_at_the_first_new_waypoint():
    buf = TrajectoryBuffer(0.0)
    buf.merge(linear([0.0, 10.0], [0, 0, 0], [1, 0, 0]), 0.0)
    new = linear([0.0, 0.5, 1.0, 1.5], [0, 1, 0], [0, 0, 0])
    merged = buf.merge(new, now=0.7)
    np.testing.assert_allclose(merged.times, [0.7, 1.0, 1.5], atol=0)
    np.testing.assert_allclose(merged.positions, [[0.7, 0, 0], [0, 1, 0], [0, 1, 0]], atol=1e-12)


def test_knot_at_now_plus_window_does_not_duplicate_a_waypoint():
    """0.3 + 0.1 = 0.4000000000000001 in floating point: no second knot 1e-16 s after 0.4."""
    buf = TrajectoryBuffer(0.1)
    buf.merge(linear([0.0, 1.0], [0, 0, 0], [1, 0, 0]), 0.0)
    merged = buf.merge(linear([0.2, 0.4, 0.6], [0, 1, 0], [1, 0, 0]), now=0.3)
    assert len(merged) == 3
    np.testing.assert_allclose(merged.times, [0.3, 0.4, 0.6], atol=1e-15)


@PROP
@given(
    seeds,
    st.one_of(st.just(0.0), st.floats(1e-6, 0.5)),  # window [s]
    st.floats(-0.5, 2.0),
    st.integers(1, 12),
    st.integers(1, 12),
)
def test_merge_properties(seed, window, now, n_old, n_new):
    rng = np.random.default_rng(seed)
    old = random_trajectory(rng, n_old, t0=rng.uniform(-1.0, 0.5))
    new = random_trajectory(rng, n_new, t0=now + rng.uniform(-1.0, 0.3))
    buf = TrajectoryBuffer(window)
    buf.merge(old, old.start)
    merged = buf.merge(new, now)
    if new.end <= now:  # nothing new ahead
        assert merged is old
        return
    assert buf.current is merged and merged.frame == "task"
    # exactly one sample at or before now, at now, equal to the old pose there
    assert merged.times[0] == now and np.sum(merged.times <= now) == 1
    assert np.all(np.diff(merged.times) > 1e-9)
    assert_same_pose(merged.sample(now), old.sample(now), 1e-12)
    # every new waypoint after now + window survives unchanged
    late = new.times[new.times > now + window + 1e-9]
    assert np.all(np.isin(late, merged.times))
    # from now + window on, the merged trajectory is the new one
    t_after = now + window + np.concatenate([[0.0], np.sort(rng.uniform(0.0, new.end - now + 1.0, 20))])
    if window == 0.0:
        t_after = t_after[t_after >= new.times[new.times > now][0]]
    assert_same_pose(merged.sample(t_after), new.sample(t_after), 1e-8)
    # inside the window: unit quaternions, and at the knots the exact blend
    inside = (merged.times > now) & (merged.times < now + window)
    t_in = merged.times[inside]
    alpha = (t_in - now) / window if window > 0 else np.zeros(0)
    p_old, q_old, g_old = old.sample(t_in)
    p_new, q_new, g_new = new.sample(t_in)
    np.testing.assert_allclose(merged.positions[inside], p_old + alpha[:, None] * (p_new - p_old), atol=1e-12)
    np.testing.assert_allclose(merged.gripper[inside], g_old + alpha * (g_new - g_old), atol=1e-12)
    assert np.all(np.abs(geo.quat_angle(q_old, merged.quats[inside]) - alpha * geo.quat_angle(q_old, q_new)) < 1e-7)
    t_dense = np.linspace(now, now + window, 23)
    np.testing.assert_allclose(np.linalg.norm(merged.sample(t_dense)[1], axis=-1), 1.0, atol=1e-12)


@PROP
@given(seeds, st.floats(0.05, 0.3))
def test_successive_merges_stay_continuous(seed, window):
    """A 10 Hz policy predicting 1 s ahead each time: the target never jumps at a merge."""
    rng = np.random.default_rng(seed)
    buf = TrajectoryBuffer(window)
    for k in range(5):
        now = 0.1 * k
        before = buf.current
        merged = buf.merge(random_trajectory(rng, 8, t0=now - 0.05), now)
        if before is not None:
            assert_same_pose(merged.sample(now), before.sample(now), 1e-12)
        np.testing.assert_allclose(np.linalg.norm(merged.quats, axis=-1), 1.0, atol=1e-14)


def test_preview_shapes_and_values():
    buf = TrajectoryBuffer(0.1)
    traj = linear([0.0, 2.0], [0, 0, 0], [1, 0, 0], rotvec=(0, 0.5, 0), width=0.03)
    buf.merge(traj, 0.0)
    offsets = np.array([-0.06, -0.02, 0.0, 0.02, 0.04, 0.06, 1.0])
    prev = buf.preview(0.5, offsets)
    assert isinstance(prev, PreviewTargets)
    assert prev.now == 0.5
    np.testing.assert_allclose(prev.times, 0.5 + offsets, atol=0)
    assert prev.T_task_tcp.shape == (7, 4, 4) and prev.gripper_width.shape == (7,)
    np.testing.assert_allclose(prev.T_task_tcp[:, 0, 3], 0.5 + offsets, atol=1e-12)  # x = t
    np.testing.assert_allclose(
        prev.T_task_tcp[:, :3, :3], np.broadcast_to(geo.rotvec_to_matrix([0, 0.5, 0]), (7, 3, 3)), atol=1e-12
    )
    np.testing.assert_allclose(prev.gripper_width, 0.03, atol=0)
    assert geo.is_rigid(prev.T_task_tcp)
    # after a merge the preview reads the merged trajectory (which starts at now: earlier holds)
    merged = buf.merge(linear([0.0, 0.5, 1.0, 2.0], [0, 1, 0], [1, 0, 0]), now=0.5)
    prev = buf.preview(0.5, offsets)
    T, g = merged.sample_transforms(0.5 + offsets)
    np.testing.assert_allclose(prev.T_task_tcp, T, atol=0)
    np.testing.assert_allclose(prev.gripper_width, g, atol=0)
    np.testing.assert_allclose(prev.T_task_tcp[:3, 1, 3], 0.0, atol=1e-12)  # offsets <= 0: old pose at now
    np.testing.assert_allclose(prev.T_task_tcp[-1, :3, 3], [1.5, 1.0, 0.0], atol=1e-12)  # 1 s ahead: new
