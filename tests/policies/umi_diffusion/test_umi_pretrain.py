"""Encoder pre-training on demonstration key poses, and training on a frozen encoder's features."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from core import geometry as geo
from core.cli import main as cli_main
from core.errors import CheckpointError, ConfigError
from policies.umi_diffusion.augment import ImageTransform
from policies.umi_diffusion.checkpoint import load_torch_zip, read_checkpoint
from policies.umi_diffusion.config import UmiDiffusionOptions
from policies.umi_diffusion.convert import slim
from policies.umi_diffusion.dataset import UmiDataset, concatenate, make_sample, open_dataset, write_episodes
from policies.umi_diffusion.fixtures import fixture_spec
from policies.umi_diffusion.model import UmiDiffusionModel
from policies.umi_diffusion.policy import UmiDiffusionPolicy
from policies.umi_diffusion.pretrain import (
    CachedSamples,
    cached_features,
    episode_key_poses,
    key_frames,
    parse_objects,
    pretrain_encoder,
    pretrain_targets,
    standardise_features,
)
from policies.umi_diffusion.train import fit_normalizer, train_policy

IMAGE = 32
OPEN, CLOSED = 0.085, 0.06


def _widths(n: int, close: int, reopen: int) -> np.ndarray:
    w = np.full(n, OPEN)
    w[close:reopen] = CLOSED
    return w


def _episodes(n_episodes: int = 2, n: int = 40, seed: int = 0) -> list[dict[str, np.ndarray]]:
    rng = np.random.default_rng(seed)
    out = []
    for e in range(n_episodes):
        t = np.arange(n) / 59.94
        p = np.stack([0.3 + 0.3 * t, 0.1 * np.sin(4 * t + e), 0.25 - 0.2 * t], -1)
        R = geo.rotvec_to_matrix(np.stack([np.pi + 0 * t, 0.3 * t, 0.2 * e + 0 * t], -1))
        img = rng.integers(0, 256, (n, IMAGE, IMAGE, 3), dtype=np.uint8)
        cup = geo.make_transform(geo.rotvec_to_matrix(np.stack([0 * t, 0 * t, 0.5 + e - t], -1)),
                                 np.stack([0.4 + 0 * t, 0.05 * e + 0.1 * t, 0.01 * t], -1))  # fmt: skip
        saucer = geo.make_transform(np.eye(3), np.array([0.5, -0.1 * e, 0.0]))[None].repeat(n, 0)
        out.append({"camera0_rgb": img, "T_task_tcp": geo.make_transform(R, p),
                    "gripper_width": _widths(n, 10 + 5 * e, 30),
                    "object_poses": {"cup_pose": cup, "saucer_pose": saucer}})  # fmt: skip
    return out


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    path = write_episodes(tmp_path_factory.mktemp("ds") / "keys.zarr", _episodes())
    return path, open_dataset(path)


def _model(ds: UmiDataset) -> UmiDiffusionModel:
    torch.manual_seed(0)
    spec = fixture_spec("small", image_size=IMAGE)
    model = UmiDiffusionModel(spec, ImageTransform(spec.augment, "umi", torch.Generator().manual_seed(1)))
    bounds = ds.episode_bounds()
    fit_normalizer(model, [make_sample(ds, spec, i, bounds) for i in range(len(ds))])
    return model


def test_key_frames_are_the_first_close_and_the_next_reopen():
    assert key_frames(_widths(50, 12, 31)) == (12, 31)
    assert key_frames(_widths(50, 12, 50)) == (12, 49), "never reopens: the last frame"
    assert key_frames(np.full(20, OPEN)) == (19, 19), "never closes: the last frame"
    # a slow close crosses the half-way width once
    assert key_frames(np.linspace(OPEN, CLOSED, 11)) == (6, 10)


def test_key_poses_belong_to_each_frames_own_episode(dataset):
    _, ds = dataset
    poses = episode_key_poses(ds)
    np.testing.assert_allclose(poses[0, 0], ds.T_task_tcp[10])
    np.testing.assert_allclose(poses[39, 1], ds.T_task_tcp[30])
    np.testing.assert_allclose(poses[40, 0], ds.T_task_tcp[40 + 15])
    np.testing.assert_allclose(poses[79, 1], ds.T_task_tcp[40 + 30])


@settings(max_examples=30, deadline=None)
@given(i=st.integers(0, 79))
def test_targets_are_key_positions_in_the_tcp_frame(dataset, i):
    """Mapping a target back through the frame's TCP pose gives the task-frame key position."""
    _, ds = dataset
    poses = episode_key_poses(ds)
    actions = make_sample(ds, fixture_spec("small", image_size=IMAGE), i, ds.episode_bounds(), images=False)[1][None]
    y = pretrain_targets(ds, np.array([i]), poses, actions)[0]
    T = ds.T_task_tcp[i]
    for k in range(2):
        np.testing.assert_allclose(T[:3, :3] @ y[3 * k : 3 * k + 3] + T[:3, 3], poses[i, k, :3, 3], atol=1e-9)
    np.testing.assert_allclose(y[6:], actions[0, :, :3].reshape(-1))


