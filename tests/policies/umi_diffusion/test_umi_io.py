"""Observation assembly and action decoding, exactly as UMI (facts §8)."""

from __future__ import annotations

import logging

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from core import geometry as geo
from core.errors import ConfigError
from core.values import CameraFrame, Observation
from policies.umi_diffusion.action import decode_actions, decode_poses, encode_actions, squeezed_widths
from policies.umi_diffusion.fixtures import fixture_spec
from policies.umi_diffusion.observation import ObservationHistory, assemble_observation, prepare_image

DT = 3 / 59.94

finite = st.floats(-1.0, 1.0, allow_nan=False)
rotvecs = arrays(np.float64, (16, 3), elements=st.floats(-3.0, 3.0, allow_nan=False))
positions = arrays(np.float64, (16, 3), elements=finite)


def _pose(p, rv):
    return geo.make_transform(geo.rotvec_to_matrix(np.asarray(rv)), np.asarray(p))


@given(positions, rotvecs, arrays(np.float64, (16,), elements=st.floats(0, 0.085)), positions, rotvecs,
       st.floats(0, 100))  # fmt: skip
def test_decode_of_encode_is_identity(p, rv, widths, p_ref, rv_ref, t0):
    T_ref = _pose(p_ref[0], rv_ref[0])
    T = _pose(p, rv)
    actions = encode_actions(T, widths, T_ref)
    assert actions.shape == (16, 10)
    traj = decode_actions(actions, T_ref, t0, DT)
    np.testing.assert_allclose(traj.times, t0 + DT * np.arange(16))
    np.testing.assert_allclose(traj.transforms(), T, atol=1e-9)
    np.testing.assert_allclose(traj.gripper, widths)
    assert traj.frame == "task"


def test_action_layout_is_relative_position_rot6d_rows_width():
    T_ref = _pose([0.4, 0.1, 0.3], [0, 0, np.pi / 2])
    T = _pose([0.4, 0.2, 0.3], [0, 0, np.pi / 2])[None]
    a = encode_actions(T, [0.05], T_ref)[0]
    np.testing.assert_allclose(a[:3], [0.1, 0.0, 0.0], atol=1e-12)  # +y in task = +x in the rotated TCP frame
    np.testing.assert_allclose(a[3:9], [1, 0, 0, 0, 1, 0], atol=1e-12)  # identity: first two rows
    assert a[9] == 0.05


def test_decoding_orthonormalises_network_rot6d():
    a = np.zeros((1, 10))
    a[0, 3:9] = [2.0, 0.1, 0.0, 0.3, 1.5, 0.0]
    T, _ = decode_poses(a, np.eye(4))
    assert geo.is_rigid(T[0])
    np.testing.assert_allclose(T[0, 0, :3], [2, 0.1, 0] / np.linalg.norm([2, 0.1, 0]))


def test_latency_shifts_steps_earlier_and_past_steps_are_dropped():
    actions = encode_actions(np.repeat(np.eye(4)[None], 16, 0), np.full(16, 0.03), np.eye(4))
    traj = decode_actions(actions, np.eye(4), 10.0, DT, latency=0.12)
    assert traj.times[0] >= 10.0
    k0 = int(np.ceil(0.12 / DT))
    np.testing.assert_allclose(traj.times, 10.0 + DT * np.arange(k0, 16) - 0.12)
    held = decode_actions(actions, np.eye(4), 10.0, DT, latency=5.0)
    assert len(held) == 1 and held.times[0] == 10.0


def test_image_is_cover_resized_centre_cropped_and_scaled():
    img = np.zeros((120, 200, 3), np.uint8)
    img[:, 40:160] = 255  # a bright centre band, 120 px wide
    out = prepare_image(img, (60, 60))
    assert out.shape == (3, 60, 60) and out.dtype == np.float32
    # resized to 60 x 100, cropped to columns 20..80: the band (columns 20..80 after resizing) fills it
    assert out.min() == pytest.approx(1.0) and out.max() == 1.0
    same = prepare_image(np.full((224, 224, 3), 51, np.uint8), (224, 224))
    np.testing.assert_allclose(same, 0.2)
    with pytest.raises(ConfigError, match=r"shape \(224, 224\) and dtype uint8; expected \(H, W, 3\) uint8"):
        prepare_image(np.zeros((224, 224), np.uint8), (224, 224))


def _obs(t, T, width=0.04, value=0):
    return Observation(t, T, width, {"cam": CameraFrame(t, "cam", np.full((224, 224, 3), value, np.uint8))})


