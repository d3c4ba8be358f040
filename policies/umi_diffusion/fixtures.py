"""Small checkpoints in exactly the UMI layout, for tests, demos and benchmarks.

:func:`write_fixture_checkpoint` writes what a UMI training run saves --
``torch.save({"cfg": DictConfig (UMI structure, unresolved ${...}), "state_dicts": {"model",
"ema_model"}, "pickles": {...}})`` through the dill-compatible pickler -- with the same
state-dict names and random weights at a size that runs on a CPU in milliseconds.

:data:`TINY_VIT` is the CPU-size image encoder: a CLIP ViT of width 24, 2 blocks, 3 heads,
32 px patches on 224 px images (49 patches); the U-Net has levels 8/16/32 and an 8-wide step
embedding (about 0.17 M parameters in all). Its name ``vit_tiny_patch32_clip_224`` follows
timm's naming so that the head count is read the same way as for real checkpoints.
:data:`SIZES` lists the sizes :mod:`.train` can train (``small`` is the CPU-trainable one).

Run ``python -m policies.umi_diffusion.fixtures OUT.ckpt`` to write one.
"""

from __future__ import annotations

import argparse
import os
import pickle
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import torch
from omegaconf import OmegaConf

from policies.umi_diffusion.checkpoint_writer import write_umi_checkpoint
from policies.umi_diffusion.cnn import CNN_MODEL_NAME, CnnConfig
from policies.umi_diffusion.encoder import EncoderConfig
from policies.umi_diffusion.interpolation import resolve_config
from policies.umi_diffusion.model import UmiDiffusionModel
from policies.umi_diffusion.spec import PolicySpec
from policies.umi_diffusion.umi_config import make_umi_cfg
from policies.umi_diffusion.vit import VIT_B16_CLIP_224, ViTConfig

TINY_VIT_NAME = "vit_tiny_patch32_clip_224"
TINY_VIT = ViTConfig(img_size=224, patch_size=32, embed_dim=24, depth=2, num_heads=3, mlp_dim=96)
UMI_VIT_NAME = "vit_base_patch16_clip_224.openai"


@dataclass(frozen=True)
class PolicySize:
    """A network size: the image encoder (``obs_encoder.model_name`` and architecture; its
    ``img_size`` is replaced by the data's) and the U-Net."""

    encoder_name: str
    encoder: EncoderConfig
    down_dims: tuple[int, ...]
    step_embed_dim: int


#: size name -> network. ``tiny``: a ViT for tests (too narrow to learn a task); ``small``: the
#: CNN encoder (:mod:`.cnn`: a ViT trained from scratch does not learn where objects are) and a
#: 16/32/64 U-Net, trains on a CPU; ``compact``: the same CNN and a 32/64/128 U-Net (1.4 M
#: parameters, about 2x slower per step than ``small``, a third of ``medium``'s time);
#: ``medium``: a 64/128/256 U-Net (4.6 M parameters: a 40 MB checkpoint); ``umi``: ViT-B/16
#: CLIP and the 256/512/1024 U-Net with a 128-wide step embedding
SIZES = {
    "tiny": PolicySize(TINY_VIT_NAME, TINY_VIT, (8, 16, 32), 8),
    "small": PolicySize(CNN_MODEL_NAME, CnnConfig(img_size=224), (16, 32, 64), 32),
    "compact": PolicySize(CNN_MODEL_NAME, CnnConfig(img_size=224), (32, 64, 128), 64),
    "medium": PolicySize(CNN_MODEL_NAME, CnnConfig(img_size=224), (64, 128, 256), 64),
    "umi": PolicySize(UMI_VIT_NAME, VIT_B16_CLIP_224, (256, 512, 1024), 128),
}

#: plausible per-field ranges for the random normalisers: (low, high) of the training data
_FIELD_RANGES = {
    "robot0_eef_pos": (-0.3, 0.3),
    "robot0_gripper_width": (0.0, 0.085),
    "action_pos": (-0.2, 0.2),
    "action_width": (0.0, 0.085),
}


def fixture_cfg(size: str = "tiny", **cfg_kwargs: Any):
    """The UMI config of a fixture: ``"tiny"`` (tests), ``"small"`` (CPU training) or ``"umi"``
    (ViT-B/16, UMI's U-Net)."""
    net = SIZES[size]
    kwargs = {"model_name": net.encoder_name, "down_dims": net.down_dims, "diffusion_step_embed_dim": net.step_embed_dim}
    kwargs |= cfg_kwargs
    return make_umi_cfg(**kwargs)


