"""The image transform inside UMI's observation encoder, at inference too (facts §8 **quirk**).

UMI configures ``obs_encoder.transforms = [RandomCrop(ratio 0.95), ColorJitter(...)]`` and
turns it into ``RandomCrop(int(S * ratio)) -> Resize(S, antialias) -> ColorJitter``. The
transform is applied in ``forward`` whatever the train/eval mode, so published UMI policies see
a random crop and random colours at deployment as well. Two modes are offered:

* ``"umi"`` (faithful): a random ``int(S * ratio)`` crop, bilinear resize back to ``S``, then
  brightness / contrast / saturation / hue jitter in a random order, one draw per call shared by
  every image of the batch (torchvision transforms a batch with one set of parameters);
* ``"deterministic"``: the centre crop of the same size and the resize, no colour jitter.

Images are ``(N, 3, S, S)`` float in [0, 1]. The jitter follows torchvision's definitions:
brightness ``clip(f x)``; contrast ``clip(f x + (1 - f) mean(gray(x)))``; saturation
``clip(f x + (1 - f) gray(x))``; hue rotates the HSV hue by ``h`` turns; ``gray = 0.2989 r +
0.587 g + 0.114 b``.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import torch
import torch.nn.functional as F

from core.errors import CheckpointError

#: ITU-R 601 luma weights (torchvision ``rgb_to_grayscale``)
LUMA = (0.2989, 0.587, 0.114)
MODES = ("umi", "deterministic")
#: per hue sector, which of (v, t, p, q) is r, g and b
_HSV_LUT = (torch.tensor([0, 3, 2, 2, 1, 0]), torch.tensor([1, 0, 0, 3, 2, 2]), torch.tensor([2, 2, 1, 0, 0, 3]))


@dataclass(frozen=True)
class AugmentConfig:
    """The encoder transform of a checkpoint. Jitter ranges are ``(low, high)`` factors (hue: turns)."""

    crop_ratio: float | None = None
    brightness: tuple[float, float] | None = None
    contrast: tuple[float, float] | None = None
    saturation: tuple[float, float] | None = None
    hue: tuple[float, float] | None = None

    @classmethod
    def from_cfg(cls, transforms: list | None) -> AugmentConfig:
        """From ``cfg.policy.obs_encoder.transforms`` (``None`` means no transform)."""
        if not transforms:
            return cls()
        out: dict = {}
        for i, t in enumerate(transforms):
            kind = t.get("type") or t.get("_target_", "")
            if kind == "RandomCrop" and i == 0:
                out["crop_ratio"] = float(t["ratio"])
            elif kind.endswith("ColorJitter"):
                for name, centre, lo in (("brightness", 1.0, 0.0), ("contrast", 1.0, 0.0),
                                         ("saturation", 1.0, 0.0), ("hue", 0.0, -0.5)):  # fmt: skip
                    out[name] = _jitter_range(t.get(name, 0), centre, lo, name)
            else:
                raise CheckpointError(
                    f"encoder transform {i} ({kind or t!r}) is not supported; UMI uses RandomCrop first, then "
                    "torchvision.transforms.ColorJitter"
                )
        return cls(**out)

    def to_dict(self) -> dict:
        """JSON-ready (ranges as lists)."""
        return {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(self).items()}


def _jitter_range(value, centre: float, lowest: float, name: str) -> tuple[float, float] | None:
    if isinstance(value, (list, tuple)):
        lo, hi = float(value[0]), float(value[1])
    else:
        if float(value) < 0:
            raise CheckpointError(f"ColorJitter {name}={value} must be non-negative")
        lo, hi = max(lowest, centre - float(value)), centre + float(value)
    return None if lo == hi == centre else (lo, hi)


def gray(x: torch.Tensor) -> torch.Tensor:
    """``(N, 1, H, W)`` luma of ``(N, 3, H, W)`` RGB."""
    r, g, b = x.unbind(-3)
    return (LUMA[0] * r + LUMA[1] * g + LUMA[2] * b).unsqueeze(-3)


def rgb_to_hsv(x: torch.Tensor) -> torch.Tensor:
    """RGB in [0, 1] -> HSV with hue in turns [0, 1)."""
    r, g, b = x.unbind(-3)
    v, arg = x.max(dim=-3)
    delta = v - x.min(dim=-3).values
    safe = torch.where(delta > 0, delta, torch.ones_like(delta))
    h = torch.where(arg == 0, ((g - b) / safe) % 6.0, torch.where(arg == 1, (b - r) / safe + 2.0, (r - g) / safe + 4.0))
    h = torch.where(delta > 0, h / 6.0, torch.zeros_like(h)) % 1.0
    s = torch.where(v > 0, delta / torch.where(v > 0, v, torch.ones_like(v)), torch.zeros_like(v))
    return torch.stack([h, s, v], dim=-3)


def hsv_to_rgb(x: torch.Tensor) -> torch.Tensor:
    """Inverse of :func:`rgb_to_hsv`."""
    h, s, v = x.unbind(-3)
    h6 = (h % 1.0) * 6.0
    sector = torch.floor(h6).long() % 6
    f = h6 - torch.floor(h6)
    candidates = torch.stack([v, v * (1 - s * (1 - f)), v * (1 - s), v * (1 - s * f)])  # v, t, p, q
    channels = [torch.gather(candidates, 0, lut.to(sector.device)[sector][None])[0] for lut in _HSV_LUT]
    return torch.stack(channels, dim=-3)


def _uniform(lo: float, hi: float, generator: torch.Generator) -> float:
    return float(lo + (hi - lo) * torch.rand((), generator=generator))


class ImageTransform:
    """The encoder's image transform in one of :data:`MODES` (see the module docstring)."""

    def __init__(self, cfg: AugmentConfig, mode: str, generator: torch.Generator | None = None) -> None:
        if mode not in MODES:
            raise CheckpointError(f"augmentation mode {mode!r} is not one of {MODES}")
        self.cfg = cfg
        self.mode = mode
        self.generator = generator or torch.Generator().manual_seed(0)

    def __call__(self, images: torch.Tensor) -> torch.Tensor:
        size = images.shape[-1]
        if self.cfg.crop_ratio is not None:
            crop = int(size * self.cfg.crop_ratio)
            h, w = images.shape[-2:]
            if self.mode == "umi":
                i = int(torch.randint(0, h - crop + 1, (1,), generator=self.generator))
                j = int(torch.randint(0, w - crop + 1, (1,), generator=self.generator))
            else:
                i, j = int(round((h - crop) / 2.0)), int(round((w - crop) / 2.0))
            images = images[..., i : i + crop, j : j + crop]
            images = F.interpolate(images, size=(size, size), mode="bilinear", align_corners=False, antialias=True)
        if self.mode == "umi":
            images = self._jitter(images)
        return images

    def _jitter(self, x: torch.Tensor) -> torch.Tensor:
        c, g = self.cfg, self.generator
        order = torch.randperm(4, generator=g).tolist()
        factors = [None if r is None else _uniform(*r, g) for r in (c.brightness, c.contrast, c.saturation, c.hue)]
        for op in order:
            f = factors[op]
            if f is None:
                continue
            if op == 0:
                x = (f * x).clamp(0.0, 1.0)
            elif op == 1:
                mean = gray(x).mean(dim=(-3, -2, -1), keepdim=True)
                x = (f * x + (1.0 - f) * mean).clamp(0.0, 1.0)
            elif op == 2:
                x = (f * x + (1.0 - f) * gray(x)).clamp(0.0, 1.0)
            else:
                hsv = rgb_to_hsv(x)
                hsv = torch.stack([(hsv[:, 0] + f) % 1.0, hsv[:, 1], hsv[:, 2]], dim=1)
                x = hsv_to_rgb(hsv)
        return x