def test_assembled_observation_is_relative_to_the_latest_pose_and_the_start():
    spec = fixture_spec()
    hist = ObservationHistory(keep_s=1.0, tolerance_s=DT / 2)
    T_start = _pose([0.5, 0.0, 0.2], [0.1, 0.2, 0.3])
    T_prev = _pose([0.45, 0.05, 0.25], [0.0, 0.5, 0.0])
    T_now = _pose([0.4, 0.1, 0.3], [0.3, 0.0, 0.2])
    for i, (T, w) in enumerate([(T_start, 0.08), (T_prev, 0.06), (T_now, 0.02)]):
        hist.add(_obs(i * DT, T, w, value=10 * i))
    inputs = assemble_observation(spec, hist, 2 * DT, T_start, "cam")
    rel_prev = geo.relative_transform(T_now, T_prev)
    np.testing.assert_allclose(inputs["robot0_eef_pos"][0], rel_prev[:3, 3], atol=1e-6)
    np.testing.assert_allclose(inputs["robot0_eef_pos"][1], 0.0, atol=1e-6)
    np.testing.assert_allclose(inputs["robot0_eef_rot_axis_angle"][0], geo.matrix_to_rot6d(rel_prev[:3, :3]), atol=1e-6)
    np.testing.assert_allclose(inputs["robot0_eef_rot_axis_angle"][1], [1, 0, 0, 0, 1, 0], atol=1e-6)
    wrt = geo.relative_transform(T_start, T_now)
    np.testing.assert_allclose(inputs["robot0_eef_rot_axis_angle_wrt_start"][1], geo.matrix_to_rot6d(wrt[:3, :3]), atol=1e-6)
    np.testing.assert_allclose(inputs["robot0_gripper_width"][:, 0], [0.06, 0.02], atol=1e-7)
    assert inputs["camera0_rgb"].shape == (2, 3, 224, 224)
    np.testing.assert_allclose(inputs["camera0_rgb"][:, 0, 0, 0], [10 / 255, 20 / 255], atol=1e-7)


def test_history_pads_at_the_episode_start_and_warns_on_gaps(caplog):
    spec = fixture_spec()
    hist = ObservationHistory(keep_s=1.0, tolerance_s=DT / 2)
    hist.add(_obs(0.0, np.eye(4), value=7))
    first = assemble_observation(spec, hist, 0.0, np.eye(4), "cam")
    np.testing.assert_allclose(first["camera0_rgb"][:, 0, 0, 0], [7 / 255, 7 / 255], atol=1e-7)  # repeated
    hist.add(_obs(0.2, np.eye(4), value=9))  # a 5 Hz runtime: no observation 50 ms before
    with caplog.at_level(logging.WARNING):
        assemble_observation(spec, hist, 0.2, np.eye(4), "cam")
    assert "observation history has a gap" in caplog.text
    with pytest.raises(ConfigError, match="older than the last one"):
        hist.add(_obs(0.1, np.eye(4)))


def test_missing_camera_is_named():
    spec = fixture_spec()
    hist = ObservationHistory(keep_s=1.0, tolerance_s=DT / 2)
    hist.add(Observation(0.0, np.eye(4), 0.04, {}))
    with pytest.raises(ConfigError, match=r"has no camera 'cam' \(it has \[\]\)"):
        assemble_observation(spec, hist, 0.0, np.eye(4), "cam")


@given(st.lists(st.floats(0.0, 0.1), min_size=1, max_size=20), st.floats(0.0, 0.02))
def test_squeezed_widths_keep_the_open_gripper_open_and_squeeze_what_closes(widths, offset):
    open_width = 0.085
    w = np.array(widths)
    out = squeezed_widths(w, offset, open_width)
    assert np.all(out >= 0.0) and np.all(out <= w + 1e-12)
    assert np.all(np.diff(out[np.argsort(w)]) >= -1e-12), "a wider prediction is never commanded narrower"
    np.testing.assert_allclose(out[w >= open_width], w[w >= open_width])
    closed = w <= open_width - offset
    np.testing.assert_allclose(out[closed], np.maximum(w[closed] - offset, 0.0))
    np.testing.assert_array_equal(squeezed_widths(w, 0.0, open_width), w)


def test_decoded_widths_are_squeezed():
    a = np.zeros((3, 10))
    a[:, 3], a[:, 7] = 1.0, 1.0  # identity rotations (rot6d rows)
    a[:, 9] = [0.085, 0.07, 0.06]
    traj = decode_actions(a, np.eye(4), 0.0, 0.1, width_offset=0.01, open_width=0.085)
    np.testing.assert_allclose(traj.gripper, [0.085, 0.06, 0.05])
