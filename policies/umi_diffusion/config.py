"""Options of the ``umi_diffusion`` policy."""

from __future__ import annotations

from pathlib import Path
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator

#: how the policy runs the U-Net's DDIM steps (compiled.py); ``auto``: ONNX Runtime for float32
#: weights on a CPU, TorchScript otherwise
Runtime = Literal["auto", "onnxruntime", "torchscript", "eager"]


class UmiDiffusionOptions(BaseModel):
    """Runs a UMI diffusion-policy checkpoint (``.ckpt`` as published, or a converted directory)."""

    model_config = ConfigDict(extra="forbid")
    checkpoint: Path = Field(description="UMI .ckpt file or a directory written by `mobilize policy convert`")
    device: str = Field("cpu", description="torch device for inference, e.g. 'cpu' or 'cuda:0'")
    rate_hz: float = Field(5.0, gt=0, le=12, description="prediction rate [Hz] (paper: cup 5, push 10, toss 12)")
    num_inference_steps: int = Field(16, ge=1, le=1000, description="DDIM steps per prediction (UMI: 16)")
    augmentation: Literal["auto", "umi", "deterministic"] = Field(
        "auto",
        description="image transform at inference: 'umi' = random 95 % crop + resize + colour jitter, as "
        "UMI's encoder does even in eval mode (quirk); 'deterministic' = centre crop + resize, for checkpoints whose "
        "U-Net trained on a frozen encoder's centre-crop features (train-policy's, the shipped one: 0 of 150 with "
        "'umi'); 'auto' = the transform the checkpoint's U-Net trained with (policies.umi_diffusion.image_transform): "
        "'deterministic' for those, 'umi' for UMI's own files",
    )
    seed: int | None = Field(None, description="seed of the diffusion noise and the augmentation; None: the episode seed")
    initial_noise: Literal["fresh", "episode", "zero"] = Field(
        "fresh",
        description="DDIM's starting sample: 'fresh' = new Gaussian noise at every prediction (UMI); 'episode' = one "
        "Gaussian draw per episode, reused by every prediction, so the sampler is a fixed function of the "
        "observations within an episode; 'zero' = the all-zero sample (the centre of the noise distribution)",
    )
    consensus_samples: int = Field(
        1,
        ge=1,
        le=64,
        description="diffusion samples drawn per prediction (one batch, the observation encoded once); with more "
        "than 1 the policy runs their medoid, the sample closest to all the others (consensus.py). 1: UMI's single "
        "sample. Needs initial_noise = 'fresh' (otherwise the samples are all the same)",
    )
    sample_selection: Literal["medoid", "coherent"] = Field(
        "medoid",
        description="which of the consensus_samples runs: 'medoid' = the one closest to all the others; 'coherent' = "
        "the one that best continues the previous plan over their overlap (TCP positions and rotations; the "
        "first prediction of an episode takes the medoid) (consensus.py)",
    )
    latency_s: float = Field(
        0.0, ge=0, description="policy-to-robot action latency [s]: every step is scheduled this much earlier"
    )
    gripper_width_offset_m: float = Field(
        0.0,
        ge=0,
        description="command a closing gripper this much narrower than predicted [m] (ramped in over the first "
        "offset below the demonstrations' widest opening): the actions are demonstrated *measured* widths, which on "
        "an object equal its width, so a position-controlled gripper commanded exactly that does not squeeze",
    )
    anchor: Literal["observed", "planned"] = Field(
        "observed",
        description="pose the relative actions are composed onto: 'observed' = the observation's TCP pose (UMI); "
        "'planned' = the policy's previous plan at the observation time, so that a controller's tracking lag is "
        "not lost at every re-plan (falls back to the observed pose when they differ by more than "
        "anchor_max_deviation_m / _rad, or when there is no plan covering that time)",
    )
    anchor_max_deviation_m: float = Field(0.03, gt=0, description="'planned' anchor: largest position deviation [m]")
    anchor_max_deviation_rad: float = Field(0.3, gt=0, description="'planned' anchor: largest rotation deviation [rad]")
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
    denoiser_runtime: Runtime = Field(
        "auto",
        description="what runs the U-Net's DDIM steps: 'onnxruntime' (the whole loop as one graph; a prediction "
        "of the shipped checkpoint 3.7x as fast as eager PyTorch on one CPU thread), 'torchscript' (1.9x), 'eager'; "
        "'auto': onnxruntime on a CPU, torchscript on a GPU. The same samples to float round-off",
    )

    @model_validator(mode="after")
    def _consensus_needs_fresh_noise(self) -> UmiDiffusionOptions:
        if self.consensus_samples > 1 and self.initial_noise != "fresh":
            raise ValueError(f"consensus_samples = {self.consensus_samples} needs initial_noise = 'fresh': with "
                             f"{self.initial_noise!r} every sample starts from the same noise, so all are the same")  # fmt: skip
        if self.sample_selection != "medoid" and self.consensus_samples < 2:
            raise ValueError(f"sample_selection = {self.sample_selection!r} chooses among several samples: set "
                             "consensus_samples to 2 or more (4 costs about 2.7x the inference time of 1)")  # fmt: skip
        return self
