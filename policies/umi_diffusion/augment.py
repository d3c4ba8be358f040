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
#: hue offsets (in sixths of a turn) of r, g and b in the closed-form HSV -> RGB
_HSV_CHANNEL_OFFSETS = (5.0, 3.0, 1.0)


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
    """RGB in [0, 1] -> HSV with hue in turns [0, 1) (0 for greys; ties go to r, then g).

    Written with arithmetic masks rather than ``torch.where``/``max(dim)``, which are several
    times slower on a CPU for batches of images."""
    r, g, b = x.unbind(-3)
    v = torch.maximum(torch.maximum(r, g), b)
    delta = v - torch.minimum(torch.minimum(r, g), b)
    grey = (delta == 0).to(x.dtype)
    d = delta + grey  # 1 where the hue is undefined (then every difference below is 0)
    is_r = (v == r).to(x.dtype)
    is_g = (v == g).to(x.dtype) * (1.0 - is_r)
    is_b = 1.0 - is_r - is_g
    h6 = is_r * ((g - b) / d) + is_g * ((b - r) / d + 2.0) + is_b * ((r - g) / d + 4.0)
    h = ((h6 / 6.0) % 1.0) * (1.0 - grey)
    s = delta / (v + (v == 0).to(x.dtype))
    return torch.stack([h, s, v], dim=-3)


def hsv_to_rgb(x: torch.Tensor) -> torch.Tensor:
    """Inverse of :func:`rgb_to_hsv`, in closed form: channel ``c_n = v - v s clamp(min(k, 4 - k),
    0, 1)`` with ``k = (n + 6 h) mod 6`` and ``n = 5, 3, 1`` for r, g, b (elementwise, no gathers)."""
    h, s, v = x.unbind(-3)
    h6 = (h % 1.0) * 6.0
    vs = v * s
    channels = []
    for n in _HSV_CHANNEL_OFFSETS:
        k = (h6 + n) % 6.0
        channels.append(v - vs * torch.minimum(k, 4.0 - k).clamp(0.0, 1.0))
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
