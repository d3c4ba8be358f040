"""The TorchScript-traced U-Net (traced.py): the same samples as eager PyTorch, and traces that
never outlive the weights they froze."""

from __future__ import annotations

import logging

import numpy as np
import pytest
import torch

from policies.umi_diffusion.augment import ImageTransform
from policies.umi_diffusion.config import UmiDiffusionOptions
from policies.umi_diffusion.fixtures import fixture_spec
from policies.umi_diffusion.model import UmiDiffusionModel
from policies.umi_diffusion.policy import UmiDiffusionPolicy
from policies.umi_diffusion.traced import TracedDenoiser


def _model(size: str, image_size: int, seed: int = 0) -> UmiDiffusionModel:
    spec = fixture_spec(size, image_size=image_size)
    torch.manual_seed(seed)
    model = UmiDiffusionModel(spec, ImageTransform(spec.augment, "deterministic")).eval()
    # random biases and GroupNorm affines, so no part of the network is the identity
    with torch.no_grad():
        for p in model.model.parameters():
            p.add_(0.05 * torch.randn(p.shape))
    return model


def _obs(model: UmiDiffusionModel, batch: int, seed: int = 1) -> dict[str, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    return {k.name: torch.rand(batch, k.horizon, *k.shape, generator=g) for k in model.spec.obs}


#: 16 chained DDIM steps in float32, the convolutions reordered by oneDNN: actions agree to this
#: (metres, rot6d units, metres of width); one denoiser call agrees to 1e-5
PREDICTION_ATOL = 1e-4


def _predict(model: UmiDiffusionModel, obs: dict[str, torch.Tensor], seed: int = 5) -> torch.Tensor:
    return model.predict_action(obs, torch.Generator().manual_seed(seed))


@pytest.mark.parametrize(("size", "image_size"), [("tiny", 224), ("small", 96)])
def test_traced_predictions_equal_eager_ones(size, image_size):
    model = _model(size, image_size)
    obs1, obs3 = _obs(model, 1), _obs(model, 3)
    eager1, eager3 = _predict(model, obs1), _predict(model, obs3)
    model.trace_denoiser()
    assert model.traced
    shapes = model._traced.traced_shapes
    assert [k[0] for k in shapes] == [(1, model.spec.action_horizon, model.spec.action_dim)]  # made ahead
    traced1, traced3 = _predict(model, obs1), _predict(model, obs3)
    assert len(model._traced.traced_shapes) == 2  # batch 3 got its own trace on first use
    assert eager1.abs().max() > 0.01  # the comparison is not between zeros
    torch.testing.assert_close(traced1, eager1, atol=PREDICTION_ATOL, rtol=0)
    torch.testing.assert_close(traced3, eager3, atol=PREDICTION_ATOL, rtol=0)


def test_the_trace_follows_the_timestep_and_the_condition():
    """A trace records the data flow, not the example's values: every DDIM timestep and another
    condition give what the eager U-Net gives."""
    model = _model("small", 96)
    unet = model.model
    traced = TracedDenoiser(unet)
    g = torch.Generator().manual_seed(2)
    x = torch.randn(1, model.spec.action_horizon, model.spec.action_dim, generator=g)
    cond = torch.randn(1, unet.cfg.global_cond_dim, generator=g)
    outs = []
    with torch.no_grad():
        for t in model.sampler.timesteps.tolist():
            ts = torch.full((1,), t, dtype=torch.int64)
            out = traced(x, ts, cond)
            torch.testing.assert_close(out, unet.denoise(x, ts, cond), atol=1e-5, rtol=1e-5)
            outs.append(out)
        other = torch.randn(1, unet.cfg.global_cond_dim, generator=g)
        ts = torch.zeros(1, dtype=torch.int64)
        torch.testing.assert_close(traced(x, ts, other), unet.denoise(x, ts, other), atol=1e-5, rtol=1e-5)
    assert len(traced.traced_shapes) == 1
    assert not torch.allclose(outs[0], outs[-1], atol=1e-3)


def test_denoise_is_forward_with_one_timestep_per_sample():
    model = _model("tiny", 224)
    unet = model.model
    x = torch.randn(2, model.spec.action_horizon, model.spec.action_dim)
    cond = torch.randn(2, unet.cfg.global_cond_dim)
    with torch.no_grad():
        torch.testing.assert_close(unet(x, 7, cond), unet.denoise(x, torch.tensor([7, 7]), cond))
        torch.testing.assert_close(unet(x, torch.tensor([3, 9]), cond), unet.denoise(x, torch.tensor([3, 9]), cond))


def test_training_mode_moving_and_new_weights_drop_the_trace():
    model = _model("tiny", 224)
    obs = _obs(model, 1)
    model.trace_denoiser()
    model.train()
    assert not model.traced  # the optimiser is about to change the weights the trace froze
    model.eval()
    assert not model.traced  # eval mode alone does not bring it back
    model.trace_denoiser()
    model.to(torch.float64)
    assert not model.traced
    model.to(torch.float32)
    model.trace_denoiser()
    state = {k: v + 0.1 if v.is_floating_point() else v for k, v in model.state_dict().items()}
    model.load_state_dict(state)
    assert not model.traced
    # the new weights are what runs, traced again or not
    eager = _predict(model, obs)
    model.trace_denoiser()
    torch.testing.assert_close(_predict(model, obs), eager, atol=PREDICTION_ATOL, rtol=0)


def test_a_failed_trace_runs_eager_with_one_warning(monkeypatch, caplog):
    model = _model("tiny", 224)
    obs = _obs(model, 1)
    eager = _predict(model, obs)

    def no_torchscript(*args, **kwargs):
        raise RuntimeError("TorchScript is not available")

    monkeypatch.setattr(torch.jit, "trace", no_torchscript)
    with caplog.at_level(logging.WARNING, logger="policies.umi_diffusion.traced"):
        model.trace_denoiser()
        again = _predict(model, obs)
    torch.testing.assert_close(again, eager)
    warnings = [r for r in caplog.records if r.levelno == logging.WARNING]
    assert len(warnings) == 1 and "runs eager" in warnings[0].getMessage()
    assert "TorchScript is not available" in warnings[0].getMessage()
    assert model._traced.traced_shapes == []


def test_policy_option_chooses_traced_or_eager(tiny_ckpt):
    traced = UmiDiffusionPolicy(UmiDiffusionOptions(checkpoint=tiny_ckpt, augmentation="deterministic"))
    eager = UmiDiffusionPolicy(UmiDiffusionOptions(checkpoint=tiny_ckpt, augmentation="deterministic", torchscript=False))
    assert traced.model.traced and not eager.model.traced
    obs = _obs(traced.model, 1)
    np.testing.assert_allclose(_predict(traced.model, obs).numpy(), _predict(eager.model, obs).numpy(), atol=PREDICTION_ATOL)
