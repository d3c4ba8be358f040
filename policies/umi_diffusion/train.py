"""Train a UMI-architecture diffusion policy on a UMI-layout dataset; save it as a UMI ``.ckpt``.

``train_policy(dataset, out)`` reproduces UMI's recipe at a configurable size:

* architecture: image encoder + ConditionalUnet1D at one of
  :data:`~.fixtures.SIZES`: ``"tiny"`` (tests), ``"small"`` (CPU: the spatial-softmax CNN of
  :mod:`.cnn`, U-Net 16/32/64) or ``"umi"`` (ViT-B/16 CLIP, 256/512/1024), randomly
  initialised (no pretrained CLIP weights here);
* normaliser fitted like UMI's dataset: positions and gripper widths range-normalised to
  [-1, 1], images identity; rotations (rot6d, in the actions and the observations) identity as
  in UMI (``rotation_normalizer="identity"``) or, by default, range-normalised too
  (``"range"``, each dimension's span taken as at least :data:`ROTATION_MIN_SPAN`). With the
  identity the rot6d errors weigh little in the loss (simulated demonstrations turn the TCP
  about one axis only: the rot6d dimensions span 0.0-0.3), and a CPU-size policy's small
  rotation bias at step 0, compounded at every re-plan, tilts the gripper over within seconds;
* loss: MSE with input perturbation 0.1 (:meth:`~.model.UmiDiffusionModel.compute_loss`), the
  encoder's random crop + colour jitter applied to training images. The target is the noise
  (``prediction_type="epsilon"``, UMI's setting) or the clean action chunk (``"sample"``, the
  other setting of the same scheduler). At CPU budgets ``"sample"`` is far better: on one
  demonstration, 1,500 steps of the small U-Net give DDIM samples 1.0 cm from the demonstrated
  positions with ``"sample"`` and 12 cm with ``"epsilon"`` (whose samples need a converged
  noise predictor at the small-noise end);
* AdamW (lr 3e-4, betas 0.95/0.999, weight decay 1e-6), linear warm-up then cosine decay;
* EMA of the weights with UMI's schedule ``decay = 1 - (1 + step)^-0.75`` capped at 0.9999
  (non-trainable parameters such as the normaliser are copied);
* output: ``{"cfg", "state_dicts": {"model", "ema_model"}, "pickles"}`` with UMI's config
  structure (:mod:`.umi_config`), loadable by this plugin and laid out like UMI's files.
"""

from __future__ import annotations

import argparse
import copy
import math
import os
import pickle
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import torch
from omegaconf import OmegaConf

from core.errors import ConfigError
from policies.umi_diffusion.augment import ImageTransform
from policies.umi_diffusion.checkpoint_writer import write_umi_checkpoint
from policies.umi_diffusion.convert import slim_weights
from policies.umi_diffusion.dataset import make_sample, open_datasets, sample_batch
from policies.umi_diffusion.feature_cache import FeatureCache
from policies.umi_diffusion.fixtures import SIZES, fixture_cfg
from policies.umi_diffusion.interpolation import resolve_config
from policies.umi_diffusion.loader import load_model
from policies.umi_diffusion.model import UmiDiffusionModel
from policies.umi_diffusion.pretrain import (
    CachedSamples,
    cached_features,
    parse_objects,
    pretrain_encoder,
    pretrain_encoder_on_views,
    standardise_features,
)
from policies.umi_diffusion.spec import PolicySpec
from policies.umi_diffusion.vit import ViTConfig

#: UMI's EMA schedule (``cfg.ema``): decay = 1 - (1 + step / inv_gamma)^-power, clipped
EMA_POWER, EMA_INV_GAMMA, EMA_MAX_DECAY = 0.75, 1.0, 0.9999
#: AdamW settings of UMI's config
LR, BETAS, ADAM_EPS, WEIGHT_DECAY = 3.0e-4, (0.95, 0.999), 1.0e-8, 1.0e-6
#: what the denoiser predicts (``noise_scheduler.prediction_type``)
PREDICTION_TYPES = ("sample", "epsilon")
#: how rotation dimensions are normalised (see the module docstring)
ROTATION_NORMALIZERS = ("range", "identity")
#: smallest span [rot6d units] a range-normalised rotation dimension is given
ROTATION_MIN_SPAN = 0.1
#: a data range narrower than this is treated as constant (UMI's range_eps)
RANGE_EPS = 1e-7


@dataclass
class TrainResult:
    checkpoint: Path
    losses: list[float] = field(default_factory=list)
    steps: int = 0
    seconds: float = 0.0


