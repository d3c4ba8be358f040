"""The compiled U-Net (compiled.py: ONNX Runtime and TorchScript): the same samples as eager
PyTorch, and graphs that never outlive the weights they froze."""

from __future__ import annotations

import logging

import numpy as np
import pytest
import torch

from policies.umi_diffusion.augment import ImageTransform
from policies.umi_diffusion.compiled import (
    RUNTIMES,
    OnnxRuntimeDenoiser,
    TorchScriptDenoiser,
    compiled_denoiser,
)
from policies.umi_diffusion.config import UmiDiffusionOptions
from policies.umi_diffusion.ddim import DDIMSampler, SchedulerConfig
from policies.umi_diffusion.fixtures import fixture_spec
from policies.umi_diffusion.model import UmiDiffusionModel
from policies.umi_diffusion.policy import UmiDiffusionPolicy
from policies.umi_diffusion.sampling import ddim_sample

COMPILED = sorted(RUNTIMES)  # onnxruntime, torchscript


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


#: 16 chained DDIM steps in float32, the operations fused and reordered by the runtime: actions
#: agree to this (metres, rot6d units, metres of width); one denoiser call agrees to 1e-5
PREDICTION_ATOL = 1e-4


def _predict(model: UmiDiffusionModel, obs: dict[str, torch.Tensor], seed: int = 5) -> torch.Tensor:
    return model.predict_action(obs, torch.Generator().manual_seed(seed))


@pytest.mark.parametrize("runtime", COMPILED)
@pytest.mark.parametrize(("size", "image_size"), [("tiny", 224), ("small", 96)])
def test_compiled_predictions_equal_eager_ones(size, image_size, runtime):
    model = _model(size, image_size)
    obs1, obs3 = _obs(model, 1), _obs(model, 3)
    eager1, eager3 = _predict(model, obs1), _predict(model, obs3)
    model.compile_denoiser(runtime)
    assert model.denoiser_runtime == runtime
    shapes = model._compiled.compiled_shapes
    assert [k[0] for k in shapes] == [(1, model.spec.action_horizon, model.spec.action_dim)]  # made ahead
    compiled1, compiled3 = _predict(model, obs1), _predict(model, obs3)
    assert len(model._compiled.compiled_shapes) == 2  # batch 3 got its own graph on first use
    assert eager1.abs().max() > 0.01  # the comparison is not between zeros
    torch.testing.assert_close(compiled1, eager1, atol=PREDICTION_ATOL, rtol=0)
    torch.testing.assert_close(compiled3, eager3, atol=PREDICTION_ATOL, rtol=0)


@pytest.mark.parametrize("runtime", COMPILED)
def test_the_graph_follows_the_timestep_and_the_condition(runtime):
    """A graph records the data flow, not the example's values: the FiLM terms of every DDIM
    timestep and of another condition give what the eager U-Net gives."""
    model = _model("small", 96)
    unet = model.model
    compiled = RUNTIMES[runtime](unet)
    g = torch.Generator().manual_seed(2)
    x = torch.randn(1, model.spec.action_horizon, model.spec.action_dim, generator=g)
    cond = torch.randn(1, unet.cfg.global_cond_dim, generator=g)
    outs = []
    with torch.no_grad():
        for t in model.sampler.timesteps.tolist():
            ts = torch.full((1,), t, dtype=torch.int64)
            out = compiled(x, unet.film(ts, cond))
            torch.testing.assert_close(out, unet.denoise(x, ts, cond), atol=1e-5, rtol=1e-5)
            outs.append(out)
        other = torch.randn(1, unet.cfg.global_cond_dim, generator=g)
        ts = torch.zeros(1, dtype=torch.int64)
        torch.testing.assert_close(compiled(x, unet.film(ts, other)), unet.denoise(x, ts, other), atol=1e-5, rtol=1e-5)
    assert len(compiled.compiled_shapes) == 1
    assert not torch.allclose(outs[0], outs[-1], atol=1e-3)


