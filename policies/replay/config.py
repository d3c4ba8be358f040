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
    time_offset_s: float = Field(0.0, description="added to the file's times [s]")
