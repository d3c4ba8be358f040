"""The DDIM sampler against independent computations (facts §8)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from core.errors import CheckpointError
from policies.umi_diffusion.ddim import DDIMSampler, SchedulerConfig
from policies.umi_diffusion.fixtures import fixture_spec


def _closed_form_alphas_cumprod(n: int) -> np.ndarray:
    """cumprod(1 - beta) telescopes to abar((i+1)/n) / abar(0) until beta hits its 0.999 cap."""
    abar = lambda t: math.cos((t + 0.008) / 1.008 * math.pi / 2) ** 2  # noqa: E731
    out, prod = [], 1.0
    for i in range(n):
        ratio = abar((i + 1) / n) / abar(i / n)
        if 1 - ratio >= 0.999:  # capped step: the telescoping breaks here
            prod *= 0.001
        else:
            prod = abar((i + 1) / n) / abar(0)
        out.append(prod)
    return np.array(out)


def test_alphas_cumprod_is_the_capped_cosine_schedule():
    s = DDIMSampler(SchedulerConfig(), 16)
    ref = _closed_form_alphas_cumprod(50)
    np.testing.assert_allclose(s.alphas_cumprod.numpy(), ref, rtol=2e-5, atol=1e-9)
    assert s.alphas_cumprod[-1] < 1e-6  # the last step destroys the signal


def test_umi_timesteps_are_45_42_to_0():
    s = DDIMSampler(SchedulerConfig(), 16)
    assert s.timesteps.tolist() == list(range(45, -1, -3))
    assert DDIMSampler(SchedulerConfig(steps_offset=1), 10).timesteps.tolist() == list(range(46, 0, -5))


@pytest.mark.parametrize("steps, first, signal", [(16, 45, 0.124), (8, 42, 0.216), (25, 48, 0.031), (32, 31, 0.532)])
def test_start_signal_is_the_square_root_of_alpha_bar_at_the_first_timestep(steps, first, signal):
    """Leading spacing: the first timestep is (n - 1) * (50 // n); its noise level from the closed
    form, and the values the policy's warning threshold was set by (8: fine, 32: not)."""
    s = DDIMSampler(SchedulerConfig(), steps)
    assert int(s.timesteps[0]) == first == (steps - 1) * (50 // steps)
    assert s.start_signal == pytest.approx(math.sqrt(_closed_form_alphas_cumprod(50)[first]), rel=1e-4)
    assert s.start_signal == pytest.approx(signal, abs=5e-4)


def test_the_umi_config_builds_this_scheduler():
    spec = fixture_spec()
    assert spec.scheduler == SchedulerConfig()
    assert spec.num_inference_steps == 16


def test_oracle_denoiser_recovers_the_clean_sample():
    """With the exact noise, deterministic DDIM ends on x0 (set_alpha_to_one: last a = 1)."""
    s = DDIMSampler(SchedulerConfig(), 16)
    g = torch.Generator().manual_seed(0)
    x0 = torch.rand(4, 16, 10, generator=g) * 1.8 - 0.9  # inside the clip range
    x = torch.randn(4, 16, 10, generator=g)
    for t in s.timesteps.tolist():
        a = s.alphas_cumprod[t]
        eps = (x - a.sqrt() * x0) / (1 - a).sqrt()
        x = s.step(eps, t, x)
    torch.testing.assert_close(x, x0, atol=1e-4, rtol=0)


def test_one_step_matches_an_independent_float64_computation():
    cfg = SchedulerConfig()
    s = DDIMSampler(cfg, 16)
    g = torch.Generator().manual_seed(1)
    x, eps = torch.randn(3, 16, 10, generator=g), torch.randn(3, 16, 10, generator=g)
    abar = _closed_form_alphas_cumprod(50)
    for t in (45, 21, 0):
        a_t = abar[t]
        a_prev = abar[t - 3] if t >= 3 else 1.0
        x64, e64 = x.double().numpy(), eps.double().numpy()
        x0 = np.clip((x64 - np.sqrt(1 - a_t) * e64) / np.sqrt(a_t), -1, 1)
        want = np.sqrt(a_prev) * x0 + np.sqrt(1 - a_prev) * e64
        np.testing.assert_allclose(s.step(eps, t, x).numpy(), want, rtol=1e-3, atol=1e-4)


def test_add_noise_is_the_forward_process():
    s = DDIMSampler(SchedulerConfig(), 16)
    x0, noise = torch.ones(2, 3), torch.full((2, 3), 2.0)
    t = torch.tensor([0, 49])
    a = s.alphas_cumprod[t][:, None]
    torch.testing.assert_close(s.add_noise(x0, noise, t), a.sqrt() * x0 + (1 - a).sqrt() * noise)


def test_unsupported_scheduler_settings_are_refused():
    with pytest.raises(CheckpointError, match="timestep_spacing"):
        SchedulerConfig.from_cfg({"_target_": "diffusers.DDIMScheduler", "timestep_spacing": "trailing"})
    with pytest.raises(CheckpointError, match="DDPMScheduler"):
        SchedulerConfig.from_cfg({"_target_": "diffusers.DDPMScheduler"})
    with pytest.raises(CheckpointError, match="v_prediction"):
        SchedulerConfig.from_cfg({"prediction_type": "v_prediction"})
