"""The expert's commanded poses: recorded by ``collect``, stored beside UMI's arrays, used as actions."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
import zarr

from core import geometry as geo
from core.errors import CheckpointError, ConfigError
from core.interfaces.policy import ObservationSpec, TrajectoryPolicy
from core.trajectory import Trajectory
from core.values import Observation
from policies.umi_diffusion.action import decode_poses
from policies.umi_diffusion.dataset import (
    COMMAND_KEYS,
    DatasetWriter,
    concatenate,
    make_sample,
    open_dataset,
    open_datasets,
    write_episodes,
)
from policies.umi_diffusion.expert_commands import CommandRecorder, ShadowedPolicy
from policies.umi_diffusion.fixtures import fixture_spec
from policies.umi_diffusion.train import train_policy

FPS = 59.94


def _episode(n=40, offset=0.0, commanded=True):
    t = np.arange(n) / FPS
    p = np.stack([0.3 + 0.2 * t, 0.05 * np.sin(3 * t), 0.2 - 0.1 * t], -1) + offset
    R = geo.rotvec_to_matrix(np.stack([0.2 * t, 0.4 * t, 0 * t], -1))
    ep = {"camera0_rgb": np.full((n, 32, 32, 3), 90, np.uint8), "T_task_tcp": geo.make_transform(R, p),
          "gripper_width": 0.08 - 0.04 * t}  # fmt: skip
    if commanded:  # the command leads the measured pose by 2 cm in x and squeezes 1 cm tighter
        ep["commanded_T_task_tcp"] = geo.make_transform(R, p + [0.02, 0.0, 0.0])
        ep["commanded_gripper_width"] = ep["gripper_width"] - 0.01
    return ep


def test_commands_round_trip_and_become_the_actions(tmp_path):
    path = write_episodes(tmp_path / "cmd.zarr", [_episode(), _episode(offset=0.1)])
    root = zarr.open_group(str(path), mode="r")
    assert set(COMMAND_KEYS) <= set(root["data"].array_keys())
    assert root["data/commanded_eef_pos"].shape == (80, 3) and root["data/commanded_gripper_width"].shape == (80, 1)
    ds = open_dataset(path)
    np.testing.assert_allclose(ds.commanded_T_task_tcp[40:], _episode(offset=0.1)["commanded_T_task_tcp"], atol=1e-6)
    spec, bounds = fixture_spec(), ds.episode_bounds()
    i = 50
    _, actions = make_sample(ds, spec, i, bounds, images=False)
    T, widths = decode_poses(actions.astype(np.float64), ds.T_task_tcp[i])
    idx = np.clip(i + spec.action_down_sample_steps * np.arange(spec.action_horizon), 40, 79)
    np.testing.assert_allclose(T[:, :3, 3], ds.commanded_T_task_tcp[idx, :3, 3], atol=1e-5)
    np.testing.assert_allclose(widths, ds.gripper_width[idx] - 0.01, atol=1e-6)
    # without them (UMI's actions) the chunk starts at the measured pose
    _, umi = make_sample(replace(ds, commanded_T_task_tcp=None, commanded_gripper_width=None), spec, i, bounds, images=False)
    T_umi, _ = decode_poses(umi.astype(np.float64), ds.T_task_tcp[i])
    np.testing.assert_allclose(T_umi[0], ds.T_task_tcp[i], atol=1e-5)


def test_half_labelled_data_is_refused(tmp_path):
    with pytest.raises(ValueError, match="every episode"):
        write_episodes(tmp_path / "mixed.zarr", [_episode(), _episode(commanded=False)])
    path = write_episodes(tmp_path / "cmd.zarr", [_episode()])
    root = zarr.open_group(str(path), mode="r+")
    del root["data/commanded_gripper_width"]
    with pytest.raises(CheckpointError, match="lacks data/commanded_gripper_width"):
        open_dataset(path)


def test_concatenation_offsets_episodes_and_drops_commands_unless_all_have_them(tmp_path):
    a = open_dataset(write_episodes(tmp_path / "a.zarr", [_episode(), _episode(n=30)]))
    b = open_dataset(write_episodes(tmp_path / "b.zarr", [_episode(n=20, offset=0.1)]))
    c = open_dataset(write_episodes(tmp_path / "c.zarr", [_episode(n=10, commanded=False)]))
    ab = concatenate([a, b])
    assert list(ab.episode_ends) == [40, 70, 90] and len(ab) == 90
    np.testing.assert_allclose(ab.T_task_tcp[70:], b.T_task_tcp)
    np.testing.assert_allclose(ab.commanded_T_task_tcp[70:], b.commanded_T_task_tcp)
    assert list(ab.episode_bounds()[75]) == [70, 90]
    abc = concatenate([a, b, c])
    assert abc.commanded_T_task_tcp is None and list(abc.episode_ends) == [40, 70, 90, 100]


def _three_datasets(tmp_path, seed: int) -> list:
    """Datasets of 25, 7 and 13 frames with random images: 45 frames, boundaries at 25 and 32."""
    rng = np.random.default_rng(seed)
    paths = []
    for name, n in (("a", 25), ("b", 7), ("c", 13)):
        ep = _episode(n=n, offset=0.01 * n)
        ep["camera0_rgb"] = rng.integers(0, 256, ep["camera0_rgb"].shape, dtype=np.uint8)
        paths.append(write_episodes(tmp_path / f"{name}.zarr", [ep]))
    return paths


def test_open_datasets_equals_concatenating_the_loaded_ones(tmp_path, monkeypatch):
    paths = _three_datasets(tmp_path, seed=0)
    # frames are copied in slices smaller than a dataset, so the slice bookkeeping is exercised
    monkeypatch.setattr("policies.umi_diffusion.dataset.IMAGE_READ_FRAMES", 4)
    one = open_datasets(paths)
    want = concatenate([open_dataset(p) for p in paths])
    assert list(one.episode_ends) == list(want.episode_ends) == [25, 32, 45]
    np.testing.assert_array_equal(one.images, want.images)
    np.testing.assert_array_equal(one.T_task_tcp, want.T_task_tcp)
    np.testing.assert_array_equal(one.commanded_T_task_tcp, want.commanded_T_task_tcp)
    assert open_datasets(paths, images=False).images.shape == (45, 0, 0, 3)
    ep = _episode(n=5)
    ep["camera0_rgb"] = np.zeros((5, 16, 16, 3), np.uint8)
    other = write_episodes(tmp_path / "other.zarr", [ep])
    with pytest.raises(CheckpointError, match="different image shapes"):
        open_datasets([paths[0], other])
    with pytest.raises(CheckpointError, match="does not exist"):
        open_datasets([paths[0], tmp_path / "missing.zarr"])


def test_frames_left_on_disk_read_as_the_loaded_ones(tmp_path):
    paths = _three_datasets(tmp_path, seed=1)
    want = open_datasets(paths)
    disk = open_datasets(paths, images="disk")
    frames = disk.images
    assert not isinstance(frames, np.ndarray) and frames.shape == want.images.shape and len(frames) == 45
    assert frames.dtype == np.uint8
    np.testing.assert_array_equal(disk.T_task_tcp, want.T_task_tcp)
    for index in (0, 24, 25, 31, 32, 44, -1, -45):
        np.testing.assert_array_equal(frames[index], want.images[index])
    for sl in (slice(0, 45), slice(20, 35), slice(25, 32), slice(30, 30), slice(40, None), slice(3, 44, 5)):
        np.testing.assert_array_equal(frames[sl], want.images[sl])
    picks = np.array([44, 0, 26, 26, 31])
    np.testing.assert_array_equal(frames[picks], want.images[picks])
    np.testing.assert_array_equal(np.asarray(frames), want.images)
    with pytest.raises(IndexError, match="frame 45 out of range for 45 frames"):
        frames[45]
    with pytest.raises(TypeError, match="1-D integer array"):
        frames[np.array([0.5])]
    ep = _episode(n=5)
    ep["camera0_rgb"] = np.zeros((5, 16, 16, 3), np.uint8)
    other = write_episodes(tmp_path / "other.zarr", [ep])
    with pytest.raises(CheckpointError, match="different image shapes"):
        open_datasets([paths[0], other], images="disk")
    frames.close()


class _Expert(TrajectoryPolicy):
    observation_spec = ObservationSpec(privileged=True)

    def __init__(self):
        self.calls = 0
        self.x = 0.0  # where its next trajectory starts [m]

    def predict(self, obs):
        self.calls += 1
        times = obs.t + np.array([0.0, 1.0])
        positions = np.array([[self.x, 0, 0], [self.x + 1.0, 0, 0]])
        return Trajectory(times, positions, np.tile([1.0, 0, 0, 0], (2, 1)), np.array([0.08, 0.0]))


class _Learner(TrajectoryPolicy):
    observation_spec = ObservationSpec(cameras={"wrist_camera": (32, 32)})

    def predict(self, obs):
        return Trajectory.hold(obs.t, np.eye(4), 0.05)


def test_command_recorder_samples_the_last_trajectory_and_the_shadow_returns_the_learners():
    expert = CommandRecorder(_Expert())
    with pytest.raises(RuntimeError, match="after the first prediction"):
        expert.command(0.0)
    shadow = ShadowedPolicy(_Learner(), expert)
    assert shadow.observation_spec == ObservationSpec(cameras={"wrist_camera": (32, 32)}, privileged=True)
    traj = shadow.predict(Observation(2.0, np.eye(4), 0.05))
    assert expert.inner.calls == 1 and np.allclose(traj.gripper, 0.05)
    T, w = expert.command(2.25)
    np.testing.assert_allclose(T[:3, 3], [0.25, 0, 0])
    assert w == pytest.approx(0.06)
    T, w = expert.command(5.0)  # past its end: the last command holds
    np.testing.assert_allclose(T[:3, 3], [1.0, 0, 0])
    assert w == pytest.approx(0.0)


def test_the_expert_takes_over_while_the_learner_strays_and_hands_back_with_hysteresis():
    expert = CommandRecorder(_Expert())
    shadow = ShadowedPolicy(_Learner(), expert, takeover_m=0.03, takeover_rad=0.3)
    drivers = []
    for k, x in enumerate([0.0, 0.05, 0.02, 0.01, 0.0]):  # the expert's command this far from the learner
        expert.inner.x = x
        traj = shadow.predict(Observation(0.2 * k, np.eye(4), 0.05))
        drivers.append("expert" if traj.gripper[0] == pytest.approx(0.08) else "learner")
    assert drivers == ["learner", "expert", "expert", "learner", "learner"]
    assert shadow.expert_share == pytest.approx(2 / 5)
    expert.inner.x = 0.0
    turned = geo.make_transform(geo.rotvec_to_matrix(np.array([0.0, 0.0, 0.4])), np.zeros(3))
    assert shadow.predict(Observation(2.0, turned, 0.05)).gripper[0] == pytest.approx(0.08)  # 0.4 rad off
    shadow.reset(0)
    assert shadow.expert_share == 0.0 and not shadow.expert_driving
    with pytest.raises(ConfigError, match="takeover"):
        ShadowedPolicy(_Learner(), expert, takeover_m=0.0)


def test_encoder_from_needs_no_pretraining_and_a_fitting_checkpoint(tmp_path):
    data = write_episodes(tmp_path / "d.zarr", [_episode(), _episode(offset=0.05)])
    with pytest.raises(ConfigError, match="encoder_pretrain_steps to 0"):
        train_policy(data, tmp_path / "x.ckpt", steps=1, encoder_from="policies/umi_diffusion/assets/cup_compact.ckpt",
                     encoder_pretrain_steps=5, log=None)  # fmt: skip
    with pytest.raises(ConfigError, match="does not fit this policy"):
        train_policy(data, tmp_path / "x.ckpt", steps=1, size="tiny",
                     encoder_from="policies/umi_diffusion/assets/cup_compact.ckpt", log=None)  # fmt: skip


@pytest.mark.parametrize("name", ["stream.zarr", "stream.zarr.zip"])
def test_the_writer_appends_episodes_and_a_directory_is_readable_after_each(tmp_path, name):
    """What ``collect`` relies on: one episode in memory at a time; an interrupted directory
    dataset holds every episode appended so far; a zip store is packed on close."""
    path = tmp_path / name
    episodes = [_episode(n=40), _episode(n=25, offset=0.1), _episode(n=31, offset=0.2)]
    with DatasetWriter(path) as writer:
        for k, ep in enumerate(episodes):
            writer.append(ep)
            if not writer.zipped:
                partial = open_dataset(path)
                assert partial.episode_ends.tolist() == np.cumsum([len(e["gripper_width"]) for e in episodes[: k + 1]]).tolist()
        with pytest.raises(ValueError, match="every episode"):
            writer.append(_episode(commanded=False))
    assert writer.frames == 96 and len(writer) == 3
    ds = open_dataset(path)
    assert ds.episode_ends.tolist() == [40, 65, 96]
    np.testing.assert_allclose(ds.commanded_T_task_tcp[40:65], episodes[1]["commanded_T_task_tcp"], atol=1e-6)
    np.testing.assert_allclose(ds.T_task_start[65], episodes[2]["T_task_tcp"][0], atol=1e-6)
    assert not list(tmp_path.glob("*.partial"))
