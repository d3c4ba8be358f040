"""A CLIP-style Vision Transformer whose parameter names match timm's ``VisionTransformer``.

UMI encodes images with ``timm.create_model("vit_base_patch16_clip_224.openai",
global_pool="", num_classes=0)`` and keeps the CLS token after the final norm. timm cannot be
a dependency here, so this is an independent implementation of the same function with the
same state-dict names (loaded with ``strict=True``)::

    patch_embed.proj.weight            (D, 3, P, P)   conv, no bias (CLIP: pre-norm)
    cls_token                          (1, 1, D)
    pos_embed                          (1, 1 + (S/P)^2, D)
    norm_pre.{weight,bias}             (D,)           CLIP's LayerNorm before the blocks
    blocks.N.norm1.{weight,bias}       (D,)
    blocks.N.attn.qkv.{weight,bias}    (3D, D), (3D,)
    blocks.N.attn.proj.{weight,bias}   (D, D), (D,)
    blocks.N.norm2.{weight,bias}       (D,)
    blocks.N.mlp.fc1.{weight,bias}     (M, D), (M,)
    blocks.N.mlp.fc2.{weight,bias}     (D, M), (D,)
    norm.{weight,bias}                 (D,)
    (head: Identity for num_classes=0, no parameters)

Forward: patches -> prepend CLS -> add ``pos_embed`` -> ``norm_pre`` -> blocks (pre-norm
residual attention and MLP) -> ``norm``; returns all tokens ``(B, 1 + N, D)``. LayerNorm eps is
1e-5 (timm's CLIP models pass ``nn.LayerNorm``).

**quirk** (activation): the OpenAI CLIP weights were trained with QuickGELU, but timm's
``vit_base_patch16_clip_224`` (the model UMI names) builds plain ``nn.GELU`` (exact erf); only
the ``*_clip_quickgelu_*`` names use QuickGELU. UMI fine-tuned with GELU, so :func:`vit_config`
picks GELU unless the model name says ``quickgelu`` -- faithful to the checkpoints, not to CLIP.
"""

from __future__ import annotations

import re
from dataclasses import asdict, dataclass

import torch
import torch.nn.functional as F
from torch import nn

from core.errors import CheckpointError

#: LayerNorm epsilon of timm's CLIP ViTs (``norm_layer=nn.LayerNorm``).
LAYER_NORM_EPS = 1e-5
#: QuickGELU slope: ``x * sigmoid(1.702 x)``.
QUICK_GELU_SLOPE = 1.702
#: attention heads by the size word of a timm ViT name
HEADS_BY_SIZE = {"tiny": 3, "small": 6, "medium": 8, "base": 12, "large": 16, "huge": 16, "giant": 16}
_NAME_RE = re.compile(r"^vit_(?P<size>[a-z]+)_patch(?P<patch>\d+)_clip(?P<quick>_quickgelu)?_(?P<img>\d+)(\..*)?$")


