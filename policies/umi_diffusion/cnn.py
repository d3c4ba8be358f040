"""A small convolutional image encoder with spatial-softmax keypoints: the CPU-trainable option.

UMI fine-tunes a *pretrained* CLIP ViT. Without those weights a ViT trained from scratch on a
few dozen demonstrations does not learn where the objects are: on the cup demonstrations a
width-48 ViT regressing the first 0.75 s of motion from the first image reached a correlation
of 0.3 after 400 steps, this encoder 0.99 (0.98 on held-out episodes), and inside the diffusion
policy the ViT's CLS feature varied by 2e-4 across scenes. Convolutions with spatial-softmax
keypoints (as in Diffusion Policy's image encoders) carry the image position directly.

Architecture (``model_name`` :data:`CNN_MODEL_NAME` in the UMI config's ``obs_encoder``)::

    layers.i.conv   Conv2d(k_i, stride 2, padding k_i // 2)   for all but the last layer
    layers.i.norm   GroupNorm(C_i // 8 groups) + ReLU          for all but the last layer
    layers.-1.conv  Conv2d(3x3, stride 1, padding 1): C keypoint maps (no norm, no ReLU)
    spatial softmax: per map, the expected (x, y) in [-1, 1] under softmax(map)
    (k - feature_mean) / feature_std   fixed buffers (0 and 1 unless set)

Input ``(N, 3, S, S)`` floats in [0, 1]; output ``(N, 2 C)``: ``[x_1..x_C, y_1..y_C]``,
standardised by the buffers ``feature_mean`` / ``feature_std`` ``(2C,)``. Keypoints of a
trained encoder move by a few hundredths between scenes; the pre-training recipe
(:mod:`.pretrain`) sets the buffers from the data so that the U-Net's conditioning sees
unit-variance features, as the normaliser gives it for the low-dim observations. The
architecture is read back from the weights' shapes (:func:`cnn_config`); the image size comes
from the checkpoint's ``shape_meta``.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import torch
from torch import nn

from core.errors import CheckpointError

CNN_MODEL_NAME = "cnn_spatial_softmax"
#: channels per GroupNorm group
CHANNELS_PER_GROUP = 8


@dataclass(frozen=True)
class CnnConfig:
    """Layer widths and kernel sizes; ``img_size`` [px] is what the policy feeds it."""

    img_size: int = 96
    channels: tuple[int, ...] = (32, 64, 64, 64)
    kernels: tuple[int, ...] = (5, 3, 3, 3)

    @property
    def feature_dim(self) -> int:
        return 2 * self.channels[-1]

    def to_dict(self) -> dict:
        d = asdict(self)
        d["channels"], d["kernels"] = list(self.channels), list(self.kernels)
        return d


class _ConvLayer(nn.Module):
    def __init__(self, c_in: int, c_out: int, kernel: int, last: bool) -> None:
        super().__init__()
        self.conv = nn.Conv2d(c_in, c_out, kernel, stride=1 if last else 2, padding=kernel // 2)
        self.norm = None if last else nn.GroupNorm(max(1, c_out // CHANNELS_PER_GROUP), c_out)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = self.conv(x)
        return x if self.norm is None else torch.relu(self.norm(x))


def spatial_softmax(maps: torch.Tensor) -> torch.Tensor:
    """``(N, C, H, W)`` maps -> ``(N, 2C)`` expected ``[x..., y...]`` (pixel centres, -1 .. 1)."""
    n, c, h, w = maps.shape
    attention = torch.softmax(maps.reshape(n, c, h * w), dim=-1).reshape(n, c, h, w)
    xs = torch.linspace(-1.0, 1.0, w, dtype=maps.dtype, device=maps.device)
    ys = torch.linspace(-1.0, 1.0, h, dtype=maps.dtype, device=maps.device)
    return torch.cat([(attention.sum(dim=2) * xs).sum(-1), (attention.sum(dim=3) * ys).sum(-1)], dim=-1)


class ConvEncoder(nn.Module):
    """See the module docstring."""

    #: the buffers :meth:`standardise` uses (the feature cache leaves them out of its digest)
    statistics: tuple[str, ...] = ("feature_mean", "feature_std")

    def __init__(self, cfg: CnnConfig) -> None:
        super().__init__()
        if len(cfg.channels) != len(cfg.kernels) or len(cfg.channels) < 2:
            raise CheckpointError(f"CNN encoder needs >= 2 layers with a kernel each, got {cfg}")
        self.cfg = cfg
        widths = (3, *cfg.channels)
        self.layers = nn.ModuleList(
            _ConvLayer(widths[i], widths[i + 1], k, last=i == len(cfg.kernels) - 1) for i, k in enumerate(cfg.kernels)
        )
        self.register_buffer("feature_mean", torch.zeros(cfg.feature_dim))
        self.register_buffer("feature_std", torch.ones(cfg.feature_dim))

    @torch.no_grad()
    def set_feature_statistics(self, mean: torch.Tensor, std: torch.Tensor) -> None:
        """Standardise the output with these ``(2C,)`` keypoint statistics (of unstandardised features)."""
        if torch.any(std <= 0):
            raise CheckpointError("feature standard deviations must be positive")
        self.feature_mean.copy_(mean)
        self.feature_std.copy_(std)

    @property
    def has_feature_statistics(self) -> bool:
        """Whether the statistics were set (only training on cached features sets them)."""
        return bool(torch.any(self.feature_mean != 0) or torch.any(self.feature_std != 1))

    def raw_features(self, x: torch.Tensor) -> torch.Tensor:
        """The keypoints ``(N, 2C)`` before :meth:`standardise` (what the image alone decides)."""
        size = self.cfg.img_size
        if x.shape[-2:] != (size, size):
            raise CheckpointError(f"the image encoder takes {size}x{size} images, got {tuple(x.shape[-2:])}")
        for layer in self.layers:
            x = layer(x)
        return spatial_softmax(x)

    def standardise(self, keypoints: torch.Tensor) -> torch.Tensor:
        """``(keypoints - feature_mean) / feature_std``, ``(..., 2C)``."""
        return (keypoints - self.feature_mean) / self.feature_std

    def pooled(self, x: torch.Tensor) -> torch.Tensor:
        """The image feature ``(N, 2C)`` the policy conditions on."""
        return self.standardise(self.raw_features(x))

    forward = pooled


def cnn_config(model_name: str, state_dict: dict[str, torch.Tensor], prefix: str, img_size: int) -> CnnConfig:
    """The architecture the weights under ``prefix`` describe (see the module docstring)."""
    if model_name != CNN_MODEL_NAME:
        raise CheckpointError(f"image encoder {model_name!r} is not the CNN encoder {CNN_MODEL_NAME!r}")
    channels, kernels = [], []
    while f"{prefix}layers.{len(channels)}.conv.weight" in state_dict:
        w = state_dict[f"{prefix}layers.{len(channels)}.conv.weight"]
        channels.append(int(w.shape[0]))
        kernels.append(int(w.shape[-1]))
    if len(channels) < 2:
        raise CheckpointError(f"the CNN encoder weights under {prefix!r} have {len(channels)} conv layers; expected >= 2")
    return CnnConfig(img_size=int(img_size), channels=tuple(channels), kernels=tuple(kernels))