@settings(max_examples=30, deadline=None)
@given(i=st.integers(0, 79))
def test_rotation_targets_are_key_rotations_in_the_tcp_frame(dataset, i):
    """With ``rotations``: key positions, then the key rotations (rot6d) that turn the frame's
    TCP into the key pose's, then every action step's position and rot6d."""
    _, ds = dataset
    poses = episode_key_poses(ds)
    actions = make_sample(ds, fixture_spec("small", image_size=IMAGE), i, ds.episode_bounds(), images=False)[1][None]
    y = pretrain_targets(ds, np.array([i]), poses, actions, rotations=True)[0]
    T = ds.T_task_tcp[i]
    np.testing.assert_allclose(y[:6], pretrain_targets(ds, np.array([i]), poses, actions)[0, :6])
    for k in range(2):
        R_rel = geo.rot6d_to_matrix(y[6 + 6 * k : 12 + 6 * k])
        np.testing.assert_allclose(T[:3, :3] @ R_rel, poses[i, k, :3, :3], atol=1e-9)
    np.testing.assert_allclose(y[18:], actions[0, :, :9].reshape(-1))


def test_object_poses_round_trip_and_concatenate(dataset):
    path, ds = dataset
    episodes = _episodes()
    for name in ("cup_pose", "saucer_pose"):
        want = np.concatenate([ep["object_poses"][name] for ep in episodes])
        np.testing.assert_allclose(ds.object_poses[name], want, atol=1e-6)  # float32 on disk
    both = concatenate([ds, open_dataset(path)])
    assert both.object_poses["cup_pose"].shape == (160, 4, 4)
    np.testing.assert_array_equal(both.object_poses["cup_pose"][80:], ds.object_poses["cup_pose"])


def test_a_dataset_without_object_poses_names_what_it_has(tmp_path):
    plain = [{k: v for k, v in ep.items() if k != "object_poses"} for ep in _episodes()]
    ds = open_dataset(write_episodes(tmp_path / "plain.zarr", plain))
    assert ds.object_poses is None
    model = _model(ds)
    with pytest.raises(ConfigError, match=r"no object pose 'cup_pose' \(it has: none\)"):
        pretrain_encoder(model, ds, steps=1, batch_size=4, rng=np.random.default_rng(0), device=torch.device("cpu"),
                         objects=parse_objects("cup_pose"))  # fmt: skip
    with pytest.raises(ConfigError, match="set encoder_pretrain_steps too"):
        train_policy(tmp_path / "plain.zarr", tmp_path / "unused.ckpt", steps=1, encoder_pretrain_objects="cup_pose",
                     log=None)  # fmt: skip
    with pytest.raises(ValueError, match="same object poses"):
        write_episodes(tmp_path / "mixed.zarr", [_episodes()[0], plain[1]])


def test_parse_objects():
    assert parse_objects("cup_pose, saucer_pose:position") == (("cup_pose", True), ("saucer_pose", False))
    assert parse_objects(None) == parse_objects("") == ()
    with pytest.raises(ConfigError, match="can only be 'position'"):
        parse_objects("cup_pose:yaw")


