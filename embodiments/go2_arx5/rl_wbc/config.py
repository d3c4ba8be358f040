"""Options of the ``rl_wbc`` controller (the learned whole-body controller of the Go2 + ARX5)."""

from __future__ import annotations

from pathlib import Path

from pydantic import BaseModel, ConfigDict, Field

from embodiments.go2_arx5.rl_wbc.observation import ObservationLayout

#: the policy shipped with the project (trained with ``training/configs/cpu_small.toml``)
SHIPPED_POLICY = Path(__file__).resolve().parent / "assets" / "cpu_small_policy.npz"


class RlWbcOptions(BaseModel):
    """Which exported policy to run and the observation layout it must have."""

    model_config = ConfigDict(extra="forbid")

    policy: Path | None = Field(
        None, description="exported policy (.npz from `train-wbc` / `export-wbc`); None: the shipped cpu_small policy"
    )
    observation: ObservationLayout = Field(
        default_factory=ObservationLayout,
        description="the observation layout this controller is configured for; a policy with another one is refused",
    )
    zero_preview_offsets: bool = Field(
        False,
        description="reproduce the published hardware node's quirk: sample every preview slot at now "
        "(offsets x 0) instead of at the trained preview times",
    )
