"""UMI-layout datasets and training: samples agree with inference inputs, checkpoints load."""

from __future__ import annotations

import numpy as np
import pytest
import torch
import zarr

from core import geometry as geo
from core.errors import CheckpointError, ConfigError
from core.values import CameraFrame, Observation
from policies.umi_diffusion.action import decode_poses
from policies.umi_diffusion.config import UmiDiffusionOptions
from policies.umi_diffusion.dataset import DATA_KEYS, make_sample, open_dataset, write_episodes
from policies.umi_diffusion.fixtures import fixture_spec
from policies.umi_diffusion.model import UmiDiffusionModel
from policies.umi_diffusion.observation import ObservationHistory, assemble_observation
from policies.umi_diffusion.policy import UmiDiffusionPolicy
from policies.umi_diffusion.train import ROTATION_MIN_SPAN, ema_update, fit_normalizer, train_policy

FPS = 59.94


def _episodes(n_episodes=2, n=30, seed=0):
    rng = np.random.default_rng(seed)
    out = []
    for e in range(n_episodes):
        t = np.arange(n) / FPS
        p = np.stack([0.4 + 0.2 * t, 0.05 * np.sin(3 * t + e), 0.3 - 0.1 * t], -1)
        R = geo.rotvec_to_matrix(np.stack([0.2 * t, 0.5 * t, 0.1 * e + 0 * t], -1))
        img = np.zeros((n, 224, 224, 3), np.uint8)
        img[..., 0] = (np.arange(n) * 7 % 256)[:, None, None]
        img[..., 1] = rng.integers(0, 256)
        out.append({"camera0_rgb": img, "T_task_tcp": geo.make_transform(R, p), "gripper_width": 0.08 - 0.05 * t})
    return out


@pytest.fixture(scope="module")
def dataset_path(tmp_path_factory):
    return write_episodes(tmp_path_factory.mktemp("ds") / "demo.zarr.zip", _episodes())


def test_dataset_layout_is_umis(dataset_path):
    store = zarr.ZipStore(str(dataset_path), mode="r")
    root = zarr.open_group(store=store, mode="r")
    assert list(root["meta/episode_ends"][:]) == [30, 60]
    for key in DATA_KEYS:
        assert root[f"data/{key}"].shape[0] == 60
    assert root["data/camera0_rgb"].shape == (60, 224, 224, 3) and root["data/camera0_rgb"].dtype == np.uint8
    assert root["data/robot0_eef_rot_axis_angle"].shape == (60, 3)
    np.testing.assert_allclose(root["data/robot0_demo_start_pose"][30], root["data/robot0_demo_start_pose"][59])
    store.close()
    ds = open_dataset(dataset_path)
    np.testing.assert_allclose(ds.T_task_tcp[:30], _episodes()[0]["T_task_tcp"], atol=1e-6)


def test_missing_array_is_named(tmp_path):
    root = zarr.open_group(str(tmp_path / "bad.zarr"), mode="w")
    root.create_group("meta").array("episode_ends", np.array([3]))
    with pytest.raises(CheckpointError, match="lacks data/camera0_rgb"):
        open_dataset(tmp_path / "bad.zarr")


def test_training_samples_equal_what_the_policy_sees_at_inference(dataset_path):
    """Replaying a demo through the runtime's observation path reproduces the training inputs."""
    ds = open_dataset(dataset_path)
    spec = fixture_spec()
    bounds = ds.episode_bounds()
    hist = ObservationHistory(keep_s=1.0, tolerance_s=0.5 * 3 / FPS)
    i = 40  # frame 10 of the second episode
    for j in range(30, i + 1):
        frame = CameraFrame(j / FPS, "cam", ds.images[j])
        hist.add(Observation(j / FPS, ds.T_task_tcp[j], ds.gripper_width[j], {"cam": frame}))
    live = assemble_observation(spec, hist, i / FPS, ds.T_task_tcp[30], "cam")
    train_obs, actions = make_sample(ds, spec, i, bounds)
    assert live.keys() == train_obs.keys()
    for k in live:
        np.testing.assert_allclose(live[k], train_obs[k], atol=1e-6, err_msg=k)
    T, widths = decode_poses(actions.astype(np.float64), ds.T_task_tcp[i])
    idx = np.minimum(i + 3 * np.arange(16), 59)  # clamped at the episode end
    np.testing.assert_allclose(T, ds.T_task_tcp[idx], atol=1e-5)
    np.testing.assert_allclose(widths, ds.gripper_width[idx], atol=1e-6)


def test_normalizer_fit_maps_positions_to_minus_one_one(dataset_path):
    ds = open_dataset(dataset_path)
    spec = fixture_spec()
    samples = [make_sample(ds, spec, i, ds.episode_bounds()) for i in range(len(ds))]
    model = UmiDiffusionModel(spec)
    fit_normalizer(model, samples)
    pos = torch.from_numpy(np.concatenate([o["robot0_eef_pos"] for o, _ in samples]))
    n = model.normalizer.field("robot0_eef_pos").normalize(pos)
    assert n.min().item() == pytest.approx(-1.0, abs=1e-5) and n.max().item() == pytest.approx(1.0, abs=1e-5)
    # rotations (default "range"): inside [-1, 1], no dimension stretched beyond 2 / min span
    act = model.normalizer.field("action")
    actions = torch.from_numpy(np.concatenate([a for _, a in samples]))
    rot = act.normalize(actions)[:, 3:9]
    assert rot.abs().max().item() <= 1.0 + 1e-5
    assert act.scale[3:9].max().item() <= 2.0 / ROTATION_MIN_SPAN + 1e-3
    obs_rot = torch.from_numpy(np.concatenate([o["robot0_eef_rot_axis_angle"] for o, _ in samples]))
    assert model.normalizer.field("robot0_eef_rot_axis_angle").normalize(obs_rot).abs().max().item() <= 1.0 + 1e-5