@settings(max_examples=30, deadline=None)
@given(i=st.integers(0, 79))
def test_object_targets_are_object_poses_in_the_tcp_frame(dataset, i):
    """Objects follow the key and action targets: the cup's position and rot6d, then the
    saucer's position only; mapped back through the frame's TCP pose they are the task-frame poses."""
    _, ds = dataset
    poses = episode_key_poses(ds)
    actions = make_sample(ds, fixture_spec("small", image_size=IMAGE), i, ds.episode_bounds(), images=False)[1][None]
    plain = pretrain_targets(ds, np.array([i]), poses, actions)[0]
    y = pretrain_targets(ds, np.array([i]), poses, actions, objects=parse_objects("cup_pose,saucer_pose:position"))[0]
    assert len(y) == len(plain) + 9 + 3
    np.testing.assert_array_equal(y[: len(plain)], plain)
    T = ds.T_task_tcp[i]
    cup, saucer = ds.object_poses["cup_pose"][i], ds.object_poses["saucer_pose"][i]
    n = len(plain)
    np.testing.assert_allclose(T[:3, :3] @ y[n : n + 3] + T[:3, 3], cup[:3, 3], atol=1e-9)
    np.testing.assert_allclose(T[:3, :3] @ geo.rot6d_to_matrix(y[n + 3 : n + 9]), cup[:3, :3], atol=1e-9)
    np.testing.assert_allclose(T[:3, :3] @ y[n + 9 :] + T[:3, 3], saucer[:3, 3], atol=1e-9)


def test_cached_condition_equals_the_policys_own_encoding(dataset):
    """The frozen-encoder batches give the global condition the deployed policy computes."""
    _, ds = dataset
    model = _model(ds).eval()
    features = standardise_features(model, cached_features(model, ds, torch.device("cpu"), log=None))
    f = features["camera0_rgb"]
    torch.testing.assert_close(f.mean(0), torch.zeros(f.shape[1]), atol=1e-4, rtol=0)
    torch.testing.assert_close(f.std(0), torch.ones(f.shape[1]), atol=1e-3, rtol=0)
    cache = CachedSamples(model, ds, features, log=None)
    idx = np.array([0, 1, 7, 39, 40, 41, 79])
    cond, actions = cache.batch(idx, torch.device("cpu"))
    bounds = ds.episode_bounds()
    samples = [make_sample(ds, model.spec, int(i), bounds) for i in idx]
    obs = {k: torch.from_numpy(np.stack([s[0][k] for s in samples])) for k in samples[0][0]}
    model.obs_encoder.transform = ImageTransform(model.spec.augment, "deterministic")
    with torch.no_grad():
        torch.testing.assert_close(cond, model.encode(obs), rtol=1e-5, atol=1e-5)
    torch.testing.assert_close(actions, torch.from_numpy(np.stack([s[1] for s in samples])))


@pytest.mark.parametrize(("rotations", "objects"), [(False, ""), (True, ""), (False, "cup_pose,saucer_pose:position")])
def test_pretraining_fits_the_key_poses(dataset, rotations, objects):
    _, ds = dataset
    model = _model(ds)
    losses = pretrain_encoder(model, ds, steps=60, batch_size=16, rng=np.random.default_rng(0),
                              device=torch.device("cpu"), log=None, rotations=rotations,
                              objects=parse_objects(objects))  # fmt: skip
    assert np.mean(losses[-10:]) < 0.5 * np.mean(losses[:10])
    with pytest.raises(ConfigError, match="at least one step"):
        pretrain_encoder(model, ds, steps=0, batch_size=4, rng=np.random.default_rng(0), device=torch.device("cpu"))