def test_film_terms_of_a_batch_of_steps_are_each_steps_own():
    """What predict_action relies on: the FiLM terms computed for all the steps in one batch are
    the ones each step would compute alone, block by block in denoise_with_film's order."""
    model = _model("small", 96)
    unet = model.model
    g = torch.Generator().manual_seed(3)
    cond = torch.randn(2, unet.cfg.global_cond_dim, generator=g)
    steps = model.sampler.timesteps.tolist()
    t_all = torch.tensor(steps, dtype=torch.int64).repeat_interleave(2)
    with torch.no_grad():
        film = unet.film(t_all, cond.repeat(len(steps), 1)).reshape(len(steps), 2, -1)
        assert film.shape[-1] == unet.film_dim == sum(b.film_width for b in unet.residual_blocks())
        for i, t in enumerate(steps):
            torch.testing.assert_close(film[i], unet.film(torch.full((2,), t), cond), atol=1e-6, rtol=1e-6)
        # the first block's terms are its own cond_encoder of [step embedding, condition]
        t0 = torch.full((2,), steps[0])
        first = unet.residual_blocks()[0]
        own = first.cond_encoder(torch.cat([unet.diffusion_step_encoder(t0), cond], dim=-1))
        torch.testing.assert_close(film[0][:, : first.film_width], own)
    assert len(unet.residual_blocks()) == 2 * len(unet.down_modules) + 2 + 2 * len(unet.up_modules)


def test_auto_is_onnxruntime_for_float32_on_a_cpu_and_torchscript_otherwise():
    model = _model("tiny", 224)
    assert isinstance(compiled_denoiser(model.model, "auto"), OnnxRuntimeDenoiser)
    assert compiled_denoiser(model.model, "eager") is None
    assert isinstance(compiled_denoiser(model.model.to(torch.float64), "auto"), TorchScriptDenoiser)
    with pytest.raises(ValueError, match="unknown denoiser runtime 'tensorrt'; expected one of auto, eager"):
        compiled_denoiser(model.model, "tensorrt")


def test_denoise_is_forward_with_one_timestep_per_sample():
    model = _model("tiny", 224)
    unet = model.model
    x = torch.randn(2, model.spec.action_horizon, model.spec.action_dim)
    cond = torch.randn(2, unet.cfg.global_cond_dim)
    with torch.no_grad():
        torch.testing.assert_close(unet(x, 7, cond), unet.denoise(x, torch.tensor([7, 7]), cond))
        torch.testing.assert_close(unet(x, torch.tensor([3, 9]), cond), unet.denoise(x, torch.tensor([3, 9]), cond))


@pytest.mark.parametrize("runtime", COMPILED)
def test_training_mode_moving_and_new_weights_drop_the_graph(runtime):
    model = _model("tiny", 224)
    obs = _obs(model, 1)
    model.compile_denoiser(runtime)
    model.train()
    assert model.denoiser_runtime == "eager"  # the optimiser is about to change the weights the graph froze
    model.eval()
    assert model.denoiser_runtime == "eager"  # eval mode alone does not bring it back
    model.compile_denoiser(runtime)
    model.to(torch.float64)
    assert model.denoiser_runtime == "eager"
    model.to(torch.float32)
    model.compile_denoiser(runtime)
    state = {k: v + 0.1 if v.is_floating_point() else v for k, v in model.state_dict().items()}
    model.load_state_dict(state)
    assert model.denoiser_runtime == "eager"
    # the new weights are what runs, compiled again or not
    eager = _predict(model, obs)
    model.compile_denoiser(runtime)
    torch.testing.assert_close(_predict(model, obs), eager, atol=PREDICTION_ATOL, rtol=0)


EXPORTERS = [("torchscript", (torch.jit, "trace")), ("onnxruntime", (torch.onnx, "export"))]


@pytest.mark.parametrize(("runtime", "exporter"), EXPORTERS)
def test_a_graph_that_cannot_be_made_runs_eager_with_one_warning(monkeypatch, caplog, runtime, exporter):
    model = _model("tiny", 224)
    obs = _obs(model, 1)
    eager = _predict(model, obs)

    def unavailable(*args, **kwargs):
        raise RuntimeError(f"{exporter[1]} is not available")

    monkeypatch.setattr(*exporter, unavailable)
    with caplog.at_level(logging.WARNING, logger="policies.umi_diffusion.compiled"):
        model.compile_denoiser(runtime)
        again = _predict(model, obs)
    torch.testing.assert_close(again, eager)
    warnings = [r for r in caplog.records if r.levelno == logging.WARNING]
    assert len(warnings) == 1 and "runs eager" in warnings[0].getMessage()
    assert f"{exporter[1]} is not available" in warnings[0].getMessage() and runtime in warnings[0].getMessage()
    assert model._compiled.compiled_shapes == []


