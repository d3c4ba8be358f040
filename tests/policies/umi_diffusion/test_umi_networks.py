"""The ViT, U-Net and encoder: timm / Diffusion Policy names, and math against naive references."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
import torch
import torch.nn.functional as F
from torch import nn

from policies.umi_diffusion.fixtures import fixture_spec
from policies.umi_diffusion.model import UmiDiffusionModel, parameter_count
from policies.umi_diffusion.unet import ConditionalUnet1D, UnetConfig, sinusoidal_embedding
from policies.umi_diffusion.vit import VIT_B16_CLIP_224, VIT_L14_CLIP_224, VisionTransformer, ViTConfig, vit_config

BLOCK_KEYS = ["norm1.weight", "norm1.bias", "attn.qkv.weight", "attn.qkv.bias", "attn.proj.weight", "attn.proj.bias",
              "norm2.weight", "norm2.bias", "mlp.fc1.weight", "mlp.fc1.bias", "mlp.fc2.weight", "mlp.fc2.bias"]  # fmt: skip


def _meta(cls, cfg):
    with torch.device("meta"):
        return cls(cfg)


def test_vit_b16_has_timms_clip_state_dict():
    sd = _meta(VisionTransformer, VIT_B16_CLIP_224).state_dict()
    expected = {"cls_token", "pos_embed", "patch_embed.proj.weight", "norm_pre.weight", "norm_pre.bias",
                "norm.weight", "norm.bias"} | {f"blocks.{i}.{k}" for i in range(12) for k in BLOCK_KEYS}  # fmt: skip
    assert set(sd) == expected  # no patch-embed bias (CLIP pre-norm), no head for num_classes=0
    assert tuple(sd["pos_embed"].shape) == (1, 197, 768)
    assert tuple(sd["patch_embed.proj.weight"].shape) == (768, 3, 16, 16)
    assert tuple(sd["blocks.0.attn.qkv.weight"].shape) == (2304, 768)
    assert sum(v.numel() for v in sd.values()) == 85_799_424


def test_vit_l14_size_and_config_from_weights():
    model = _meta(VisionTransformer, VIT_L14_CLIP_224)
    assert parameter_count(model) == 303_179_776
    sd = {f"enc.{k}": v for k, v in model.state_dict().items()}
    assert vit_config("vit_large_patch14_clip_224.openai", sd, "enc.") == VIT_L14_CLIP_224
    assert vit_config("vit_large_patch14_clip_quickgelu_224.openai", sd, "enc.").act == "quick_gelu"


def _naive_vit(sd: dict[str, torch.Tensor], x: torch.Tensor, cfg: ViTConfig) -> torch.Tensor:
    """Float64 reference written from the definitions, head by head."""
    sd = {k: v.double() for k, v in sd.items()}
    x = x.double()
    ln = lambda z, p: F.layer_norm(z, z.shape[-1:], sd[p + ".weight"], sd[p + ".bias"], 1e-5)  # noqa: E731
    p = cfg.patch_size
    tokens = F.conv2d(x, sd["patch_embed.proj.weight"], stride=p).flatten(2).transpose(1, 2)
    z = torch.cat([sd["cls_token"].expand(x.shape[0], 1, -1), tokens], 1) + sd["pos_embed"]
    z = ln(z, "norm_pre")
    d, nh = cfg.embed_dim, cfg.num_heads
    dh = d // nh
    for i in range(cfg.depth):
        b = f"blocks.{i}."
        h = ln(z, b + "norm1")
        qkv = h @ sd[b + "attn.qkv.weight"].T + sd[b + "attn.qkv.bias"]
        q, k, v = qkv[..., :d], qkv[..., d : 2 * d], qkv[..., 2 * d :]
        heads = []
        for j in range(nh):
            sl = slice(j * dh, (j + 1) * dh)
            att = torch.softmax(q[..., sl] @ k[..., sl].transpose(1, 2) / math.sqrt(dh), dim=-1)
            heads.append(att @ v[..., sl])
        z = z + torch.cat(heads, -1) @ sd[b + "attn.proj.weight"].T + sd[b + "attn.proj.bias"]
        h = ln(z, b + "norm2") @ sd[b + "mlp.fc1.weight"].T + sd[b + "mlp.fc1.bias"]
        h = 0.5 * h * (1 + torch.erf(h / math.sqrt(2)))  # exact GELU
        z = z + h @ sd[b + "mlp.fc2.weight"].T + sd[b + "mlp.fc2.bias"]
    return ln(z, "norm")


def test_vit_forward_matches_a_naive_reference():
    cfg = ViTConfig(img_size=64, patch_size=16, embed_dim=48, depth=2, num_heads=4, mlp_dim=96)
    torch.manual_seed(0)
    vit = VisionTransformer(cfg).eval()
    with torch.no_grad():
        for p in vit.parameters():  # make every parameter matter (LayerNorm weights are 1 at init)
            p.add_(0.1 * torch.randn_like(p))
        x = torch.rand(2, 3, 64, 64)
        ours = vit(x)
    ref = _naive_vit(vit.state_dict(), x, cfg)
    assert ours.shape == (2, 17, 48)
    torch.testing.assert_close(ours.double(), ref, atol=2e-5, rtol=1e-4)


def test_quick_gelu_variant_differs_and_is_sigmoid_based():
    cfg = ViTConfig(img_size=32, patch_size=16, embed_dim=16, depth=1, num_heads=2, mlp_dim=32, act="quick_gelu")
    mlp = VisionTransformer(cfg).blocks[0].mlp
    x = torch.linspace(-3, 3, 7)
    torch.testing.assert_close(mlp.act(x), x * torch.sigmoid(1.702 * x))


def test_unet_has_diffusion_policy_names_at_umi_size():
    cfg = UnetConfig(input_dim=10, global_cond_dim=2 * 768 + 2 * 16)
    sd = _meta(ConditionalUnet1D, cfg).state_dict()
    for key, shape in {
        "diffusion_step_encoder.1.weight": (512, 128),
        "diffusion_step_encoder.3.weight": (128, 512),
        "down_modules.0.0.blocks.0.block.0.weight": (256, 10, 5),
        "down_modules.0.0.blocks.0.block.1.weight": (256,),
        "down_modules.0.0.cond_encoder.1.weight": (512, 128 + 1568),
        "down_modules.0.0.residual_conv.weight": (256, 10, 1),
        "down_modules.0.2.conv.weight": (256, 256, 3),
        "down_modules.1.2.conv.weight": (512, 512, 3),
        "mid_modules.1.cond_encoder.1.weight": (2048, 1696),
        "up_modules.0.0.blocks.0.block.0.weight": (512, 2048, 5),
        "up_modules.0.0.residual_conv.weight": (512, 2048, 1),
        "up_modules.0.2.conv.weight": (512, 512, 4),
        "up_modules.1.2.conv.weight": (256, 256, 4),
        "final_conv.0.block.0.weight": (256, 256, 5),
        "final_conv.1.weight": (10, 256, 1),
    }.items():
        assert tuple(sd[key].shape) == shape, key
    assert "down_modules.2.2.conv.weight" not in sd  # the last level does not downsample
    assert "mid_modules.0.residual_conv.weight" not in sd  # equal widths: identity skip
    assert len([k for k in sd if k.startswith("up_modules.")]) == 2 * (2 * 10 + 2) + 2 * 2


def test_step_embedding_is_the_sinusoid():
    t = torch.tensor([0, 7, 49])
    emb = sinusoidal_embedding(t, 128).numpy()
    w = np.exp(-np.log(10000.0) * np.arange(64) / 63)
    ref = np.concatenate([np.sin(t.numpy()[:, None] * w), np.cos(t.numpy()[:, None] * w)], -1)
    np.testing.assert_allclose(emb, ref, atol=1e-5)


def test_unet_film_uses_the_condition_and_keeps_shapes():
    torch.manual_seed(0)
    net = ConditionalUnet1D(UnetConfig(input_dim=10, global_cond_dim=12, diffusion_step_embed_dim=16,
                                       down_dims=(16, 32, 64))).eval()  # fmt: skip
    x = torch.randn(3, 16, 10)
    with torch.no_grad():
        a = net(x, torch.tensor(5), torch.zeros(3, 12))
        b = net(x, torch.tensor(5), torch.ones(3, 12))
        c = net(x, torch.tensor([5, 5, 5]), torch.zeros(3, 12))
        d = net(x, torch.tensor(40), torch.zeros(3, 12))
    assert a.shape == (3, 16, 10)
    assert not torch.allclose(a, b) and not torch.allclose(a, d)
    torch.testing.assert_close(a, c)


def test_a_float64_policy_samples_eagerly_like_its_float32_self():
    """The step embedding follows the weights' dtype: a double-precision copy runs (it used to
    fail on a float32 embedding) and gives the float32 samples to float32 round-off."""
    torch.manual_seed(0)
    spec = fixture_spec("tiny")
    single = UmiDiffusionModel(spec).eval()
    double = UmiDiffusionModel(spec).eval()
    double.load_state_dict(single.state_dict())
    double = double.double()
    gen = torch.Generator().manual_seed(1)
    obs = {k.name: torch.rand(1, k.horizon, *k.shape, generator=gen) for k in spec.obs}
    start = torch.randn(spec.action_horizon, spec.action_dim, generator=gen)
    a = single.predict_action(obs, initial_sample=start)
    b = double.predict_action({k: v.double() for k, v in obs.items()}, initial_sample=start.double())
    assert a.dtype == torch.float32 and b.dtype == torch.float64
    torch.testing.assert_close(b.float(), a, atol=1e-4, rtol=1e-4)


def test_global_condition_is_cls_per_frame_then_sorted_low_dim_time_major():
    spec = fixture_spec()
    torch.manual_seed(0)
    model = UmiDiffusionModel(spec).eval()  # identity normaliser, no image transform
    obs = {k.name: torch.rand(1, k.horizon, *k.shape) for k in spec.obs}
    with torch.no_grad():
        cond = model.encode(obs)
        vit = model.obs_encoder.key_model_map["camera0_rgb"]
        cls = [vit(obs["camera0_rgb"][:, i])[:, 0] for i in range(2)]
    d = spec.encoder.feature_dim
    torch.testing.assert_close(cond[:, :d], cls[0])
    torch.testing.assert_close(cond[:, d : 2 * d], cls[1])
    names = sorted(k.name for k in spec.low_dim_keys)
    assert names == ["robot0_eef_pos", "robot0_eef_rot_axis_angle", "robot0_eef_rot_axis_angle_wrt_start",
                     "robot0_gripper_width"]  # fmt: skip
    low = torch.cat([obs[n].reshape(1, -1) for n in names], -1)  # (T, d) flattened: time-major
    torch.testing.assert_close(cond[:, 2 * d :], low)
    assert cond.shape[1] == spec.unet.global_cond_dim


def test_condition_mlp_sits_before_every_film_projection():
    cfg = UnetConfig(input_dim=10, global_cond_dim=12, diffusion_step_embed_dim=16, down_dims=(16, 32, 64),
                     global_cond_mlp_dim=24)  # fmt: skip
    torch.manual_seed(0)
    net = ConditionalUnet1D(cfg).eval()
    sd = net.state_dict()
    assert tuple(sd["global_cond_encoder.0.weight"].shape) == (24, 12)
    assert tuple(sd["global_cond_encoder.2.weight"].shape) == (24, 24)
    assert tuple(sd["mid_modules.0.cond_encoder.1.weight"].shape)[1] == cfg.film_cond_dim == 16 + 24
    assert "global_cond_encoder.0.weight" not in ConditionalUnet1D(replace(cfg, global_cond_mlp_dim=0)).state_dict()
    t, g = torch.tensor([5, 5]), torch.randn(2, 12)
    with torch.no_grad():
        film = net.film(t, g)
        # the projections read the MLP's output, not the raw condition
        embedding = net.diffusion_step_encoder(t)
        cond = torch.cat([embedding, net.global_cond_encoder(g)], dim=-1)
        torch.testing.assert_close(film, torch.cat([b.cond_encoder(cond) for b in net.residual_blocks()], dim=-1))
        net.global_cond_encoder[2].weight.zero_()
        net.global_cond_encoder[2].bias.zero_()
        # with the MLP's last layer zeroed the observations no longer reach the U-Net
        torch.testing.assert_close(net.film(t, g), net.film(t, torch.randn(2, 12)))
    with pytest.raises(ValueError, match="global_cond_mlp_dim must be >= 0"):
        UnetConfig(input_dim=10, global_cond_dim=12, global_cond_mlp_dim=-1)


def test_condition_mlp_learns_a_product_a_film_projection_cannot():
    """The cup's turn left is (side of the hand) x (wrist yaw): one FiLM projection, Linear(Mish(c)),
    fits that product of two condition entries poorly; with the MLP in front it fits it."""

    def fit(with_mlp: bool) -> float:
        torch.manual_seed(0)
        project = nn.Sequential(nn.Mish(), nn.Linear(32 if with_mlp else 2, 1))
        net = nn.Sequential(nn.Linear(2, 32), nn.Mish(), nn.Linear(32, 32), project) if with_mlp else project
        opt = torch.optim.Adam(net.parameters(), lr=1e-2)
        gen = torch.Generator().manual_seed(1)
        for _ in range(600):
            x = torch.rand(256, 2, generator=gen) * 2 - 1
            x[:, 0] = torch.sign(x[:, 0])  # the side: -1 or +1
            loss = F.mse_loss(net(x)[:, 0], x[:, 0] * x[:, 1])
            opt.zero_grad()
            loss.backward()
            opt.step()
        return float(loss.detach())

    affine, mlp = fit(False), fit(True)
    assert affine > 0.2  # the product's variance is 1/3: the projection explains little of it
    assert mlp < 0.01
