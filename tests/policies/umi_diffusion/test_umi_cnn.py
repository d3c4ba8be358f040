"""The CPU-trainable CNN image encoder: keypoint geometry, architecture read back from weights,
and a checkpoint in the UMI layout that uses it, loaded and run by the plugin."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from core.errors import CheckpointError
from policies.umi_diffusion.cnn import CNN_MODEL_NAME, CnnConfig, ConvEncoder, cnn_config, spatial_softmax
from policies.umi_diffusion.convert import convert
from policies.umi_diffusion.encoder import encoder_from_dict, encoder_to_dict
from policies.umi_diffusion.fixtures import fixture_spec, write_fixture_checkpoint
from policies.umi_diffusion.loader import load_model
from policies.umi_diffusion.spec import PolicySpec


@settings(max_examples=50, deadline=None)
@given(st.integers(0, 11), st.integers(0, 7))
def test_spatial_softmax_finds_a_peak(row, col):
    maps = torch.zeros(1, 1, 8, 12)
    maps[0, 0, col, row] = 50.0  # a sharp peak: the expectation is the peak's pixel centre
    x, y = spatial_softmax(maps)[0].tolist()
    assert x == pytest.approx(-1.0 + 2.0 * row / 11, abs=1e-4)
    assert y == pytest.approx(-1.0 + 2.0 * col / 7, abs=1e-4)


def test_flat_maps_give_the_image_centre():
    out = spatial_softmax(torch.zeros(2, 3, 5, 5))
    torch.testing.assert_close(out, torch.zeros(2, 6))


def test_encoder_shapes_and_architecture_from_weights():
    cfg = CnnConfig(img_size=64, channels=(16, 32, 8), kernels=(5, 3, 3))
    enc = ConvEncoder(cfg)
    out = enc.pooled(torch.rand(4, 3, 64, 64))
    assert out.shape == (4, cfg.feature_dim) == (4, 16)
    assert out.abs().max() <= 1.0
    sd = {f"enc.{k}": v for k, v in enc.state_dict().items()}
    assert cnn_config(CNN_MODEL_NAME, sd, "enc.", 64) == cfg
    assert encoder_from_dict(encoder_to_dict(cfg)) == cfg


def test_moving_the_object_moves_the_keypoints():
    enc = ConvEncoder(CnnConfig(img_size=48, channels=(8, 8), kernels=(3, 3)))
    torch.manual_seed(0)
    img = torch.zeros(2, 3, 48, 48)
    img[0, :, 10:14, 10:14] = 1.0
    img[1, :, 30:34, 34:38] = 1.0
    out = enc.pooled(img)
    assert not torch.allclose(out[0], out[1], atol=1e-3)


def test_bad_cnn_weights_and_images_are_refused():
    enc = ConvEncoder(CnnConfig(img_size=32, channels=(8, 8), kernels=(3, 3)))
    sd = {f"e.{k}": v for k, v in enc.state_dict().items()}
    with pytest.raises(CheckpointError, match="not the CNN encoder"):
        cnn_config("resnet18", sd, "e.", 32)
    with pytest.raises(CheckpointError, match="1 conv layers"):
        cnn_config(CNN_MODEL_NAME, {k: v for k, v in sd.items() if "layers.1" not in k}, "e.", 32)
    with pytest.raises(CheckpointError, match="takes 32x32 images"):
        enc.pooled(torch.rand(1, 3, 40, 40))
    with pytest.raises(CheckpointError, match="kind 'resnet'"):
        encoder_from_dict({"kind": "resnet"})


def test_small_checkpoint_uses_the_cnn_and_runs(tmp_path):
    path = write_fixture_checkpoint(tmp_path / "small.ckpt", "small", image_size=96)
    model, spec = load_model(path, torch.device("cpu"), "auto")
    assert spec.model_name == CNN_MODEL_NAME and spec.encoder == CnnConfig(img_size=96)
    assert spec.encoder == fixture_spec("small", image_size=96).encoder
    assert PolicySpec.from_dict(spec.to_dict()) == spec
    obs = {
        k.name: torch.rand(1, k.horizon, *k.shape) if k.kind == "rgb" else torch.zeros(1, k.horizon, *k.shape)
        for k in (*spec.rgb_keys, *spec.low_dim_keys)
    }
    actions = model.predict_action(obs, torch.Generator().manual_seed(0))
    assert actions.shape == (1, spec.action_horizon, spec.action_dim)
    assert np.isfinite(actions.numpy()).all()


def test_cnn_checkpoint_converts_to_identical_outputs(tmp_path):
    path = write_fixture_checkpoint(tmp_path / "small.ckpt", "small", image_size=64)
    out = convert(path, tmp_path / "conv")
    a, spec = load_model(path, torch.device("cpu"), "auto")
    b, spec_b = load_model(out, torch.device("cpu"), "auto")
    assert spec_b.encoder == spec.encoder == CnnConfig(img_size=64)
    obs = {k.name: torch.rand(1, k.horizon, *k.shape, generator=torch.Generator().manual_seed(1))
           for k in (*spec.rgb_keys, *spec.low_dim_keys)}  # fmt: skip
    torch.testing.assert_close(
        a.predict_action(obs, torch.Generator().manual_seed(0)), b.predict_action(obs, torch.Generator().manual_seed(0)),
        rtol=0, atol=0,
    )
