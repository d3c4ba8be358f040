"""Encoder pre-training on the demonstrations' own key poses, and training on a frozen encoder.

UMI's image encoder starts from CLIP weights. From random weights, and at a CPU budget of a
few thousand steps, the diffusion loss alone does not teach the encoder where the objects are:
on the cup demonstrations the policy's prediction at the first frame was the same for every
scene (0.3 cm spread against the demonstrations' 6.3 cm), it inferred the phase of the task from
proprioception and went for the wrong place. This module gives the encoder what CLIP gives
UMI's: features that say where things are. Two stages (``mobilize train-policy
--encoder-pretrain-steps N``):

1. :func:`pretrain_encoder` -- the policy's observation encoder (its image encoder, with the
   training image transform, plus the low-dim observations) and a two-layer MLP head regress,
   for every frame (images through the training transform, or with ``augmentation =
   "deterministic"`` the inference one: a random crop shifts what the wrist camera sees by a few
   pixels, centimetres at the table, and the targets do not move with it),
   **targets read from the demonstration itself**: the TCP positions of the
   episode's key poses (:func:`key_frames`: where the gripper first closes, where it next
   opens) and the action chunk's positions, all expressed in the frame's TCP frame and
   standardised per dimension (``--encoder-pretrain-rotations``: also the key poses' and the
   action steps' rotations, for the handle's direction). No simulator state is used, so any UMI-layout dataset works.
   With ``objects`` (``--encoder-pretrain-objects cup_pose,saucer_pose:position``) the
   simulator's object poses that ``mobilize collect`` records are targets too, in the frame's
   TCP frame: each named object's position, and its rotation (rot6d) unless the name ends in
   ``:position`` (an object round about its axis, whose yaw no image shows). The deployed
   policy never sees them; they only tell the encoder what to look for.
   The head is discarded.
2. The encoder is frozen. :func:`cached_features` runs it once over every frame with the
   inference-time ``"deterministic"`` transform (centre crop + resize, no colour jitter), or
   reads the features an earlier training with the same encoder left on disk (:mod:`.feature_cache`);
   :func:`standardise_features` stores the features' mean and standard deviation in a CNN
   encoder, whose output is then unit-variance like the normalised low-dim observations (raw
   keypoints move by a few hundredths between scenes); :class:`CachedSamples` serves batches
   of (global condition, actions) from memory, so each diffusion step costs only the U-Net.

The checkpoint is a UMI checkpoint like any other (same architecture, same keys); only the
recipe differs.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from core import geometry as geo
from core.errors import ConfigError
from policies.umi_diffusion.augment import MODES, ImageTransform
from policies.umi_diffusion.cnn import ConvEncoder
from policies.umi_diffusion.dataset import UmiDataset, history_frames, make_sample, sample_batch
from policies.umi_diffusion.feature_cache import FeatureCache, encoder_digest, episode_digest
from policies.umi_diffusion.model import UmiDiffusionModel
from policies.umi_diffusion.observation import prepare_image
from policies.umi_diffusion.spec import ObsKey

#: a width below this fraction of the way from the episode's widest to its narrowest opening is "closed"
CLOSED_FRACTION = 0.5
#: hidden width of the pre-training head
HEAD_WIDTH = 256
#: Adam learning rate of the pre-training stage
PRETRAIN_LR = 1.0e-3
#: frames encoded per forward pass when caching features
CACHE_BATCH = 256
#: frames between two progress lines while caching
CACHE_PROGRESS_FRAMES = 25_000
#: smallest keypoint standard deviation the standardisation divides by
FEATURE_STD_FLOOR = 1.0e-3


def key_frames(widths: np.ndarray) -> tuple[int, int]:
    """``(close, reopen)`` frame indices in one episode's gripper widths ``(T,)`` [m]: the first
    frame below :data:`CLOSED_FRACTION` of the opening range, and the first one back above it
    after that. A key pose that never happens is the episode's last frame."""
    widths = np.asarray(widths, dtype=np.float64)
    last = len(widths) - 1
    lo, hi = float(widths.min()), float(widths.max())
    if hi - lo < 1e-4:
        return last, last
    threshold = hi - CLOSED_FRACTION * (hi - lo)
    closed = np.flatnonzero(widths < threshold)
    if not len(closed):
        return last, last
    close = int(closed[0])
    reopened = np.flatnonzero(widths[close:] >= threshold)
    return close, (close + int(reopened[0]) if len(reopened) else last)


