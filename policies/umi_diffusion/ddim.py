"""The DDIM sampler UMI configures (diffusers' ``DDIMScheduler`` semantics, facts §8).

UMI does not save the scheduler; it is rebuilt from ``cfg.policy.noise_scheduler``:
50 training steps, ``squaredcos_cap_v2`` betas, ``clip_sample``, ``set_alpha_to_one``,
``steps_offset`` 0, epsilon prediction, and 16 inference steps.

* Betas (``squaredcos_cap_v2``): ``beta_i = min(1 - abar((i+1)/N) / abar(i/N), 0.999)`` with
  ``abar(t) = cos((t + 0.008) / 1.008 * pi/2)^2``; ``alphas_cumprod = cumprod(1 - beta)``,
  computed in float32 like diffusers.
* Timesteps ("leading" spacing): ``arange(n) * (N // n)``, reversed, plus ``steps_offset``:
  16 of 50 gives 45, 42, ..., 3, 0.
* One step (eta = 0) from ``t`` to ``t' = t - N // n``::

      x0   = (x_t - sqrt(1 - a_t) eps) / sqrt(a_t)          (epsilon prediction)
      x0   = clip(x0, -clip_range, clip_range)              (clip_sample)
      x_t' = sqrt(a_t') x0 + sqrt(1 - a_t') eps             (eps is *not* recomputed from the clipped x0)

  with ``a_t' = 1`` for ``t' < 0`` when ``set_alpha_to_one`` (else ``alphas_cumprod[0]``).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import NamedTuple

import numpy as np
import torch

from core.errors import CheckpointError

#: largest beta of the cosine schedule (diffusers' ``max_beta``)
MAX_BETA = 0.999
#: the cosine schedule's small offset ``s`` (Nichol & Dhariwal 2021)
COSINE_S = 0.008
#: diffusers options accepted only at the value that means "not used"
_NEUTRAL_EXTRAS = {"timestep_spacing": "leading", "thresholding": False, "rescale_betas_zero_snr": False,
                   "trained_betas": None}  # fmt: skip


@dataclass(frozen=True)
class SchedulerConfig:
    """The subset of ``diffusers.DDIMScheduler`` arguments UMI uses (names as in the config)."""

    num_train_timesteps: int = 50
    beta_start: float = 0.0001
    beta_end: float = 0.02
    beta_schedule: str = "squaredcos_cap_v2"
    clip_sample: bool = True
    clip_sample_range: float = 1.0
    set_alpha_to_one: bool = True
    steps_offset: int = 0
    prediction_type: str = "epsilon"

    @classmethod
    def from_cfg(cls, cfg: dict) -> SchedulerConfig:
        """From ``cfg.policy.noise_scheduler``; refuses settings this sampler does not implement."""
        target = cfg.get("_target_", "diffusers.DDIMScheduler")
        if target not in ("diffusers.DDIMScheduler", "diffusers.schedulers.scheduling_ddim.DDIMScheduler"):
            raise CheckpointError(f"noise scheduler {target!r} is not supported; only diffusers.DDIMScheduler is")
        known = set(cls.__dataclass_fields__)
        unsupported = {
            k: v for k, v in cfg.items()
            if k not in known and k != "_target_" and _NEUTRAL_EXTRAS.get(k, object()) != v
        }  # fmt: skip
        if unsupported:
            raise CheckpointError(
                f"noise scheduler settings {unsupported} are not supported (this sampler implements "
                f"{sorted(known)} and {_NEUTRAL_EXTRAS} only)"
            )
        out = cls(**{k: v for k, v in cfg.items() if k in known})
        if out.beta_schedule not in ("linear", "scaled_linear", "squaredcos_cap_v2"):
            raise CheckpointError(f"beta_schedule {out.beta_schedule!r} is not supported")
        if out.prediction_type not in ("epsilon", "sample"):
            raise CheckpointError(f"prediction_type {out.prediction_type!r} is not supported (epsilon, sample)")
        return out

    def to_dict(self) -> dict:
        return asdict(self)


def cosine_alpha_bar(t: float) -> float:
    """``abar(t) = cos((t + s) / (1 + s) * pi / 2)^2`` for ``t`` in [0, 1]."""
    return math.cos((t + COSINE_S) / (1.0 + COSINE_S) * math.pi / 2.0) ** 2


def make_betas(cfg: SchedulerConfig) -> torch.Tensor:
    """``(N,)`` float32 betas of the configured schedule."""
    n = cfg.num_train_timesteps
    if cfg.beta_schedule == "linear":
        return torch.linspace(cfg.beta_start, cfg.beta_end, n, dtype=torch.float32, device="cpu")
    if cfg.beta_schedule == "scaled_linear":
        return torch.linspace(cfg.beta_start**0.5, cfg.beta_end**0.5, n, dtype=torch.float32, device="cpu") ** 2
    betas = [min(1.0 - cosine_alpha_bar((i + 1) / n) / cosine_alpha_bar(i / n), MAX_BETA) for i in range(n)]
    return torch.tensor(betas, dtype=torch.float32, device="cpu")


class StepCoefficients(NamedTuple):
    """One DDIM step from ``x_t`` with the model's output ``y`` at ``t``, as affine maps:
    ``x0 = x0_from_sample x_t + x0_from_output y``, ``eps = eps_from_sample x_t +
    eps_from_output y``, then ``x_{t'} = next_from_x0 clip(x0) + next_from_eps eps``."""

    x0_from_sample: float
    x0_from_output: float
    eps_from_sample: float
    eps_from_output: float
    next_from_x0: float
    next_from_eps: float


class DDIMSampler:
    """Deterministic DDIM (eta = 0) over a fixed number of inference steps.

    Its tables live on the CPU whatever the default device (a model built on ``meta``).
    """

    def __init__(self, cfg: SchedulerConfig, num_inference_steps: int) -> None:
        if not 1 <= num_inference_steps <= cfg.num_train_timesteps:
            raise CheckpointError(
                f"num_inference_steps must be in 1..{cfg.num_train_timesteps}, got {num_inference_steps}"
            )
        self.cfg = cfg
        self.num_inference_steps = int(num_inference_steps)
        self.alphas_cumprod = torch.cumprod(1.0 - make_betas(cfg), dim=0)
        self.final_alpha_cumprod = torch.tensor(1.0, device="cpu") if cfg.set_alpha_to_one else self.alphas_cumprod[0]
        self.step_ratio = cfg.num_train_timesteps // self.num_inference_steps
        steps = (np.arange(self.num_inference_steps) * self.step_ratio).round()[::-1].astype(np.int64)
        self.timesteps = torch.from_numpy(steps.copy()) + cfg.steps_offset

    @property
    def start_signal(self) -> float:
        """``sqrt(alpha_bar)`` at the first timestep: the share of clean signal the first step
        takes its input to hold. The input is Gaussian noise, which holds none, so this should
        be near 0. With UMI's (diffusers') "leading" spacing the first timestep is
        ``(n - 1) * (train_steps // n)``: 45 of 50 for 16 steps (0.12), but 31 for 32 steps (0.53)."""
        return float(self.alphas_cumprod[int(self.timesteps[0])].sqrt())

    def step_coefficients(self, t: int) -> StepCoefficients:
        """The step from ``t`` as the affine maps :class:`StepCoefficients` names (the one
        definition of the update: :meth:`step` and the compiled sampling graph use it)."""
        t = int(t)
        prev = t - self.step_ratio
        a_t = float(self.alphas_cumprod[t])
        a_prev = float(self.alphas_cumprod[prev] if prev >= 0 else self.final_alpha_cumprod)
        if self.cfg.prediction_type == "epsilon":  # x0 = (x_t - sqrt(1 - a_t) eps) / sqrt(a_t)
            maps = (1.0 / a_t**0.5, -((1.0 - a_t) ** 0.5) / a_t**0.5, 0.0, 1.0)
        else:  # "sample": eps = (x_t - sqrt(a_t) x0) / sqrt(1 - a_t)
            maps = (0.0, 1.0, 1.0 / (1.0 - a_t) ** 0.5, -(a_t**0.5) / (1.0 - a_t) ** 0.5)
        return StepCoefficients(*maps, a_prev**0.5, (1.0 - a_prev) ** 0.5)

    @property
    def clip_range(self) -> float | None:
        """``clip_sample_range`` when the predicted clean sample is clipped, else None."""
        return float(self.cfg.clip_sample_range) if self.cfg.clip_sample else None

    def step(self, model_output: torch.Tensor, t: int, sample: torch.Tensor) -> torch.Tensor:
        """``x_{t - step_ratio}`` from ``x_t`` and the model's output at ``t``."""
        c = self.step_coefficients(t)
        x0 = c.x0_from_sample * sample + c.x0_from_output * model_output
        eps = c.eps_from_sample * sample + c.eps_from_output * model_output
        if self.clip_range is not None:
            x0 = x0.clamp(-self.clip_range, self.clip_range)
        return c.next_from_x0 * x0 + c.next_from_eps * eps

    def add_noise(self, x0: torch.Tensor, noise: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
        """Forward process ``sqrt(a_t) x0 + sqrt(1 - a_t) noise`` for per-sample timesteps ``t`` ``(B,)``."""
        a = self.alphas_cumprod.to(x0.device)[t].to(x0.dtype).reshape(-1, *([1] * (x0.dim() - 1)))
        return a**0.5 * x0 + (1.0 - a) ** 0.5 * noise
