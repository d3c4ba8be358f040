"""The encoder's image transform: colour conversions checked against Python's ``colorsys``,
jitter definitions, crop geometry and seeding."""

from __future__ import annotations

import colorsys

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from core.errors import CheckpointError
from policies.umi_diffusion.augment import AugmentConfig, ImageTransform, gray, hsv_to_rgb, rgb_to_hsv

unit = st.floats(0.0, 1.0, allow_nan=False)


@settings(max_examples=200, deadline=None)
@given(st.tuples(unit, unit, unit))
def test_rgb_to_hsv_matches_colorsys(rgb):
    x = torch.tensor(rgb, dtype=torch.float64).reshape(1, 3, 1, 1)
    h, s, v = rgb_to_hsv(x).reshape(3).tolist()
    want = colorsys.rgb_to_hsv(*rgb)
    assert v == pytest.approx(want[2], abs=1e-9)
    assert s == pytest.approx(want[1], abs=1e-9)
    if want[1] > 1e-6:  # hue is undefined for greys
        assert min(abs(h - want[0]), 1.0 - abs(h - want[0])) < 1e-6


@settings(max_examples=200, deadline=None)
@given(st.tuples(unit, unit, unit))
def test_hsv_to_rgb_matches_colorsys(hsv):
    x = torch.tensor(hsv, dtype=torch.float64).reshape(1, 3, 1, 1)
    got = hsv_to_rgb(x).reshape(3).numpy()
    np.testing.assert_allclose(got, colorsys.hsv_to_rgb(*hsv), atol=1e-9)


def test_hsv_round_trip_on_an_image():
    x = torch.rand(4, 3, 16, 16, generator=torch.Generator().manual_seed(0), dtype=torch.float64)
    torch.testing.assert_close(hsv_to_rgb(rgb_to_hsv(x)), x, atol=1e-9, rtol=0)


def test_gray_uses_itu_601_weights():
    x = torch.tensor([1.0, 0.0, 0.0]).reshape(1, 3, 1, 1)
    assert float(gray(x)) == pytest.approx(0.2989)


def _transform(mode: str, seed: int = 0, **cfg) -> ImageTransform:
    return ImageTransform(AugmentConfig(**cfg), mode, torch.Generator().manual_seed(seed))


def test_deterministic_mode_is_a_centre_crop_resized_back():
    # a horizontal ramp: a centre crop + resize keeps the centre value and narrows the range
    ramp = torch.linspace(0.0, 1.0, 64).expand(1, 3, 64, 64).contiguous()
    out = _transform("deterministic", crop_ratio=0.5)(ramp)
    assert out.shape == ramp.shape
    assert float(out[..., 32].mean()) == pytest.approx(0.5, abs=0.02)
    assert 0.2 < float(out.min()) and float(out.max()) < 0.8
    torch.testing.assert_close(out, _transform("deterministic", seed=9, crop_ratio=0.5)(ramp))


def test_brightness_jitter_scales_and_clips():
    x = torch.full((2, 3, 8, 8), 0.6)
    out = _transform("umi", brightness=(1.5, 1.5))(x)
    torch.testing.assert_close(out, torch.full_like(x, 0.9))
    out = _transform("umi", brightness=(2.0, 2.0))(x)
    torch.testing.assert_close(out, torch.ones_like(x))


def test_hue_jitter_by_a_third_of_a_turn_cycles_the_channels():
    red = torch.tensor([0.8, 0.1, 0.1]).reshape(1, 3, 1, 1).expand(1, 3, 4, 4)
    out = _transform("umi", hue=(1.0 / 3.0, 1.0 / 3.0))(red)
    torch.testing.assert_close(out, red[:, [2, 0, 1]], atol=1e-5, rtol=0)


def test_umi_mode_is_seeded_and_shares_one_draw_per_call():
    x = torch.rand(6, 3, 32, 32, generator=torch.Generator().manual_seed(1))
    kw = dict(crop_ratio=0.9, brightness=(0.7, 1.3), contrast=(0.6, 1.4), saturation=(0.5, 1.5), hue=(-0.08, 0.08))
    a, b = _transform("umi", 3, **kw)(x), _transform("umi", 3, **kw)(x)
    torch.testing.assert_close(a, b)
    assert not torch.allclose(a, _transform("umi", 4, **kw)(x))
    # the same parameters for every image: identical inputs give identical outputs
    same = x[:1].expand(3, -1, -1, -1)
    out = _transform("umi", 5, **kw)(same)
    torch.testing.assert_close(out[0], out[2])


def test_unknown_mode_is_refused():
    with pytest.raises(CheckpointError, match="augmentation mode"):
        ImageTransform(AugmentConfig(), "random")