def episode_key_poses(ds: UmiDataset) -> np.ndarray:
    """``(N, 2, 4, 4)``: for every frame, its episode's close and reopen TCP poses, task frame."""
    out = np.empty((len(ds), 2, 4, 4))
    start = 0
    for end in ds.episode_ends:
        close, reopen = key_frames(ds.gripper_width[start:end])
        out[start:end, 0] = ds.T_task_tcp[start + close]
        out[start:end, 1] = ds.T_task_tcp[start + reopen]
        start = int(end)
    return out


def parse_objects(spec: str | None) -> tuple[tuple[str, bool], ...]:
    """``"cup_pose,saucer_pose:position"`` -> ``(("cup_pose", True), ("saucer_pose", False))``:
    the object poses used as pre-training targets and whether their rotations are."""
    out = []
    for item in (spec or "").split(","):
        item = item.strip()
        if not item:
            continue
        name, _, part = item.partition(":")
        if part not in ("", "position"):
            raise ConfigError(f"object target {item!r}: the part after ':' can only be 'position'")
        out.append((name, part == ""))
    return tuple(out)


def check_objects(ds: UmiDataset, objects: tuple[tuple[str, bool], ...]) -> None:
    """A clear error when the dataset lacks an object pose ``objects`` names."""
    have = sorted(ds.object_poses or {})
    for name, _ in objects:
        if name not in have:
            raise ConfigError(
                f"the dataset has no object pose {name!r} (it has: {', '.join(have) or 'none'}); record one with "
                "`mobilize collect` or drop it from --encoder-pretrain-objects"
            )


def pretrain_targets(
    ds: UmiDataset, idx: np.ndarray, key_poses: np.ndarray, actions: np.ndarray, rotations: bool = False,
    objects: tuple[tuple[str, bool], ...] = (),
) -> np.ndarray:  # fmt: skip
    """Targets of frames ``idx``: the key positions in each frame's TCP frame [m] ``(B, 6)``,
    then the action chunk's positions ``actions[..., :3]`` (already relative), ``(B, 3 * horizon)``.
    With ``rotations`` the key poses' rotations in the frame's TCP frame (rot6d, ``(B, 12)``)
    follow the key positions, and each action step gives its rot6d too: ``(B, 18 + 9 * horizon)``
    (the wrist turn the demonstration makes, for the handle). Each of ``objects`` (name, with
    rotation) appends its position in the frame's TCP frame [m] ``(B, 3)`` and with rotation its
    rot6d ``(B, 6)``."""
    T_tcp_task = geo.invert_transform(ds.T_task_tcp[idx])[:, None]
    rel = geo.transform_points(T_tcp_task, key_poses[idx][..., :3, 3])
    parts = [rel.reshape(len(idx), -1)]
    if rotations:
        R_rel = T_tcp_task[..., :3, :3] @ key_poses[idx][..., :3, :3]
        parts.append(geo.matrix_to_rot6d(R_rel).reshape(len(idx), -1))
    parts.append(actions[..., : 9 if rotations else 3].reshape(len(idx), -1))
    if objects:
        parts.append(object_targets(ds, idx, objects))
    return np.concatenate(parts, axis=-1)


def object_targets(ds: UmiDataset, idx: np.ndarray, objects: tuple[tuple[str, bool], ...]) -> np.ndarray:
    """``(B, sum of 3 or 9 per object)``: each of ``objects`` (name, with rotation) in the TCP frame
    of frames ``idx``: its position [m], then with rotation its rot6d."""
    T_tcp_task = geo.invert_transform(ds.T_task_tcp[idx])
    parts = []
    for name, with_rotation in objects:
        T_tcp_object = T_tcp_task @ ds.object_poses[name][idx]
        parts.append(T_tcp_object[:, :3, 3])
        if with_rotation:
            parts.append(geo.matrix_to_rot6d(T_tcp_object[:, :3, :3]))
    return np.concatenate(parts, axis=-1)


