"""The U-Net denoiser compiled by TorchScript for inference.

At batch 1 on a CPU, a DDIM step of the CPU-size U-Net costs mostly PyTorch's per-operation
Python overhead (a few hundred module calls per step on tensors of a few thousand numbers), not
arithmetic. :class:`TracedDenoiser` records the operations of
:meth:`~.unet.ConditionalUnet1D.denoise` once per input shape with ``torch.jit.trace``, inlines
the weights (``torch.jit.freeze``) and lets ``torch.jit.optimize_for_inference`` fold and
re-lay the convolutions (oneDNN on a CPU). The result equals the eager U-Net to float round-off
and a prediction takes about half the time (``benchmarks/umi_policy_inference.py`` prints both).

* **Frozen weights.** A trace holds the weights of the moment it was made;
  :class:`~.model.UmiDiffusionModel` drops its traces when it is put in training mode, moved
  (``to``, ``cuda``, ``half``) or given new weights (``load_state_dict``).
* **Shapes.** One trace per ``(sample shape, condition shape, device, dtype)``, made on first
  use (:meth:`TracedDenoiser.warm_up` makes the batch-1 one ahead, so the first prediction on a
  robot is not the slow one).
* **TorchScript's future.** It is deprecated upstream in favour of ``torch.compile``, which on a
  CPU compiles this U-Net for minutes and then runs it no faster. The deprecation warnings are
  silenced here; a torch without TorchScript, or a trace that fails, falls back to the eager
  U-Net with one warning (the samples are the same, only slower).
"""

from __future__ import annotations

import logging
import warnings

import torch
from torch import nn

from policies.umi_diffusion.unet import ConditionalUnet1D

logger = logging.getLogger(__name__)

#: ``(sample shape, condition shape, device, dtype)``: what one trace is valid for
TraceKey = tuple[tuple[int, ...], tuple[int, ...], torch.device, torch.dtype]


class _Denoise(nn.Module):
    """``unet.denoise`` as a module's ``forward``: what ``torch.jit.trace`` records."""

    def __init__(self, unet: ConditionalUnet1D) -> None:
        super().__init__()
        self.unet = unet

    def forward(self, sample: torch.Tensor, timesteps: torch.Tensor, global_cond: torch.Tensor) -> torch.Tensor:
        return self.unet.denoise(sample, timesteps, global_cond)


class TracedDenoiser:
    """``denoise(sample (B, T, A), timesteps (B,) int64, global_cond (B, G)) -> (B, T, A)`` through
    per-shape TorchScript traces of ``unet`` (see the module docstring)."""

    def __init__(self, unet: ConditionalUnet1D) -> None:
        self.unet = unet
        self._traces: dict[TraceKey, torch.jit.ScriptModule | None] = {}  # None: this shape runs eager

    def __call__(self, sample: torch.Tensor, timesteps: torch.Tensor, global_cond: torch.Tensor) -> torch.Tensor:
        key = (tuple(sample.shape), tuple(global_cond.shape), sample.device, sample.dtype)
        if key not in self._traces:
            self._traces[key] = self._trace(sample, timesteps, global_cond)
        traced = self._traces[key]
        if traced is None:
            return self.unet.denoise(sample, timesteps, global_cond)
        return traced(sample, timesteps, global_cond)

    def warm_up(self, batch_size: int, horizon: int, action_dim: int, global_cond_dim: int) -> None:
        """Make the trace for this batch size ahead of the first prediction."""
        p = next(self.unet.parameters())
        sample = torch.zeros(batch_size, horizon, action_dim, device=p.device, dtype=p.dtype)
        cond = torch.zeros(batch_size, global_cond_dim, device=p.device, dtype=p.dtype)
        self(sample, torch.zeros(batch_size, dtype=torch.int64, device=p.device), cond)

    @property
    def traced_shapes(self) -> list[TraceKey]:
        """The shapes that run traced (a failed trace runs eager and is not listed)."""
        return [k for k, v in self._traces.items() if v is not None]

    def _trace(
        self, sample: torch.Tensor, timesteps: torch.Tensor, global_cond: torch.Tensor
    ) -> torch.jit.ScriptModule | None:
        was_training = self.unet.training
        self.unet.eval()
        try:
            with warnings.catch_warnings(), torch.no_grad():
                warnings.simplefilter("ignore", DeprecationWarning)
                warnings.simplefilter("ignore", torch.jit.TracerWarning)
                traced = torch.jit.trace(_Denoise(self.unet).eval(), (sample, timesteps, global_cond), check_trace=False)
                return torch.jit.optimize_for_inference(torch.jit.freeze(traced))
        except Exception as exc:  # no TorchScript in this torch, or an op it cannot trace
            logger.warning("TorchScript could not trace the U-Net (%s: %s); it runs eager (same samples, slower)",
                           type(exc).__name__, exc)  # fmt: skip
            return None
        finally:
            self.unet.train(was_training)