def test_deterministic_pretraining_sees_centre_crops_and_restores_the_training_transform(dataset):
    _, ds = dataset
    model = _model(ds)
    training = model.obs_encoder.transform
    seen = []
    forward = model.obs_encoder.forward

    def spy(*args, **kwargs):
        seen.append(model.obs_encoder.transform.mode if model.obs_encoder.transform else None)
        return forward(*args, **kwargs)

    model.obs_encoder.forward = spy
    pretrain_encoder(model, ds, steps=2, batch_size=4, rng=np.random.default_rng(0), device=torch.device("cpu"),
                     log=None, augmentation="deterministic")  # fmt: skip
    assert seen and set(seen) == {"deterministic"}
    assert model.obs_encoder.transform is training
    with pytest.raises(ConfigError, match="augmentation must be one of"):
        pretrain_encoder(model, ds, steps=1, batch_size=4, rng=np.random.default_rng(0), device=torch.device("cpu"),
                         augmentation="flip")  # fmt: skip


def test_training_on_a_frozen_encoder_keeps_it_and_writes_a_runnable_checkpoint(dataset, tmp_path):
    path, ds = dataset
    out = tmp_path / "pretrained.ckpt"
    lines: list[str] = []
    result = train_policy(path, out, steps=3, batch_size=8, size="small", encoder_pretrain_steps=2,
                          encoder_pretrain_batch_size=4, log=lines.append)  # fmt: skip
    assert any(line.startswith("cached camera0_rgb features of 80 frames") for line in lines)
    assert len(result.losses) == 3 and all(np.isfinite(result.losses))
    policy = UmiDiffusionPolicy(UmiDiffusionOptions(checkpoint=out, augmentation="deterministic"))
    assert policy.spec.encoder.feature_dim == 128
    weights = read_checkpoint(out).state_dicts
    encoder = {k: v for k, v in weights["model"].items() if k.startswith("obs_encoder.")}
    assert encoder and all(torch.equal(v, weights["ema_model"][k]) for k, v in encoder.items()), (
        "a frozen encoder is the same in the model and its EMA")
    std = encoder["obs_encoder.key_model_map.camera0_rgb.feature_std"]
    assert not torch.equal(std, torch.ones_like(std)), "the feature statistics are saved with the weights"
    # the checkpoint says what the U-Net saw, in UMI's keys and in its own, and "auto" runs that
    cfg = read_checkpoint(out).cfg
    assert cfg["policy"]["obs_encoder"]["frozen"] and cfg["training"]["freeze_encoder"]
    assert cfg["training"]["unet_image_transform"] == "deterministic"
    assert UmiDiffusionPolicy(UmiDiffusionOptions(checkpoint=out)).augmentation == "deterministic"


def test_end_to_end_training_records_no_image_transform_and_runs_umi_s(dataset, tmp_path):
    path, _ = dataset
    out = tmp_path / "end_to_end.ckpt"
    train_policy(path, out, steps=2, batch_size=4, size="small", log=None)
    cfg = read_checkpoint(out).cfg
    assert "unet_image_transform" not in cfg["training"] and not cfg["training"]["freeze_encoder"]
    assert UmiDiffusionPolicy(UmiDiffusionOptions(checkpoint=out)).augmentation == "umi"


def test_the_encoder_only_mode_runs_from_the_command_line(dataset, tmp_path, capsys):
    """``train-policy --steps 0`` pre-trains the encoder, writes it and says so (no U-Net loss)."""
    from core.cli import main

    path, _ = dataset
    out = tmp_path / "encoder.ckpt"
    argv = ["train-policy", str(path), str(out), "--size", "small", "--steps", "0", "--encoder-pretrain-steps", "2",
            "--encoder-pretrain-batch-size", "4"]  # fmt: skip
    assert main(argv) == 0
    assert out.is_file()
    last = capsys.readouterr().out.splitlines()[-1]
    assert last.startswith(f"wrote {out} after 0 steps") and last.endswith("the encoder only (--steps 0)")


