"""A frozen image encoder's features on disk, one file per (encoder, episode), reused across trainings.

Training on a frozen encoder (:mod:`.pretrain`) first runs the encoder over every frame; on two
CPU cores that is about 250 frames/s, half an hour for a DAgger round's 400,000 frames, and
every training with the same encoder computes the same features again. ``mobilize
train-policy --feature-cache DIR`` keeps them:

``DIR/<encoder digest>/<episode digest>.npy``: ``(frames, D)`` float32, one episode's features
of one camera stream **before the encoder's output standardisation** (a CNN's keypoints,
``raw_image_features``); the features a training uses are these standardised with the
encoder's current statistics, computed the same way as without the cache.

* The **encoder digest** (:func:`encoder_digest`) hashes everything the stored features depend
  on: the stream's encoder weights and buffers (names, dtypes, shapes, bytes) except the
  standardisation's statistics (the encoder's ``statistics``), the image transform's settings
  (the ``"deterministic"`` one the policy runs), the stream's image shape and :data:`FORMAT`.
  Any change gives a new directory; nothing is reused across encoders. Fine-tuning a policy
  (``--init-from``), whose encoder kept its weights but got statistics fitted to its training
  data, therefore finds the features of the training that froze that encoder
  (``--encoder-from``).
* The **episode digest** (:func:`episode_digest`) hashes the episode's camera frames themselves
  (shape, dtype, bytes), not a path or a time stamp: an episode is found again in any
  dataset or pooling order, and a re-collected dataset with other frames misses.
* Files are read with ``allow_pickle=False`` (no code runs from a cache, as from a checkpoint)
  and checked: a file of the wrong shape, dtype or with non-finite values is reported,
  recomputed and replaced. Files are written to a temporary name and renamed, so a training
  stopped mid-write leaves no half file behind.

Features are computed per episode in batches of :data:`~.pretrain.CACHE_BATCH` frames whether
or not a cache is given, so a cached feature is bit-for-bit the one a training without the
cache computes.
"""

from __future__ import annotations

import hashlib
import logging
import os
from pathlib import Path

import numpy as np
import torch

#: bumped when what a cache file holds changes meaning
FORMAT = "mobilize-umi-features-2"  # 2: unstandardised features; 1 held standardised ones

log = logging.getLogger(__name__)


def _hasher() -> hashlib.blake2b:
    return hashlib.blake2b(digest_size=16)


def encoder_digest(encoder: torch.nn.Module, transform_settings: dict, image_shape: tuple[int, ...]) -> str:
    """Hex digest of one stream's ``encoder`` (its state dict without the buffers named in its
    ``statistics``), the ``transform_settings`` (``AugmentConfig.to_dict()`` and the mode) and the
    stream's ``(3, h, w)`` image shape."""
    h = _hasher()
    h.update(FORMAT.encode())
    h.update(repr(sorted(transform_settings.items())).encode())
    h.update(repr(tuple(image_shape)).encode())
    statistics = set(getattr(encoder, "statistics", ()))
    for name, value in sorted(encoder.state_dict().items()):
        if name in statistics:
            continue
        value = value.detach().cpu().contiguous()
        h.update(f"{name}|{value.dtype}|{tuple(value.shape)}".encode())
        h.update(value.view(torch.uint8).numpy().tobytes() if value.numel() else b"")
    return h.hexdigest()


def episode_digest(frames: np.ndarray) -> str:
    """Hex digest of one episode's camera ``frames`` ``(n, H, W, 3)``."""
    frames = np.ascontiguousarray(frames)
    h = _hasher()
    h.update(f"{frames.dtype}|{frames.shape}".encode())
    h.update(memoryview(frames).cast("B"))
    return h.hexdigest()


class FeatureCache:
    """The cache under ``root`` (created on first write); see the module docstring."""

    def __init__(self, root: str | os.PathLike) -> None:
        self.root = Path(root)
        if self.root.exists() and not self.root.is_dir():
            raise NotADirectoryError(f"feature cache {self.root} exists and is not a directory: give a directory")
        self.hits = 0
        self.misses = 0

    def path(self, encoder: str, episode: str) -> Path:
        return self.root / encoder / f"{episode}.npy"

    def load(self, encoder: str, episode: str, frames: int) -> torch.Tensor | None:
        """The ``(frames, D)`` features stored for this encoder and episode, or None (not
        stored, or a stored file that is unreadable or of another shape: reported, to be replaced)."""
        path = self.path(encoder, episode)
        if not path.exists():
            self.misses += 1
            return None
        try:
            array = np.load(path, allow_pickle=False)
        except (OSError, ValueError, EOFError) as exc:
            log.warning("feature cache file %s is unreadable (%s); computing it again", path, exc)
            self.misses += 1
            return None
        if array.dtype != np.float32 or array.ndim != 2 or array.shape[0] != frames or not np.isfinite(array).all():
            log.warning("feature cache file %s holds %s %s, expected (%d, D) finite float32; computing it again",
                        path, array.dtype, array.shape, frames)  # fmt: skip
            self.misses += 1
            return None
        self.hits += 1
        return torch.from_numpy(array)

    def store(self, encoder: str, episode: str, features: torch.Tensor) -> None:
        """Write ``(frames, D)`` ``features`` (atomically: a temporary file renamed into place)."""
        path = self.path(encoder, episode)
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(f".{path.stem}.{os.getpid()}.tmp")
        with open(tmp, "wb") as f:
            np.save(f, features.detach().cpu().numpy().astype(np.float32, copy=False), allow_pickle=False)
        os.replace(tmp, path)