def _fit_head(
    model: UmiDiffusionModel,
    batch: Callable[[np.ndarray], tuple[torch.Tensor, np.ndarray]],
    probe_targets: np.ndarray,
    n: int,
    *,
    steps: int,
    batch_size: int,
    rng: np.random.Generator,
    device: torch.device,
    lr: float,
    log: Callable[[str], None] | None,
    log_every: int,
    augmentation: str,
    what: str,
) -> list[float]:
    """The loop both stages share: ``batch(idx) -> (features (B, D) with grad, targets (B, Y))``
    over frames ``idx`` drawn from ``range(n)``; a two-layer MLP head regresses the targets,
    standardised with ``probe_targets``' statistics, and Adam with a cosine decay trains the
    observation encoder and the head. The images pass through ``augmentation``. Returns the
    losses (1.0 is predicting the mean)."""
    if steps < 1:
        raise ConfigError(f"encoder pre-training needs at least one step, got {steps}")
    if augmentation not in MODES:
        raise ConfigError(f"pre-training augmentation must be one of {', '.join(MODES)}, got {augmentation!r}")
    training_transform = model.obs_encoder.transform
    if augmentation == "deterministic":
        model.obs_encoder.transform = ImageTransform(model.spec.augment, "deterministic")
    mean, std = probe_targets.mean(0), np.maximum(probe_targets.std(0), 1e-3)
    with torch.no_grad():
        dim = batch(np.arange(min(n, 2)))[0].shape[-1]
    model.train()
    head = nn.Sequential(nn.Linear(dim, HEAD_WIDTH), nn.Mish(), nn.Linear(HEAD_WIDTH, HEAD_WIDTH), nn.Mish(),
                         nn.Linear(HEAD_WIDTH, probe_targets.shape[-1])).to(device)  # fmt: skip
    opt = torch.optim.Adam([*model.obs_encoder.parameters(), *head.parameters()], lr=lr)
    # cosine decay to zero: at a constant rate the loss plateaus noisily after a few hundred steps
    sched = torch.optim.lr_scheduler.LambdaLR(opt, lambda k: 0.5 * (1.0 + math.cos(math.pi * k / steps)))
    mean_t, std_t = (torch.as_tensor(v, dtype=torch.float32, device=device) for v in (mean, std))
    losses = []
    for step in range(steps):
        features, target = batch(rng.integers(0, n, batch_size))
        target = (torch.as_tensor(target, dtype=torch.float32, device=device) - mean_t) / std_t
        loss = F.mse_loss(head(features), target)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        sched.step()
        losses.append(float(loss.detach()))
        if log is not None and (step % log_every == 0 or step == steps - 1):
            log(f"encoder pre-training ({what}) step {step:6d}  loss {losses[-1]:.4f} (1.0 = the mean)")
    model.obs_encoder.transform = training_transform
    return losses


def pretrain_encoder(
    model: UmiDiffusionModel,
    ds: UmiDataset,
    *,
    steps: int,
    batch_size: int,
    rng: np.random.Generator,
    device: torch.device,
    lr: float = PRETRAIN_LR,
    log: Callable[[str], None] | None = print,
    log_every: int = 50,
    augmentation: str = "umi",
    rotations: bool = False,
    objects: tuple[tuple[str, bool], ...] = (),
) -> list[float]:
    """Stage 1 (see the module docstring): trains ``model.obs_encoder`` in place, with the images
    through ``augmentation`` (:data:`~.augment.MODES`) and the rotation targets with
    ``rotations`` and the object poses ``objects`` (:func:`pretrain_targets`); returns the losses (MSE of the
    standardised targets; 1.0 is predicting the mean)."""
    check_objects(ds, objects)
    bounds = ds.episode_bounds()
    key_poses = episode_key_poses(ds)
    probe = rng.choice(len(ds), size=min(len(ds), 2048), replace=False)
    probe_actions = np.stack([make_sample(ds, model.spec, int(i), bounds, images=False)[1] for i in probe])

    def batch(idx: np.ndarray) -> tuple[torch.Tensor, np.ndarray]:
        obs, actions = sample_batch(ds, model.spec, idx, bounds, device)
        return model.encode(obs), pretrain_targets(ds, idx, key_poses, actions.cpu().numpy(), rotations, objects)

    return _fit_head(model, batch, pretrain_targets(ds, probe, key_poses, probe_actions, rotations, objects), len(ds),
                     steps=steps, batch_size=batch_size, rng=rng, device=device, lr=lr, log=log, log_every=log_every,
                     augmentation=augmentation, what="demonstrations")  # fmt: skip


