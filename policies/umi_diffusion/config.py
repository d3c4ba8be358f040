"""Options of the ``umi_diffusion`` policy."""

from __future__ import annotations

from pathlib import Path
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field


class UmiDiffusionOptions(BaseModel):
    """Runs a UMI diffusion-policy checkpoint (``.ckpt`` as published, or a converted directory)."""

    model_config = ConfigDict(extra="forbid")
    checkpoint: Path = Field(description="UMI .ckpt file or a directory written by `mobilize policy convert`")
    device: str = Field("cpu", description="torch device for inference, e.g. 'cpu' or 'cuda:0'")
    rate_hz: float = Field(5.0, gt=0, le=12, description="prediction rate [Hz] (paper: cup 5, push 10, toss 12)")
    num_inference_steps: int = Field(16, ge=1, le=1000, description="DDIM steps per prediction (UMI: 16)")
    augmentation: Literal["umi", "deterministic"] = Field(
        "umi",
        description="image transform at inference: 'umi' = random 95 % crop + resize + colour jitter, as "
        "UMI's encoder does even in eval mode (quirk); 'deterministic' = centre crop + resize",
    )
    seed: int | None = Field(None, description="seed of the diffusion noise and the augmentation; None: the episode seed")
    latency_s: float = Field(
        0.0, ge=0, description="policy-to-robot action latency [s]: every step is scheduled this much earlier"
    )
    camera: str = Field("wrist_camera", description="name of the wrist camera the runtime renders")
    weights: Literal["auto", "model", "ema_model"] = Field(
        "auto", description="which state dict to run; 'auto' = ema_model when cfg.training.use_ema"
    )
    obs_dt_s: float | None = Field(
        None, gt=0, description="override the observation history spacing [s] (default: from the checkpoint; warns)"
    )
    action_dt_s: float | None = Field(
        None, gt=0, description="override the action step spacing [s] (default: from the checkpoint; warns)"
    )
    num_threads: int | None = Field(None, ge=1, description="torch CPU threads (None: leave torch's setting)")