def test_normalizer_fit_can_leave_rotations_as_umi_does(dataset_path):
    ds = open_dataset(dataset_path)
    spec = fixture_spec()
    samples = [make_sample(ds, spec, i, ds.episode_bounds()) for i in range(len(ds))]
    model = UmiDiffusionModel(spec)
    fit_normalizer(model, samples, rotation_normalizer="identity")
    act = model.normalizer.field("action")
    torch.testing.assert_close(act.scale[3:9], torch.ones(6))  # rot6d: identity
    torch.testing.assert_close(act.offset[3:9], torch.zeros(6))
    torch.testing.assert_close(model.normalizer.field("robot0_eef_rot_axis_angle").scale, torch.ones(6))
    with pytest.raises(ConfigError, match="rotation_normalizer"):
        fit_normalizer(model, samples, rotation_normalizer="zscore")


def test_ema_follows_umis_decay_schedule():
    a, b = torch.nn.Linear(2, 2), torch.nn.Linear(2, 2)
    with torch.no_grad():
        a.weight.fill_(0.0)
        b.weight.fill_(1.0)
    assert ema_update(a, b, 0) == 0.0  # step 0: copy
    torch.testing.assert_close(a.weight, torch.ones(2, 2))
    assert ema_update(a, b, 99) == pytest.approx(1 - 100**-0.75)


def test_train_writes_a_umi_checkpoint_the_policy_runs(dataset_path, tmp_path):
    out = tmp_path / "trained.ckpt"
    result = train_policy(dataset_path, out, steps=4, batch_size=2, log=None)
    assert len(result.losses) == 4 and all(np.isfinite(result.losses))
    policy = UmiDiffusionPolicy(UmiDiffusionOptions(checkpoint=out, augmentation="deterministic"))
    assert policy.spec.weights == "ema_model"
    ds = open_dataset(dataset_path)
    obs = Observation(0.0, ds.T_task_tcp[0], float(ds.gripper_width[0]),
                      {"wrist_camera": CameraFrame(0.0, "wrist_camera", ds.images[0])})  # fmt: skip
    traj = policy.predict(obs)
    assert len(traj) == 16 and np.all(np.isfinite(traj.positions))


def test_train_saves_along_the_way_and_atomically(dataset_path, tmp_path):
    out = tmp_path / "periodic.ckpt"
    lines: list[str] = []
    train_policy(dataset_path, out, steps=5, batch_size=2, save_every=2, log=lines.append, log_every=100)
    assert [line for line in lines if line.startswith("saved")] == [f"saved {out} at step 2", f"saved {out} at step 4"]
    assert out.exists() and not list(tmp_path.glob("*.partial"))
    UmiDiffusionPolicy(UmiDiffusionOptions(checkpoint=out, augmentation="deterministic"))
    with pytest.raises(ConfigError, match="save_every"):
        train_policy(dataset_path, tmp_path / "x.ckpt", steps=2, save_every=0, log=None)


def test_observation_horizons_are_configurable_and_checked(dataset_path, tmp_path):
    out = tmp_path / "h1.ckpt"
    train_policy(dataset_path, out, steps=1, batch_size=2, image_obs_horizon=1, low_dim_obs_horizon=1, log=None)
    policy = UmiDiffusionPolicy(UmiDiffusionOptions(checkpoint=out, augmentation="deterministic"))
    assert {k.horizon for k in (*policy.spec.rgb_keys, *policy.spec.low_dim_keys)} == {1}
    ds = open_dataset(dataset_path)
    obs = Observation(0.0, ds.T_task_tcp[0], float(ds.gripper_width[0]),
                      {"wrist_camera": CameraFrame(0.0, "wrist_camera", ds.images[0])})  # fmt: skip
    assert np.all(np.isfinite(policy.predict(obs).positions))
    with pytest.raises(ConfigError, match="horizons must be >= 1"):
        train_policy(dataset_path, tmp_path / "x.ckpt", steps=1, low_dim_obs_horizon=0, log=None)


def test_a_condition_mlp_trains_loads_and_must_match_to_fine_tune(dataset_path, tmp_path):
    out = tmp_path / "mlp.ckpt"
    train_policy(dataset_path, out, steps=2, batch_size=2, condition_mlp_dim=8, log=None)
    policy = UmiDiffusionPolicy(UmiDiffusionOptions(checkpoint=out, augmentation="deterministic"))
    assert policy.spec.unet.global_cond_mlp_dim == 8
    assert policy.model.model.global_cond_encoder is not None
    ds = open_dataset(dataset_path)
    obs = Observation(0.0, ds.T_task_tcp[0], float(ds.gripper_width[0]),
                      {"wrist_camera": CameraFrame(0.0, "wrist_camera", ds.images[0])})  # fmt: skip
    assert np.all(np.isfinite(policy.predict(obs).positions))
    # fine-tuning keeps the architecture: a different width is named with its option
    with pytest.raises(ConfigError, match="--condition-mlp-dim"):
        train_policy(dataset_path, tmp_path / "ft.ckpt", steps=1, batch_size=2, init_from=out, log=None)
    train_policy(dataset_path, tmp_path / "ft.ckpt", steps=1, batch_size=2, init_from=out, condition_mlp_dim=8,
                 log=None)  # fmt: skip
    with pytest.raises(ConfigError, match="condition_mlp_dim must be >= 0"):
        train_policy(dataset_path, tmp_path / "x.ckpt", steps=1, condition_mlp_dim=-4, log=None)
