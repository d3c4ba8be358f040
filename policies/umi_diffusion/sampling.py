"""DDIM sampling with the conditional U-Net: what ``predict_action`` runs after the encoder.

The FiLM terms of a DDIM step depend on its timestep and the global condition only, so those of
all the steps are computed first, in one batch (:func:`film_terms`); each step then runs the
U-Net on the current sample with its own terms and takes the sampler's update
(:meth:`~.ddim.DDIMSampler.step`). Compiled runtimes (compiled.py) run this same loop, step by
step or as one graph.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import torch

from policies.umi_diffusion.ddim import DDIMSampler
from policies.umi_diffusion.unet import ConditionalUnet1D

#: ``denoise(sample (B, T, A), film (B, F)) -> (B, T, A)``
Denoise = Callable[[torch.Tensor, torch.Tensor], torch.Tensor]


def film_terms(unet: ConditionalUnet1D, timesteps: Sequence[int], cond: torch.Tensor) -> torch.Tensor:
    """``(S, B, F)``: the FiLM terms of each of the ``S`` timesteps for the condition ``cond``
    ``(B, G)``, in one batch of ``S * B``."""
    b = cond.shape[0]
    t_all = torch.tensor(list(timesteps), dtype=torch.int64, device=cond.device).repeat_interleave(b)
    return unet.film(t_all, cond.repeat(len(timesteps), 1)).reshape(len(timesteps), b, -1)


def ddim_sample(
    unet: ConditionalUnet1D,
    sampler: DDIMSampler,
    sample: torch.Tensor,
    cond: torch.Tensor,
    denoise: Denoise | None = None,
) -> torch.Tensor:
    """The clean sample ``(B, T, A)`` DDIM reaches from ``sample`` (the start, normalised action
    units) under the condition ``cond`` ``(B, G)``; ``denoise`` runs one U-Net step (default:
    eager ``unet.denoise_with_film``)."""
    denoise = denoise or unet.denoise_with_film
    steps = sampler.timesteps.tolist()
    film = film_terms(unet, steps, cond)
    for i, t in enumerate(steps):
        sample = sampler.step(denoise(sample, film[i]), t, sample)
    return sample
