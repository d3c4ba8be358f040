"""The image encoder of a policy: a CLIP ViT (:mod:`.vit`, UMI's) or the small CNN (:mod:`.cnn`).

One place decides which, from the UMI config's ``obs_encoder.model_name``; both expose
``pooled(images (N, 3, S, S)) -> (N, feature_dim)``, which is
``standardise(raw_features(images))``, and ``statistics``: the names of the buffers
``standardise`` uses (the CNN's ``feature_mean`` / ``feature_std``; none for the ViT).
"""

from __future__ import annotations

import torch
from torch import nn

from core.errors import CheckpointError
from policies.umi_diffusion.cnn import CNN_MODEL_NAME, CnnConfig, ConvEncoder, cnn_config
from policies.umi_diffusion.vit import VisionTransformer, ViTConfig, vit_config

EncoderConfig = ViTConfig | CnnConfig


def is_cnn(model_name: str) -> bool:
    return model_name == CNN_MODEL_NAME


def encoder_config(model_name: str, state_dict: dict[str, torch.Tensor], prefix: str, img_size: int) -> EncoderConfig:
    """The architecture the weights under ``prefix`` and the model name describe."""
    if is_cnn(model_name):
        return cnn_config(model_name, state_dict, prefix, img_size)
    return vit_config(model_name, state_dict, prefix)


def build_encoder(cfg: EncoderConfig) -> nn.Module:
    return ConvEncoder(cfg) if isinstance(cfg, CnnConfig) else VisionTransformer(cfg)


def encoder_to_dict(cfg: EncoderConfig) -> dict:
    return {"kind": "cnn" if isinstance(cfg, CnnConfig) else "vit", **cfg.to_dict()}


def encoder_from_dict(d: dict) -> EncoderConfig:
    d = dict(d)
    kind = d.pop("kind", "vit")
    if kind == "cnn":
        return CnnConfig(**(d | {"channels": tuple(d["channels"]), "kernels": tuple(d["kernels"])}))
    if kind == "vit":
        return ViTConfig(**d)
    raise CheckpointError(f"image encoder kind {kind!r} is not supported (vit, cnn)")