def _range_params(x: np.ndarray, min_span: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """UMI's range normaliser to [-1, 1] (a constant dimension is centred instead); a span
    under ``min_span`` is widened to it about its centre."""
    lo, hi = x.min(axis=0), x.max(axis=0)
    widen = np.maximum(min_span - (hi - lo), 0.0) / 2.0
    lo, hi = lo - widen, hi + widen
    span = hi - lo
    flat = span < RANGE_EPS
    scale = np.where(flat, 1.0, 2.0 / np.where(flat, 1.0, span))
    offset = np.where(flat, -lo, -1.0 - scale * lo)
    return scale, offset


def fit_normalizer(
    model: UmiDiffusionModel,
    samples: list[tuple[dict[str, np.ndarray], np.ndarray]],
    rotation_normalizer: str = "range",
) -> None:
    """Set the normaliser from training samples (see the module docstring)."""
    if rotation_normalizer not in ROTATION_NORMALIZERS:
        raise ConfigError(f"rotation_normalizer must be one of {', '.join(ROTATION_NORMALIZERS)}, got {rotation_normalizer!r}")
    rotations = rotation_normalizer == "range"
    spec = model.spec
    with torch.no_grad():
        for name, fieldn in model.normalizer.params_dict.items():
            if name == "action":
                x = np.concatenate([a for _, a in samples])
            elif spec.key(name).kind == "rgb":
                x = np.array([[0.0], [1.0]])
            else:
                x = np.concatenate([o[name] for o, _ in samples])
            scale, offset = np.ones(x.shape[-1]), np.zeros(x.shape[-1])
            if name == "action":
                for sl in (slice(0, 3), slice(9, 10)):
                    scale[sl], offset[sl] = _range_params(x[:, sl])
                if rotations:
                    scale[3:9], offset[3:9] = _range_params(x[:, 3:9], ROTATION_MIN_SPAN)
            elif name in ("robot0_eef_pos", "robot0_gripper_width", "robot0_eef_pos_wrt_start"):
                scale, offset = _range_params(x)
            elif rotations and "_rot_" in name:
                scale, offset = _range_params(x, ROTATION_MIN_SPAN)
            fieldn.scale.copy_(torch.as_tensor(scale, dtype=torch.float32))
            fieldn.offset.copy_(torch.as_tensor(offset, dtype=torch.float32))
            stats = {"min": x.min(0), "max": x.max(0), "mean": x.mean(0), "std": x.std(0)}
            for stat in fieldn.input_stats:
                fieldn.input_stats[stat].copy_(torch.as_tensor(stats[stat], dtype=torch.float32))


@torch.no_grad()
def ema_update(ema: torch.nn.Module, model: torch.nn.Module, step: int) -> float:
    """One EMA step (UMI's ``EMAModel``); returns the decay used."""
    decay = min(max(1.0 - (1.0 + step / EMA_INV_GAMMA) ** -EMA_POWER, 0.0), EMA_MAX_DECAY)
    for p_ema, p in zip(ema.parameters(), model.parameters()):
        if p.requires_grad:
            p_ema.mul_(decay).add_(p.detach(), alpha=1.0 - decay)
        else:
            p_ema.copy_(p.detach())
    return decay


def _save(out, cfg, model: UmiDiffusionModel, ema: UmiDiffusionModel, step: int, slim: bool = False) -> None:
    """UMI's payload; ``slim``: only ``ema_model`` (the weights the policy runs, ``cfg.training.use_ema``),
    its parameters as float16, a quarter of the size (the loader casts them back to float32)."""
    pickles = {"global_step": pickle.dumps(step, protocol=2), "epoch": pickle.dumps(0, protocol=2)}
    weights = {"ema_model": slim_weights(ema)} if slim else {"model": model.state_dict(), "ema_model": ema.state_dict()}
    write_umi_checkpoint(out, cfg, weights, pickles)


def copy_encoder(model: UmiDiffusionModel, checkpoint: str | os.PathLike, device: torch.device) -> None:
    """Load ``checkpoint``'s image encoder into ``model``'s; errors name the mismatch. The weights
    the checkpoint's policy runs are used (``ema_model`` when it has one: a frozen encoder is the
    same in both, and a slim checkpoint has only that one)."""
    donor, _ = load_model(checkpoint, device, "auto")
    _load_into(model.obs_encoder, donor.obs_encoder, f"the encoder of {checkpoint}", "the same --size and image size")


def copy_policy(model: UmiDiffusionModel, checkpoint: str | os.PathLike, device: torch.device) -> None:
    """Load the whole policy ``checkpoint`` runs into ``model``: encoder and its feature
    statistics, U-Net and normaliser (fine-tuning starts from where that training ended)."""
    donor, donor_spec = load_model(checkpoint, device, "auto")
    ours, theirs = model.spec.scheduler.prediction_type, donor_spec.scheduler.prediction_type
    if ours != theirs:
        raise ConfigError(f"{checkpoint} predicts the {theirs}, this training the {ours}: give --prediction-type {theirs}")
    _load_into(model, donor, str(checkpoint), "the same --size, image size, observation horizons and --condition-mlp-dim")


def _load_into(target: torch.nn.Module, donor: torch.nn.Module, what: str, fix: str) -> None:
    try:
        target.load_state_dict(donor.state_dict(), strict=True)
    except RuntimeError as exc:
        raise ConfigError(
            f"{what} does not fit this policy ({exc.__class__.__name__}: {str(exc).splitlines()[0]}); "
            f"use a checkpoint trained with {fix}"
        ) from exc


def train_policy(
    dataset: str | os.PathLike | Sequence[str | os.PathLike],
    out: str | os.PathLike,
    *,
    steps: int = 1000,
    batch_size: int = 16,
    size: str = "tiny",
    lr: float = LR,
    warmup_steps: int | None = None,
    device: str = "cpu",
    seed: int = 0,
    prediction_type: str = "sample",
    rotation_normalizer: str = "range",
    save_every: int | None = None,
    slim: bool = False,
    encoder_pretrain_steps: int = 0,
    encoder_pretrain_batch_size: int = 32,
    encoder_pretrain_augmentation: str = "umi",
    encoder_pretrain_rotations: bool = False,
    encoder_pretrain_objects: str | None = None,
    encoder_pretrain_views: Sequence[str | os.PathLike] = (),
    image_obs_horizon: int = 2,
    low_dim_obs_horizon: int = 2,
    low_dim_noise: float = 0.0,
    condition_mlp_dim: int = 0,
    use_commands: bool = True,
    encoder_from: str | os.PathLike | None = None,
    init_from: str | os.PathLike | None = None,
    feature_cache: str | os.PathLike | None = None,
    log_every: int = 50,
    log: Callable[[str], None] | None = print,
) -> TrainResult:
    """Train on ``dataset`` (UMI zarr layout, see :mod:`.dataset`) and write the UMI checkpoint ``out``
    (also every ``save_every`` steps, so a long run can be evaluated or stopped early); ``slim``
    writes only the EMA weights, parameters in float16 (see :func:`_save`), to ship.

    With ``encoder_pretrain_steps`` the encoder is first pre-trained on the demonstrations' key
    poses (and ``encoder_pretrain_objects``, :func:`~.pretrain.parse_objects`: the simulator's
    object poses), then frozen, and the diffusion steps train on its cached features
    (:mod:`.pretrain`); 0 is UMI's end-to-end recipe. With ``encoder_pretrain_views`` (datasets of
    ``mobilize collect-views``) that stage trains the image encoder on those views' object poses
    instead (:func:`~.pretrain.pretrain_encoder_on_views`). ``low_dim_noise`` adds Gaussian noise of that standard
    deviation (normalised units) to the low-dim observations of every training sample, so the
    policy does not lean on details of its proprioceptive history that differ at deployment.
    ``condition_mlp_dim > 0`` puts a two-layer MLP of that width on the global condition before
    the U-Net's FiLM projections (``policy.global_cond_mlp_dim``, :mod:`.unet`), so the actions
    can depend on products of observations; 0 is UMI's U-Net.

    ``dataset`` may be several datasets (their episodes are pooled, e.g. demonstrations and
    DAgger rounds). Their expert commands are the actions when all have them and
    ``use_commands`` is set (:mod:`.expert_commands`), else the measured poses, as UMI.
    ``encoder_from`` (a checkpoint of the same size) supplies a pre-trained image encoder: it is
    copied, frozen and the U-Net trains on its cached features, with no pre-training stage.
    ``init_from`` (a checkpoint of the same size, image size, horizons and prediction type; a
    ``slim`` one will do) fine-tunes that policy: its whole network, normaliser and encoder's
    feature statistics included, is the starting point; the encoder stays frozen and the U-Net
    trains on its cached features (e.g. one more DAgger round without the earlier rounds' data).
    ``feature_cache`` (a directory, :mod:`.feature_cache`) keeps the frozen encoder's features
    of every episode on disk and reads back those an earlier training with the same encoder
    computed. With ``encoder_from`` or ``init_from`` the camera frames are not held in memory:
    each episode's are read from disk once, for its features. ``steps = 0`` with
    ``encoder_pretrain_steps`` is the encoder-only mode: the checkpoint holds the pre-trained
    encoder and an untrained U-Net, to be probed or to seed ``encoder_from``."""
    if steps < 0:
        raise ConfigError(f"steps must be >= 0, got {steps}")
    if steps == 0 and not encoder_pretrain_steps:
        raise ConfigError("steps = 0 trains nothing: it is the encoder-only mode, for use with encoder_pretrain_steps "
                          "(the checkpoint then seeds encoder_from); give steps > 0 to train the U-Net")  # fmt: skip
    if low_dim_noise < 0:
        raise ConfigError(f"low_dim_noise must be >= 0, got {low_dim_noise}")
    if condition_mlp_dim < 0:
        raise ConfigError(f"condition_mlp_dim must be >= 0 (0: UMI's U-Net, no MLP), got {condition_mlp_dim}")
    if save_every is not None and save_every < 1:
        raise ConfigError(f"save_every must be a positive number of steps, got {save_every}")
    if size not in SIZES:
        raise ConfigError(f"size must be one of {', '.join(SIZES)}, got {size!r}")
    if encoder_from is not None and encoder_pretrain_steps:
        raise ConfigError("encoder_from copies a pre-trained encoder: set encoder_pretrain_steps to 0 with it")
    if init_from is not None and (encoder_from is not None or encoder_pretrain_steps):
        raise ConfigError("init_from starts from a whole policy, its encoder included: leave encoder_from and "
                          "encoder_pretrain_steps out")  # fmt: skip
    if feature_cache is not None and not (steps and (encoder_pretrain_steps or encoder_from or init_from)):
        raise ConfigError("feature_cache keeps a frozen encoder's features: use it with steps > 0 and one of "
                          "encoder_from, init_from or encoder_pretrain_steps (end-to-end training caches nothing)")
    if init_from is not None and not steps:
        raise ConfigError("init_from fine-tunes the U-Net: give steps > 0")
    objects = parse_objects(encoder_pretrain_objects)
    if objects and not encoder_pretrain_steps:
        raise ConfigError("encoder_pretrain_objects are targets of the pre-training stage: set encoder_pretrain_steps too")
    views_paths = list(encoder_pretrain_views)
    if views_paths and not (encoder_pretrain_steps and objects):
        raise ConfigError("encoder_pretrain_views are pre-trained on their object poses: set encoder_pretrain_steps and "
                          "encoder_pretrain_objects too")  # fmt: skip
    t0 = time.perf_counter()
    paths = [dataset] if isinstance(dataset, (str, os.PathLike)) else list(dataset)
    # a frozen encoder reads each episode's frames once, for its features: they stay on disk
    frozen_only = steps and not encoder_pretrain_steps and (encoder_from is not None or init_from is not None)
    ds = open_datasets(paths, images="disk" if frozen_only else True)
    if not use_commands:
        ds = replace(ds, commanded_T_task_tcp=None, commanded_gripper_width=None)
    if log is not None:
        source = "the expert's commanded poses" if ds.commanded_T_task_tcp is not None else "the measured poses (UMI)"
        log(f"{len(ds.episode_ends)} episodes, {len(ds)} frames from {len(paths)} dataset(s); actions from {source}")
    image = int(ds.images.shape[1])
    encoder = replace(SIZES[size].encoder, img_size=image)
    if isinstance(encoder, ViTConfig) and image % encoder.patch_size:
        raise ConfigError(f"dataset images are {image} px, not a multiple of the ViT patch ({encoder.patch_size} px)")
    if prediction_type not in PREDICTION_TYPES:
        raise ConfigError(f"prediction_type must be one of {', '.join(PREDICTION_TYPES)}, got {prediction_type!r}")
    if image_obs_horizon < 1 or low_dim_obs_horizon < 1:
        raise ConfigError(f"observation horizons must be >= 1, got {image_obs_horizon} (image), {low_dim_obs_horizon} (low-dim)")
    cfg = fixture_cfg(size, image_size=image, dataset_path=",".join(map(str, paths)), prediction_type=prediction_type,
                      img_obs_horizon=image_obs_horizon, low_dim_obs_horizon=low_dim_obs_horizon,
                      global_cond_mlp_dim=condition_mlp_dim)  # fmt: skip
    cfg.training.device, cfg.training.seed, cfg.training.max_train_steps = device, seed, steps
    spec = PolicySpec.from_config(resolve_config(OmegaConf.to_container(cfg, resolve=False)), encoder, source=str(paths[0]))
    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    gen = torch.Generator().manual_seed(seed)
    dev = torch.device(device)
    model = UmiDiffusionModel(spec, ImageTransform(spec.augment, "umi", torch.Generator().manual_seed(seed + 1)))
    bounds = ds.episode_bounds()
    fit_idx = rng.choice(len(ds), size=min(len(ds), 2048), replace=False)
    fit_normalizer(model, [make_sample(ds, spec, int(i), bounds) for i in fit_idx], rotation_normalizer)
    model.to(dev).train()
    cached = None
    if encoder_pretrain_steps or encoder_from is not None or init_from is not None:
        if init_from is not None:
            copy_policy(model, init_from, dev)
            if log is not None:
                log(f"fine-tuning {init_from}: its normaliser and frozen encoder are kept")
        elif encoder_from is not None:
            copy_encoder(model, encoder_from, dev)
        elif views_paths:
            views = open_datasets(views_paths)
            if views.images.shape[1:] != ds.images.shape[1:]:
                raise ConfigError(f"views are {views.images.shape[1:]} images, the demonstrations {ds.images.shape[1:]}: "
                                  "collect them with one --image-size")  # fmt: skip
            if log is not None:
                log(f"pre-training the image encoder on {len(views)} views from {len(views_paths)} dataset(s)")
            pretrain_encoder_on_views(model, views, objects, steps=encoder_pretrain_steps,
                                      batch_size=encoder_pretrain_batch_size, rng=rng, device=dev, log=log,
                                      augmentation=encoder_pretrain_augmentation)  # fmt: skip
            del views  # the views are not needed again: free their memory before caching features
        else:
            pretrain_encoder(model, ds, steps=encoder_pretrain_steps, batch_size=encoder_pretrain_batch_size, rng=rng,
                             device=dev, log=log, augmentation=encoder_pretrain_augmentation,
                             rotations=encoder_pretrain_rotations,
                             objects=objects)  # fmt: skip
        model.obs_encoder.requires_grad_(False)
        if steps:  # (encoder-only mode: no U-Net training, nothing to cache)
            cache = None if feature_cache is None else FeatureCache(feature_cache)
            features = cached_features(model, ds, dev, log=log, cache=cache)
            if init_from is None:  # (a fine-tuned U-Net keeps the statistics it was trained with)
                features = standardise_features(model, features)
            cached = CachedSamples(model, ds, features, log=log)
            # what UMI's keys say of this recipe, and what the U-Net saw (the policy's "auto" reads it)
            cfg.policy.obs_encoder.frozen = True
            cfg.training.freeze_encoder = True
            cfg.training.unet_image_transform = "deterministic"
    ema = copy.deepcopy(model).eval()
    params = [p for p in model.parameters() if p.requires_grad]
    opt = torch.optim.AdamW(params, lr=lr, betas=BETAS, eps=ADAM_EPS, weight_decay=WEIGHT_DECAY)
    warmup = min(500, steps // 10) if warmup_steps is None else warmup_steps

    def lr_factor(step: int) -> float:
        if step < warmup:
            return (step + 1) / warmup
        return 0.5 * (1.0 + math.cos(math.pi * (step - warmup) / max(1, steps - warmup)))

    sched = torch.optim.lr_scheduler.LambdaLR(opt, lr_factor)
    result = TrainResult(Path(out))
    for step in range(steps):
        idx = rng.integers(0, len(ds), batch_size)
        if cached is None:
            obs, act = sample_batch(ds, spec, idx, bounds, dev)
            loss = model.compute_loss(obs, act, gen, low_dim_noise=low_dim_noise)
        else:
            cond, act = cached.batch(idx, dev, low_dim_noise, gen)
            loss = model.compute_loss(None, act, gen, cond=cond)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        sched.step()
        ema_update(ema, model, step)
        result.losses.append(float(loss.detach()))
        if log is not None and (step % log_every == 0 or step == steps - 1):
            log(f"step {step:6d}  loss {result.losses[-1]:.4f}  lr {sched.get_last_lr()[0]:.2e}")
        if save_every is not None and (step + 1) % save_every == 0 and step + 1 < steps:
            _save(out, cfg, model, ema, step + 1, slim)
            if log is not None:
                log(f"saved {out} at step {step + 1}")
    result.steps = steps
    _save(out, cfg, model, ema, steps, slim)
    result.seconds = time.perf_counter() - t0
    return result


def main(argv: list[str] | None = None) -> int:
    """``python -m policies.umi_diffusion.train``: the same arguments as ``mobilize train-policy``."""
    from policies.umi_diffusion import train_command

    parser = argparse.ArgumentParser(description="train a UMI diffusion policy on a UMI-layout zarr dataset")
    train_command.add_arguments(parser)
    return train_command.run(parser.parse_args(argv))


if __name__ == "__main__":
    raise SystemExit(main())