def pretrain_encoder_on_views(
    model: UmiDiffusionModel,
    views: UmiDataset,
    objects: tuple[tuple[str, bool], ...],
    *,
    steps: int,
    batch_size: int,
    rng: np.random.Generator,
    device: torch.device,
    lr: float = PRETRAIN_LR,
    log: Callable[[str], None] | None = print,
    log_every: int = 50,
    augmentation: str = "umi",
) -> list[float]:
    """Stage 1 on staged views (``mobilize collect-views``, or any dataset with object poses):
    the image encoder alone (every camera stream of the policy is fed the dataset's camera
    frames; no low-dim input, no motion: a view is not a demonstration) regresses the object
    poses ``objects`` in each frame's TCP frame (:func:`object_targets`). Trains
    ``model.obs_encoder`` in place; returns the losses."""
    if not objects:
        raise ConfigError("pre-training on views regresses object poses: name them with --encoder-pretrain-objects")
    check_objects(views, objects)
    rgb_keys = model.spec.rgb_keys
    size = rgb_keys[0].shape[1:] if rgb_keys else None
    if size is None:
        raise ConfigError("the policy has no camera stream: there is no image encoder to pre-train on views")

    def batch(idx: np.ndarray) -> tuple[torch.Tensor, np.ndarray]:
        images = torch.from_numpy(np.stack([prepare_image(views.images[j], size) for j in idx])).to(device)
        features = torch.cat([model.obs_encoder.image_features(key.name, images) for key in rgb_keys], dim=-1)
        return features, object_targets(views, idx, objects)

    probe = rng.choice(len(views), size=min(len(views), 2048), replace=False)
    return _fit_head(model, batch, object_targets(views, probe, objects), len(views), steps=steps,
                     batch_size=batch_size, rng=rng, device=device, lr=lr, log=log, log_every=log_every,
                     augmentation=augmentation, what="views")  # fmt: skip


def _encode_frames(model: UmiDiffusionModel, key: ObsKey, frames: np.ndarray, transform: ImageTransform,
                   device: torch.device) -> torch.Tensor:  # fmt: skip
    """``(n, D)`` CPU features of ``frames`` ``(n, H, W, 3)`` uint8 of stream ``key`` before the
    encoder's standardisation (``raw_image_features``), in batches of :data:`CACHE_BATCH`."""
    parts = []
    for a in range(0, len(frames), CACHE_BATCH):
        images = torch.from_numpy(np.stack([prepare_image(f, key.shape[1:]) for f in frames[a : a + CACHE_BATCH]]))
        parts.append(model.obs_encoder.raw_image_features(key.name, images.to(device), transform).cpu())
    return torch.cat(parts)