def test_low_dim_noise_perturbs_only_the_low_dim_part(dataset):
    _, ds = dataset
    model = _model(ds).eval()
    features = cached_features(model, ds, torch.device("cpu"), log=None)
    cache = CachedSamples(model, ds, features, log=None)
    idx = np.arange(80)
    clean, _ = cache.batch(idx, torch.device("cpu"))
    noisy, _ = cache.batch(idx, torch.device("cpu"), low_dim_noise=0.2, generator=torch.Generator().manual_seed(0))
    image_dims = sum(k.horizon * model.spec.encoder.feature_dim for k in model.spec.rgb_keys)
    torch.testing.assert_close(noisy[:, :image_dims], clean[:, :image_dims])
    assert float((noisy[:, image_dims:] - clean[:, image_dims:]).std()) == pytest.approx(0.2, rel=0.1)
    with pytest.raises(ConfigError, match="low_dim_noise"):
        train_policy(dataset[0], "unused.ckpt", steps=1, low_dim_noise=-0.1, log=None)


def test_a_slim_checkpoint_runs_the_same_policy_at_a_quarter_of_the_size(dataset, tmp_path):
    """``slim``: only the EMA weights, parameters as float16; the policy's actions stay within
    float16 rounding of the full checkpoint's, and its encoder can seed another training."""
    path, ds = dataset
    full, slim = tmp_path / "full.ckpt", tmp_path / "slim.ckpt"
    for out, is_slim in ((full, False), (slim, True)):
        train_policy(path, out, steps=3, batch_size=8, size="small", encoder_pretrain_steps=2,
                     encoder_pretrain_batch_size=4, log=None, slim=is_slim)  # fmt: skip
    assert slim.stat().st_size < 0.3 * full.stat().st_size
    weights = read_checkpoint(slim).state_dicts
    assert list(weights) == ["ema_model"]
    sd = weights["ema_model"]
    assert sd["model.final_conv.1.weight"].dtype == torch.float16
    assert sd["obs_encoder.key_model_map.camera0_rgb.feature_std"].dtype == torch.float32, "buffers stay float32"
    bounds = ds.episode_bounds()
    actions = {}
    for out in (full, slim):
        policy = UmiDiffusionPolicy(UmiDiffusionOptions(checkpoint=out, augmentation="deterministic"))
        obs = make_sample(ds, policy.spec, 7, bounds)[0]
        batch = {k: torch.from_numpy(v[None]) for k, v in obs.items()}
        with torch.no_grad():
            actions[out] = policy.model.predict_action(batch, torch.Generator().manual_seed(0))[0]
    assert actions[full].dtype == actions[slim].dtype == torch.float32
    torch.testing.assert_close(actions[slim], actions[full], atol=2e-3, rtol=0)
    assert not torch.equal(actions[slim], actions[full]), "the float16 weights are in use"
    result = train_policy(path, tmp_path / "next.ckpt", steps=1, batch_size=8, size="small", encoder_from=slim, log=None)
    assert result.steps == 1


def test_init_from_fine_tunes_the_whole_policy_keeping_its_normaliser_and_encoder(dataset, tmp_path):
    """``init_from`` starts from a (slim) checkpoint's network: with a zero learning rate the
    fine-tuned policy is that checkpoint's, although the new data would fit another normaliser;
    with a real one only the U-Net moves."""
    path, _ = dataset
    base = tmp_path / "base.ckpt"
    train_policy(path, base, steps=3, batch_size=8, size="small", encoder_pretrain_steps=2,
                 encoder_pretrain_batch_size=4, log=None, slim=True)  # fmt: skip
    episodes = _episodes(seed=5)
    for e in episodes:
        e["T_task_tcp"][:, 0, 3] += 0.1  # the new data span other positions
    new = write_episodes(tmp_path / "new.zarr", episodes)
    base_sd = {k: v.float() for k, v in read_checkpoint(base).state_dicts["ema_model"].items()}

    frozen, tuned = tmp_path / "lr0.ckpt", tmp_path / "tuned.ckpt"
    lines: list[str] = []
    train_policy(new, frozen, steps=2, batch_size=8, size="small", init_from=base, lr=0.0, log=lines.append)
    assert any("fine-tuning" in line for line in lines)
    weights = read_checkpoint(frozen).state_dicts
    for k, v in weights["model"].items():
        torch.testing.assert_close(v, base_sd[k], rtol=0, atol=0, msg=k)
    for k, v in weights["ema_model"].items():  # (the EMA's own arithmetic rounds)
        torch.testing.assert_close(v, base_sd[k], rtol=0, atol=1e-7, msg=k)
    refit = tmp_path / "refit.ckpt"
    train_policy(new, refit, steps=2, batch_size=8, size="small", encoder_from=base, lr=0.0, log=None)
    scale = "normalizer.params_dict.action.scale"
    assert not torch.allclose(read_checkpoint(refit).state_dicts["ema_model"][scale], base_sd[scale])

    result = train_policy(new, tuned, steps=3, batch_size=8, size="small", init_from=base, log=None)
    assert all(np.isfinite(result.losses))
    moved = read_checkpoint(tuned).state_dicts["model"]
    for k, v in moved.items():
        if k.startswith(("obs_encoder.", "normalizer.")):
            torch.testing.assert_close(v, base_sd[k], rtol=0, atol=0, msg=k)
    assert not torch.allclose(moved["model.final_conv.1.weight"], base_sd["model.final_conv.1.weight"])


