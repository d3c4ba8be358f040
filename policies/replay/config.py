"""Options of the ``replay`` policy."""

from __future__ import annotations

from pathlib import Path

from pydantic import BaseModel, ConfigDict, Field


class ReplayOptions(BaseModel):
    """Plays a task-frame trajectory file, a horizon at a time, like a closed-loop policy would."""

    model_config = ConfigDict(extra="forbid")
    path: Path = Field(description="trajectory file (.npz); times are seconds from the episode start")
    rate_hz: float = Field(10.0, gt=0, le=100, description="prediction rate [Hz]")
    horizon_s: float = Field(1.0, gt=0, description="length of each emitted trajectory [s]")
    approach_s: float = Field(
        2.0, ge=0, description="first move from the current TCP to the file's first waypoint in this time [s]"
    )
