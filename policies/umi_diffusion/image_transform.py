"""Which image transform a checkpoint's U-Net trained with, and so which to run it with.

UMI trains end to end with its random crop and colour jitter in the encoder, and applies them
at inference too (:mod:`.augment`). ``train-policy``'s frozen-encoder recipe trains the U-Net on
features of centre crops only (:func:`~.pretrain.cached_features`); run with UMI's transform,
the shipped cup policy placed no cup in 150 zero-shot episodes. Such a checkpoint says so in
``cfg.training.unet_image_transform``; files written before that key existed are recognised
by their CNN encoder's feature statistics, which only training on cached features sets.
"""

from __future__ import annotations

import logging

from policies.umi_diffusion.cnn import ConvEncoder
from policies.umi_diffusion.model import UmiDiffusionModel
from policies.umi_diffusion.spec import PolicySpec

logger = logging.getLogger(__name__)


def trained_image_transform(spec: PolicySpec, model: UmiDiffusionModel) -> str | None:
    """``"deterministic"`` or ``"umi"`` when the checkpoint tells, else None (UMI's own files)."""
    if spec.unet_image_transform is not None:
        return spec.unet_image_transform
    encoders = model.obs_encoder.key_model_map.values()
    if any(isinstance(e, ConvEncoder) and e.has_feature_statistics for e in encoders):
        return "deterministic"
    return None


def inference_image_transform(option: str, spec: PolicySpec, model: UmiDiffusionModel, source: str) -> str:
    """The mode to run: ``option`` (``"auto"``: the trained one, UMI's when unknown); a choice
    that differs from what the U-Net trained with is logged as a warning."""
    trained = trained_image_transform(spec, model)
    if option == "auto":
        return trained or "umi"
    if trained is not None and option != trained:
        logger.warning(
            "augmentation=%r, but %s's U-Net trained on %r images (%s): its samples will be off (the shipped "
            "cup policy with 'umi' placed no cup in 150 episodes); use augmentation=%r or 'auto'",
            option, source, trained,
            "a frozen encoder's cached centre-crop features" if trained == "deterministic" else "UMI's transform",
            trained,
        )  # fmt: skip
    return option