def test_init_from_names_what_does_not_fit(dataset, tmp_path):
    path, _ = dataset
    base = tmp_path / "base.ckpt"
    train_policy(path, base, steps=1, batch_size=8, size="small", encoder_pretrain_steps=1,
                 encoder_pretrain_batch_size=4, log=None)  # fmt: skip
    out = tmp_path / "out.ckpt"
    with pytest.raises(ConfigError, match="observation horizons"):
        train_policy(path, out, steps=1, size="small", init_from=base, image_obs_horizon=1, log=None)
    with pytest.raises(ConfigError, match="predicts the sample.*--prediction-type sample"):
        train_policy(path, out, steps=1, size="small", init_from=base, prediction_type="epsilon", log=None)
    with pytest.raises(ConfigError, match="leave encoder_from and encoder_pretrain_steps out"):
        train_policy(path, out, steps=1, size="small", init_from=base, encoder_from=base, log=None)
    with pytest.raises(ConfigError, match="steps > 0"):
        train_policy(path, out, steps=0, size="small", init_from=base, log=None)
    assert not out.exists()


def test_policy_slim_writes_what_a_slim_training_writes(dataset, tmp_path, capsys):
    """``mobilize policy slim`` on a full checkpoint gives the weights, config and pickles of the
    same training run with ``slim=True``, bit for bit; slimming again changes nothing."""
    path, _ = dataset
    full, trained_slim = tmp_path / "full.ckpt", tmp_path / "trained_slim.ckpt"
    for out, is_slim in ((full, False), (trained_slim, True)):
        train_policy(path, out, steps=3, batch_size=8, size="small", encoder_pretrain_steps=2,
                     encoder_pretrain_batch_size=4, log=None, slim=is_slim)  # fmt: skip
    made, again = tmp_path / "made.ckpt", tmp_path / "again.ckpt"
    assert cli_main(["policy", "slim", str(full), str(made)]) == 0
    assert capsys.readouterr().out.startswith(f"wrote {made}: ")
    slim(made, again)
    expected = read_checkpoint(trained_slim)
    for out in (made, again):
        got = read_checkpoint(out)
        assert got.cfg_raw == expected.cfg_raw
        assert got.pickle_keys == expected.pickle_keys == ["epoch", "global_step"]
        assert got.pickles == expected.pickles
        assert list(got.state_dicts) == ["ema_model"]
        sd, want = got.state_dicts["ema_model"], expected.state_dicts["ema_model"]
        assert list(sd) == list(want)
        for k in want:
            assert sd[k].dtype == want[k].dtype and torch.equal(sd[k], want[k]), k
    assert load_torch_zip(made)["pickles"] == load_torch_zip(trained_slim)["pickles"]
    assert made.stat().st_size < 0.3 * full.stat().st_size
    with pytest.raises(CheckpointError, match="is the input checkpoint"):
        slim(made, made)
    broken = tmp_path / "broken.ckpt"
    broken.write_bytes(full.read_bytes()[: full.stat().st_size // 2])
    with pytest.raises(CheckpointError):
        slim(broken, tmp_path / "never.ckpt")
    assert not (tmp_path / "never.ckpt").exists()