@torch.no_grad()
def cached_features(model: UmiDiffusionModel, ds: UmiDataset, device: torch.device,
                    log: Callable[[str], None] | None = print,
                    cache: FeatureCache | None = None) -> dict[str, torch.Tensor]:  # fmt: skip
    """``{rgb key: (N, D)}``: the (frozen) image encoder's features of every frame, through the
    ``"deterministic"`` transform the deployed policy uses; computed per episode, in batches of
    :data:`CACHE_BATCH`, or read from ``cache`` (:mod:`.feature_cache`), which then keeps the
    episodes it did not hold. The cache holds the features before the encoder's standardisation;
    both ways they are standardised here, with the encoder's current statistics."""
    encoder = model.obs_encoder
    transform = ImageTransform(model.spec.augment, "deterministic")
    settings = {**model.spec.augment.to_dict(), "mode": transform.mode}
    out = {}
    for key in model.spec.rgb_keys:
        stream = encoder.key_model_map[key.name]
        digest = None if cache is None else encoder_digest(stream, settings, key.shape)
        chunks: list[torch.Tensor] = []
        t0, computed, reused, reported = time.perf_counter(), 0, 0, 0
        for start, stop in zip(ds.episode_starts(), ds.episode_ends):
            frames = ds.images[start:stop]  # (read once: they may be read from disk)
            episode = None if cache is None else episode_digest(frames)
            features = None if cache is None else cache.load(digest, episode, int(stop - start))
            if features is None:
                features = _encode_frames(model, key, frames, transform, device)
                computed += int(stop - start)
                if cache is not None and features.dtype == torch.float32:
                    cache.store(digest, episode, features)
            else:
                reused += int(stop - start)
            chunks.append(stream.standardise(features.to(device)))
            done = int(stop)
            if log is not None and done - reported >= CACHE_PROGRESS_FRAMES and done < len(ds):
                reported = done
                rate = computed / max(time.perf_counter() - t0, 1e-9)
                left = "" if not computed else f", {(len(ds) - done) / rate / 60:.1f} min left at most"
                log(f"caching {key.name} features: {done}/{len(ds)} frames ({reused} from the feature cache), "
                    f"{rate:.0f} frames/s computed{left}")  # fmt: skip
        out[key.name] = torch.cat(chunks)
        if log is not None:
            source = "" if cache is None else f"; {reused} frames read from {cache.root}, {computed} computed"
            log(f"cached {key.name} features of {len(ds)} frames: {tuple(out[key.name].shape)}{source}")
    return out


@torch.no_grad()
def standardise_features(model: UmiDiffusionModel, features: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    """Set each CNN encoder's output statistics (:meth:`~.cnn.ConvEncoder.set_feature_statistics`)
    from its cached ``features`` and return them standardised; other encoders are left as they are."""
    out = {}
    for name, f in features.items():
        encoder = model.obs_encoder.key_model_map[name]
        if not isinstance(encoder, ConvEncoder):
            out[name] = f
            continue
        raw = f * encoder.feature_std + encoder.feature_mean
        mean, std = raw.mean(0), raw.std(0).clamp_min(FEATURE_STD_FLOOR)
        encoder.set_feature_statistics(mean, std)
        out[name] = (raw - mean) / std
    return out


class CachedSamples:
    """Training batches ``(global condition (B, G), actions (B, horizon, 10))`` for a frozen encoder.

    The low-dim observations and the actions of every frame are assembled once with
    :func:`~.dataset.make_sample` (the code inference uses); the condition is put together by
    :meth:`~.model.ObsEncoder.condition`, in the order the policy uses.
    """

    def __init__(self, model: UmiDiffusionModel, ds: UmiDataset, features: dict[str, torch.Tensor],
                 log: Callable[[str], None] | None = print) -> None:  # fmt: skip
        self.model = model
        self.features = features
        bounds = ds.episode_bounds()
        spec = model.spec
        low_dim: dict[str, list[np.ndarray]] = {k.name: [] for k in spec.low_dim_keys}
        actions = []
        for i in range(len(ds)):
            obs, act = make_sample(ds, spec, i, bounds, images=False)
            for name, value in obs.items():
                low_dim[name].append(value)
            actions.append(act)
        self.low_dim = {name: torch.from_numpy(np.stack(v)) for name, v in low_dim.items()}
        self.actions = torch.from_numpy(np.stack(actions))
        self.history = {k.name: torch.from_numpy(np.stack([history_frames(k, i, bounds) for i in range(len(ds))]))
                        for k in spec.rgb_keys}  # fmt: skip
        if log is not None:
            log(f"assembled low-dim observations and actions of {len(ds)} frames")

    def __len__(self) -> int:
        return len(self.actions)

    def batch(
        self, idx: np.ndarray, device: torch.device, low_dim_noise: float = 0.0, generator: torch.Generator | None = None
    ) -> tuple[torch.Tensor, torch.Tensor]:
        idx_t = torch.from_numpy(np.asarray(idx))
        nobs = self.model.normalizer.normalize({name: v[idx_t].to(device) for name, v in self.low_dim.items()})
        images = {name: self.features[name][self.history[name][idx_t]].to(device) for name in self.history}
        cond = self.model.obs_encoder.condition(images, nobs, low_dim_noise, generator)
        return cond, self.actions[idx_t].to(device)