@dataclass(frozen=True)
class ViTConfig:
    """Architecture of a CLIP ViT. ``img_size``/``patch_size`` in px; ``mlp_dim`` = hidden width."""

    img_size: int = 224
    patch_size: int = 16
    embed_dim: int = 768
    depth: int = 12
    num_heads: int = 12
    mlp_dim: int = 3072
    act: str = "gelu"  #: "gelu" (exact, timm's default) or "quick_gelu"
    pre_norm: bool = True

    @property
    def num_patches(self) -> int:
        return (self.img_size // self.patch_size) ** 2

    @property
    def feature_dim(self) -> int:
        """Width of the pooled feature (the CLS token)."""
        return self.embed_dim

    def to_dict(self) -> dict:
        return asdict(self)


#: ``vit_base_patch16_clip_224.openai`` (UMI's default encoder)
VIT_B16_CLIP_224 = ViTConfig()
#: ``vit_large_patch14_clip_224.openai`` (the public cup checkpoint)
VIT_L14_CLIP_224 = ViTConfig(patch_size=14, embed_dim=1024, depth=24, num_heads=16, mlp_dim=4096)


def vit_config(model_name: str, state_dict: dict[str, torch.Tensor], prefix: str = "") -> ViTConfig:
    """The architecture a state dict (keys under ``prefix``) and a timm model name describe.

    Widths, depth, patch and image size come from the tensor shapes; the head count (not
    visible in shapes) and the activation from the name ``vit_<size>_patch<P>_clip[_quickgelu]_<S>``.
    """
    m = _NAME_RE.match(model_name)
    if m is None or m.group("size") not in HEADS_BY_SIZE:
        raise CheckpointError(
            f"image encoder {model_name!r} is not supported: only timm CLIP ViTs named "
            f"'vit_<{'|'.join(HEADS_BY_SIZE)}>_patch<P>_clip[_quickgelu]_<S>[.tag]' are "
            "(e.g. vit_base_patch16_clip_224.openai, vit_large_patch14_clip_224.openai), and this project's "
            "'cnn_spatial_softmax'"
        )
    need = ["patch_embed.proj.weight", "cls_token", "pos_embed", "norm.weight"]
    missing = [prefix + k for k in need if prefix + k not in state_dict]
    if missing:
        raise CheckpointError(f"the image encoder weights lack {missing} (expected a timm ViT under {prefix!r})")
    w = state_dict[prefix + "patch_embed.proj.weight"]
    embed_dim, _, patch, _ = w.shape
    n_tokens = state_dict[prefix + "pos_embed"].shape[1]
    grid = int(round((n_tokens - 1) ** 0.5))
    if grid * grid != n_tokens - 1:
        raise CheckpointError(f"pos_embed has {n_tokens} tokens; expected 1 + a square number of patches")
    depth = 0
    while f"{prefix}blocks.{depth}.norm1.weight" in state_dict:
        depth += 1
    mlp_dim = state_dict[f"{prefix}blocks.0.mlp.fc1.weight"].shape[0] if depth else 4 * embed_dim
    heads = HEADS_BY_SIZE[m.group("size")]
    if embed_dim % heads:
        raise CheckpointError(f"{model_name}: embedding width {embed_dim} is not divisible by {heads} heads")
    if int(m.group("patch")) != patch:
        raise CheckpointError(f"{model_name} names patch size {m.group('patch')} but the weights have {patch}")
    return ViTConfig(
        img_size=grid * patch,
        patch_size=int(patch),
        embed_dim=int(embed_dim),
        depth=depth,
        num_heads=heads,
        mlp_dim=int(mlp_dim),
        act="quick_gelu" if m.group("quick") else "gelu",
        pre_norm=prefix + "norm_pre.weight" in state_dict,
    )


class QuickGELU(nn.Module):
    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return x * torch.sigmoid(QUICK_GELU_SLOPE * x)


class PatchEmbed(nn.Module):
    """Non-overlapping ``P x P`` patches -> ``(B, N, D)`` tokens, row-major over the grid."""

    def __init__(self, cfg: ViTConfig) -> None:
        super().__init__()
        self.img_size = cfg.img_size
        self.proj = nn.Conv2d(3, cfg.embed_dim, cfg.patch_size, stride=cfg.patch_size, bias=not cfg.pre_norm)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if x.shape[-2:] != (self.img_size, self.img_size):
            raise CheckpointError(
                f"the image encoder takes {self.img_size}x{self.img_size} images, got {tuple(x.shape[-2:])}"
            )
        return self.proj(x).flatten(2).transpose(1, 2)


class Attention(nn.Module):
    """Multi-head self-attention with a fused ``qkv`` projection (q, k, v stacked in that order)."""

    def __init__(self, dim: int, num_heads: int) -> None:
        super().__init__()
        self.num_heads = num_heads
        self.qkv = nn.Linear(dim, 3 * dim)
        self.proj = nn.Linear(dim, dim)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        b, n, d = x.shape
        q, k, v = self.qkv(x).reshape(b, n, 3, self.num_heads, d // self.num_heads).permute(2, 0, 3, 1, 4)
        out = F.scaled_dot_product_attention(q, k, v)  # softmax(q k^T / sqrt(d_head)) v
        return self.proj(out.transpose(1, 2).reshape(b, n, d))


class Mlp(nn.Module):
    def __init__(self, dim: int, hidden: int, act: str) -> None:
        super().__init__()
        self.fc1 = nn.Linear(dim, hidden)
        self.act = QuickGELU() if act == "quick_gelu" else nn.GELU()
        self.fc2 = nn.Linear(hidden, dim)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.fc2(self.act(self.fc1(x)))


class Block(nn.Module):
    """Pre-norm transformer block: ``x + attn(norm1(x))``, then ``x + mlp(norm2(x))``."""

    def __init__(self, cfg: ViTConfig) -> None:
        super().__init__()
        self.norm1 = nn.LayerNorm(cfg.embed_dim, eps=LAYER_NORM_EPS)
        self.attn = Attention(cfg.embed_dim, cfg.num_heads)
        self.norm2 = nn.LayerNorm(cfg.embed_dim, eps=LAYER_NORM_EPS)
        self.mlp = Mlp(cfg.embed_dim, cfg.mlp_dim, cfg.act)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = x + self.attn(self.norm1(x))
        return x + self.mlp(self.norm2(x))


class VisionTransformer(nn.Module):
    """Images ``(B, 3, S, S)`` in the encoder's input range -> tokens ``(B, 1 + N, D)`` (CLS first)."""

    def __init__(self, cfg: ViTConfig) -> None:
        super().__init__()
        if cfg.img_size % cfg.patch_size:
            raise CheckpointError(f"image size {cfg.img_size} is not a multiple of the patch size {cfg.patch_size}")
        self.cfg = cfg
        self.patch_embed = PatchEmbed(cfg)
        self.cls_token = nn.Parameter(torch.zeros(1, 1, cfg.embed_dim))
        self.pos_embed = nn.Parameter(torch.randn(1, cfg.num_patches + 1, cfg.embed_dim) * 0.02)
        self.norm_pre = nn.LayerNorm(cfg.embed_dim, eps=LAYER_NORM_EPS) if cfg.pre_norm else nn.Identity()
        self.blocks = nn.Sequential(*[Block(cfg) for _ in range(cfg.depth)])
        self.norm = nn.LayerNorm(cfg.embed_dim, eps=LAYER_NORM_EPS)
        self.head = nn.Identity()

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        tokens = self.patch_embed(x)
        cls = self.cls_token.expand(tokens.shape[0], -1, -1)
        x = torch.cat([cls, tokens], dim=1) + self.pos_embed
        x = self.blocks(self.norm_pre(x))
        return self.head(self.norm(x))

    def pooled(self, x: torch.Tensor) -> torch.Tensor:
        """The image feature ``(B, D)`` the policy conditions on: the CLS token (UMI ignores
        ``feature_aggregation`` for ViTs)."""
        return self(x)[:, 0]

    #: no output standardisation: :meth:`raw_features` is :meth:`pooled`, :meth:`standardise` the identity
    statistics: tuple[str, ...] = ()
    raw_features = pooled

    def standardise(self, features: torch.Tensor) -> torch.Tensor:
        return features
