"""The UMI diffusion policy network: observation encoder + ConditionalUnet1D + normaliser.

Module layout and state-dict prefixes as ``DiffusionUnetTimmPolicy``::

    obs_encoder.key_model_map.<rgb key>.*   one image encoder per stream (encoder.py: ViT or CNN)
    model.*                                 the noise-predicting U-Net (unet.py)
    normalizer.params_dict.<field>.*        per-field affine normalisation (normalizer.py)

Inference (``predict_action``), as UMI: normalise every observation field; encode -- per image
stream the (B*T) images go through the encoder transform (augment.py) and the image encoder
(the ViT's CLS token, or the CNN's keypoints), reshaped to ``(B, T*D)``; then each low-dim stream **sorted by name** flattened to
``(B, T*d)`` (time-major); concatenate -> global condition; start from Gaussian noise
``(B, horizon, action_dim)`` and run the DDIM steps; unnormalise with the ``action`` field.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import nn

from core.errors import ConfigError
from policies.umi_diffusion.augment import ImageTransform
from policies.umi_diffusion.compiled import CompiledDenoiser, compiled_denoiser
from policies.umi_diffusion.config import Runtime
from policies.umi_diffusion.ddim import DDIMSampler
from policies.umi_diffusion.encoder import build_encoder
from policies.umi_diffusion.normalizer import LinearNormalizer
from policies.umi_diffusion.sampling import ddim_sample
from policies.umi_diffusion.spec import PolicySpec
from policies.umi_diffusion.unet import ConditionalUnet1D

#: std of the extra noise added to the training noise (UMI's ``input_pertub``, DDPM-IP)
INPUT_PERTURBATION = 0.1


class ObsEncoder(nn.Module):
    """Normalised observations ``{key: (B, T, ...)}`` -> global condition ``(B, G)``."""

    def __init__(self, spec: PolicySpec, transform: ImageTransform | None = None) -> None:
        super().__init__()
        self.spec = spec
        self.key_model_map = nn.ModuleDict({k.name: build_encoder(spec.encoder) for k in spec.rgb_keys})
        self.transform = transform

    def image_features(
        self, key: str, images: torch.Tensor, transform: ImageTransform | None = None
    ) -> torch.Tensor:
        """``(N, 3, S, S)`` images of stream ``key`` -> ``(N, D)`` features, after ``transform``
        (default: the encoder's own)."""
        return self.key_model_map[key].standardise(self.raw_image_features(key, images, transform))

    def raw_image_features(
        self, key: str, images: torch.Tensor, transform: ImageTransform | None = None
    ) -> torch.Tensor:
        """:meth:`image_features` before the encoder's output standardisation (a CNN's keypoints;
        a ViT's features as they are), ``(N, D)``."""
        transform = transform or self.transform
        if transform is not None:
            images = transform(images)
        return self.key_model_map[key].raw_features(images)

    def condition(
        self,
        image_features: dict[str, torch.Tensor],
        nobs: dict[str, torch.Tensor],
        low_dim_noise: float = 0.0,
        generator: torch.Generator | None = None,
    ) -> torch.Tensor:
        """Global condition ``(B, G)`` from per-stream image features ``{key: (B, T, D)}`` and the
        normalised low-dim observations ``{key: (B, T, d)}``, in UMI's order. ``low_dim_noise``
        (training only) adds Gaussian noise of that standard deviation, in normalised units, to
        the low-dim part."""
        b = next(iter(image_features.values())).shape[0] if image_features else next(iter(nobs.values())).shape[0]
        parts = [image_features[key.name].reshape(b, -1) for key in self.spec.rgb_keys]
        low_dim = [nobs[key.name].reshape(b, -1) for key in self.spec.low_dim_keys]
        if low_dim_noise > 0 and low_dim:
            flat = torch.cat(low_dim, dim=-1)
            noise = torch.randn(flat.shape, generator=generator).to(flat.device)
            low_dim = [flat + low_dim_noise * noise]
        return torch.cat(parts + low_dim, dim=-1)

    def forward(
        self, nobs: dict[str, torch.Tensor], low_dim_noise: float = 0.0, generator: torch.Generator | None = None
    ) -> torch.Tensor:
        features = {}
        for key in self.spec.rgb_keys:
            img = nobs[key.name]
            flat = self.image_features(key.name, img.reshape(-1, *img.shape[2:]))
            features[key.name] = flat.reshape(*img.shape[:2], -1)
        return self.condition(features, nobs, low_dim_noise, generator)


class UmiDiffusionModel(nn.Module):
    """The network of a UMI diffusion policy; see the module docstring."""

    def __init__(self, spec: PolicySpec, transform: ImageTransform | None = None) -> None:
        super().__init__()
        self.spec = spec
        self.obs_encoder = ObsEncoder(spec, transform)
        self.model = ConditionalUnet1D(spec.unet)
        self.normalizer = LinearNormalizer(spec.normalizer_dims, spec.normalizer_stats)
        self.sampler = DDIMSampler(spec.scheduler, spec.num_inference_steps)
        self._compiled: CompiledDenoiser | None = None

    def compile_denoiser(self, runtime: Runtime = "auto", batch_size: int = 1) -> None:
        """Run :meth:`predict_action`'s DDIM steps through compiled graphs of the U-Net
        (compiled.py; ``auto``: ONNX Runtime on a CPU, TorchScript elsewhere; ``eager``: none):
        the same samples to float round-off, 2-4x faster on a CPU at batch 1. The graph for
        ``batch_size`` is made now. The graphs hold the current weights; training mode, moving the
        model or loading weights drops them (call this again after)."""
        self._compiled = compiled_denoiser(self.model, runtime)
        if self._compiled is not None:
            self._compiled.warm_up(batch_size, self.spec.action_horizon, self.sampler)

    @property
    def denoiser_runtime(self) -> str:
        """What runs :meth:`predict_action`'s U-Net: ``onnxruntime``, ``torchscript`` or ``eager``."""
        return self._compiled.runtime if self._compiled is not None else "eager"

    def train(self, mode: bool = True) -> UmiDiffusionModel:
        if mode:
            self._compiled = None
        return super().train(mode)

    def _apply(self, fn, *args, **kwargs):  # to(), cuda(), half(), ...: the graphs hold the old tensors
        self._compiled = None
        return super()._apply(fn, *args, **kwargs)

    def load_state_dict(self, *args, **kwargs):
        self._compiled = None
        return super().load_state_dict(*args, **kwargs)

    def set_num_inference_steps(self, n: int) -> None:
        self.sampler = DDIMSampler(self.spec.scheduler, n)

    def check_observations(self, obs: dict[str, torch.Tensor]) -> int:
        """Batch size of ``obs``; raises :class:`ConfigError` naming a missing or misshapen field."""
        batch = None
        for key in (*self.spec.rgb_keys, *self.spec.low_dim_keys):
            if key.name not in obs:
                needs = [k.name for k in (*self.spec.rgb_keys, *self.spec.low_dim_keys)]
                raise ConfigError(f"observation {key.name!r} is missing; the policy needs {needs}")
            x = obs[key.name]
            want = (key.horizon, *key.shape)
            if x.dim() != len(want) + 1 or tuple(x.shape[1:]) != want:
                raise ConfigError(
                    f"observation {key.name!r} has shape {tuple(x.shape)}; the checkpoint expects "
                    f"(batch, {', '.join(map(str, want))}) = (batch, horizon {key.horizon}, {key.shape})"
                )
            if batch is not None and x.shape[0] != batch:
                raise ConfigError(f"observation {key.name!r} has batch size {x.shape[0]}, others {batch}")
            batch = x.shape[0]
        return int(batch or 0)

    def encode(
        self, obs: dict[str, torch.Tensor], low_dim_noise: float = 0.0, generator: torch.Generator | None = None
    ) -> torch.Tensor:
        used = {k.name for k in (*self.spec.rgb_keys, *self.spec.low_dim_keys)}
        nobs = self.normalizer.normalize({k: v for k, v in obs.items() if k in used})
        return self.obs_encoder(nobs, low_dim_noise, generator)

    @torch.no_grad()
    def predict_action(
        self, obs: dict[str, torch.Tensor], generator: torch.Generator | None = None,
        initial_sample: torch.Tensor | None = None, samples_per_observation: int = 1,
    ) -> torch.Tensor:
        """Unnormalised actions ``(B * K, action_horizon, action_dim)`` for observations ``{key: (B, T, ...)}``,
        ``K = samples_per_observation`` chunks per observation (rows ``b * K`` to ``b * K + K - 1``
        are observation ``b``'s; each observation is encoded once).

        DDIM starts from ``initial_sample`` (normalised action units, ``(B * K, action_horizon,
        action_dim)`` or one ``(action_horizon, action_dim)`` sample for the whole batch) when
        given, else from Gaussian noise drawn with ``generator``."""
        if samples_per_observation < 1:
            raise ConfigError(f"samples_per_observation must be >= 1, got {samples_per_observation}")
        b = self.check_observations(obs) * samples_per_observation
        cond = self.encode(obs)
        if samples_per_observation > 1:
            cond = cond.repeat_interleave(samples_per_observation, dim=0)
        shape = (b, self.spec.action_horizon, self.spec.action_dim)
        if initial_sample is None:
            # the noise is drawn on the CPU (the generator's device), so a seed gives the same
            # samples on every device
            x = torch.randn(shape, generator=generator, dtype=cond.dtype).to(cond.device)
        else:
            if tuple(initial_sample.shape) not in (shape, shape[1:]):
                raise ConfigError(f"initial_sample has shape {tuple(initial_sample.shape)}; expected {shape} or "
                                  f"{shape[1:]} (batch, action_horizon, action_dim)")  # fmt: skip
            x = initial_sample.to(device=cond.device, dtype=cond.dtype).expand(shape).clone()
        if self._compiled is not None and not self.training:
            x = self._compiled.sample(x, cond, self.sampler)
        else:
            x = ddim_sample(self.model, self.sampler, x, cond)
        return self.normalizer.field("action").unnormalize(x)

    def compute_loss(
        self,
        obs: dict[str, torch.Tensor] | None,
        action: torch.Tensor,
        generator: torch.Generator | None = None,
        cond: torch.Tensor | None = None,
        low_dim_noise: float = 0.0,
    ) -> torch.Tensor:
        """UMI's training loss: MSE between the denoiser's output and its target (the added noise, or
        the clean actions). ``cond`` is a precomputed global condition ``(B, G)`` used instead of
        encoding ``obs`` (training on a frozen encoder's cached features); ``low_dim_noise`` (see
        :meth:`ObsEncoder.condition`) applies when ``obs`` is encoded here."""
        if cond is None:
            self.check_observations(obs)
            cond = self.encode(obs, low_dim_noise, generator)
        x0 = self.normalizer.field("action").normalize(action)
        noise = torch.randn(x0.shape, generator=generator).to(x0.device)
        perturbed = noise + INPUT_PERTURBATION * torch.randn(x0.shape, generator=generator).to(x0.device)
        n_train = self.spec.scheduler.num_train_timesteps
        t = torch.randint(0, n_train, (x0.shape[0],), generator=generator).to(x0.device)
        pred = self.model(self.sampler.add_noise(x0, perturbed, t), t, cond)
        target = noise if self.spec.scheduler.prediction_type == "epsilon" else x0
        return F.mse_loss(pred, target)


def parameter_count(module: nn.Module) -> int:
    return sum(math.prod(p.shape) for p in module.parameters())