def fixture_spec(size: str = "tiny", **cfg_kwargs: Any) -> PolicySpec:
    """The :class:`PolicySpec` of a fixture config (see :func:`fixture_cfg`)."""
    cfg = fixture_cfg(size, **cfg_kwargs)
    resolved = resolve_config(OmegaConf.to_container(cfg, resolve=False))
    image = int(cfg_kwargs.get("image_size", 224))
    return PolicySpec.from_config(resolved, replace(SIZES[size].encoder, img_size=image))


def _fit_normalizer(model: UmiDiffusionModel) -> None:
    """Give the normaliser UMI-like values: range-normalised positions/widths, identity rotations."""
    with torch.no_grad():
        for name, field in model.normalizer.params_dict.items():
            dim = field.scale.numel()
            lo, hi = torch.zeros(dim), torch.ones(dim)
            if name in _FIELD_RANGES:
                lo[:], hi[:] = _FIELD_RANGES[name]
            if name == "action":
                lo[:3], hi[:3] = _FIELD_RANGES["action_pos"]
                lo[3:9], hi[3:9] = -1.0, 1.0
                lo[9:], hi[9:] = _FIELD_RANGES["action_width"]
            if name == "camera0_rgb" or "rot" in name or name == "action":
                scale, offset = torch.ones(dim), torch.zeros(dim)
            else:
                scale = 2.0 / (hi - lo)
                offset = -1.0 - scale * lo
            if name == "action":  # positions and width range-normalised, rot6d identity
                scale[:3], offset[:3] = 2.0 / (hi[:3] - lo[:3]), -1.0 - 2.0 / (hi[:3] - lo[:3]) * lo[:3]
                scale[9:], offset[9:] = 2.0 / (hi[9:] - lo[9:]), -1.0 - 2.0 / (hi[9:] - lo[9:]) * lo[9:]
            field.scale.copy_(scale)
            field.offset.copy_(offset)
            stats = {"min": lo, "max": hi, "mean": (lo + hi) / 2, "std": (hi - lo) / 12**0.5}
            for stat, value in stats.items():
                if stat in field.input_stats:
                    field.input_stats[stat].copy_(value)


def fixture_state_dicts(spec: PolicySpec, seed: int = 0) -> dict[str, dict[str, torch.Tensor]]:
    """``{"model", "ema_model"}`` of a randomly initialised network (EMA = a perturbed copy)."""
    torch.manual_seed(seed)
    model = UmiDiffusionModel(spec)
    _fit_normalizer(model)
    sd = {k: v.detach().clone() for k, v in model.state_dict().items()}
    g = torch.Generator().manual_seed(seed + 1)
    ema = {
        k: v + 0.01 * v.std().nan_to_num(0.0) * torch.randn(v.shape, generator=g) if k.startswith("model.") else v.clone()
        for k, v in sd.items()
    }
    return {"model": sd, "ema_model": ema}


def write_fixture_checkpoint(
    path: str | os.PathLike,
    size: str = "tiny",
    seed: int = 0,
    *,
    drop_keys: tuple[str, ...] = (),
    extra_payload: dict[str, Any] | None = None,
    pickles: dict[str, bytes] | None = None,
    **cfg_kwargs: Any,
) -> Path:
    """Write a UMI-layout checkpoint with random weights.

    ``drop_keys`` removes parameters from both state dicts (to test strict loading);
    ``extra_payload`` adds top-level entries to the pickled dict (to test the unpickler);
    ``pickles`` replaces the default ``{"global_step": ..., "epoch": ...}`` byte strings;
    ``cfg_kwargs`` go to :func:`~.umi_config.make_umi_cfg`.
    """
    cfg = fixture_cfg(size, **cfg_kwargs)
    spec = fixture_spec(size, **cfg_kwargs)
    state_dicts = fixture_state_dicts(spec, seed)
    for sd in state_dicts.values():
        for key in drop_keys:
            sd.pop(key)
    if pickles is None:
        pickles = {"global_step": pickle.dumps(0, protocol=2), "epoch": pickle.dumps(0, protocol=2)}
    return write_umi_checkpoint(path, cfg, state_dicts, pickles, extra_payload)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description="write a random-weight UMI-layout checkpoint")
    parser.add_argument("out", type=Path)
    parser.add_argument("--size", choices=tuple(SIZES), default="tiny")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    print(write_fixture_checkpoint(args.out, args.size, args.seed))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