def test_onnxruntime_declines_float64_with_a_warning_that_says_why(caplog):
    model = _model("tiny", 224).to(torch.float64)
    x = torch.zeros(1, model.spec.action_horizon, model.spec.action_dim, dtype=torch.float64)
    film = torch.zeros(1, model.model.film_dim, dtype=torch.float64)
    with caplog.at_level(logging.WARNING, logger="policies.umi_diffusion.compiled"):
        graph = OnnxRuntimeDenoiser(model.model)._step_graph(x, film)
    assert graph is None
    assert "runs float32 on the CPU here, not torch.float64" in caplog.records[-1].getMessage()


@pytest.mark.parametrize(("prediction_type", "clip_sample"), [("sample", True), ("epsilon", True), ("epsilon", False)])
def test_the_whole_loop_graph_is_the_eager_ddim_loop(prediction_type, clip_sample):
    """ONNX Runtime's one graph per DDIM loop (sampling_graph) against the eager loop, for both
    prediction types, with and without the clip, and for another number of steps."""
    model = _model("small", 96)
    unet = model.model
    g = torch.Generator().manual_seed(4)
    start = torch.randn(2, model.spec.action_horizon, model.spec.action_dim, generator=g)
    cond = torch.randn(2, unet.cfg.global_cond_dim, generator=g)
    compiled = OnnxRuntimeDenoiser(unet)
    config = SchedulerConfig(prediction_type=prediction_type, clip_sample=clip_sample, clip_sample_range=0.5)
    for steps in (16, 5):
        sampler = DDIMSampler(config, steps)
        with torch.no_grad():
            eager = ddim_sample(unet, sampler, start, cond)
            out = compiled.sample(start, cond, sampler)
        torch.testing.assert_close(out, eager, atol=PREDICTION_ATOL, rtol=0)
        # the last step returns the (clipped) clean sample: the clip is in the graph, or not
        assert (eager.abs().max() <= 0.5 + 1e-6) == clip_sample and eager.abs().max() > 0.1
    assert len(compiled.compiled_shapes) == 2  # one graph per sampler
    assert all(k[0] == (2, model.spec.action_horizon, model.spec.action_dim) for k in compiled.compiled_shapes)


def test_the_sampler_update_is_its_coefficients():
    """What the loop graph takes from the sampler: step() is the affine maps step_coefficients names."""
    g = torch.Generator().manual_seed(6)
    x, y = torch.randn(3, 16, 10, generator=g), torch.randn(3, 16, 10, generator=g)
    for prediction_type in ("sample", "epsilon"):
        sampler = DDIMSampler(SchedulerConfig(prediction_type=prediction_type, clip_sample=False), 16)
        for t in sampler.timesteps.tolist():
            c = sampler.step_coefficients(t)
            a_t = float(sampler.alphas_cumprod[t])
            x0 = y if prediction_type == "sample" else (x - (1 - a_t) ** 0.5 * y) / a_t**0.5
            eps = (x - a_t**0.5 * y) / (1 - a_t) ** 0.5 if prediction_type == "sample" else y
            torch.testing.assert_close(c.x0_from_sample * x + c.x0_from_output * y, x0, atol=1e-4, rtol=1e-5)
            torch.testing.assert_close(c.eps_from_sample * x + c.eps_from_output * y, eps, atol=1e-4, rtol=1e-5)
            torch.testing.assert_close(sampler.step(y, t, x), c.next_from_x0 * x0 + c.next_from_eps * eps)


def test_policy_option_chooses_the_runtime(tiny_ckpt):
    policies = {r: UmiDiffusionPolicy(UmiDiffusionOptions(checkpoint=tiny_ckpt, augmentation="deterministic",
                                                         denoiser_runtime=r))
                for r in ("auto", "onnxruntime", "torchscript", "eager")}  # fmt: skip
    assert {r: p.model.denoiser_runtime for r, p in policies.items()} == {
        "auto": "onnxruntime", "onnxruntime": "onnxruntime", "torchscript": "torchscript", "eager": "eager"}  # fmt: skip
    default = UmiDiffusionPolicy(UmiDiffusionOptions(checkpoint=tiny_ckpt, augmentation="deterministic"))
    assert default.model.denoiser_runtime == "onnxruntime"
    obs = _obs(default.model, 1)
    eager = _predict(policies["eager"].model, obs).numpy()
    for r in ("onnxruntime", "torchscript"):
        np.testing.assert_allclose(_predict(policies[r].model, obs).numpy(), eager, atol=PREDICTION_ATOL)
