"""Options of the ``reach`` task."""

from __future__ import annotations

from pathlib import Path

from pydantic import BaseModel, ConfigDict, Field


class ReachOptions(BaseModel):
    """Follow the target poses of a trajectory file; success = the final pose is reached."""

    model_config = ConfigDict(extra="forbid")
    targets: Path = Field(description="trajectory file (.npz, task frame) whose last waypoint is the goal")
    tolerance_m: float = Field(0.02, gt=0, description="position tolerance at the end [m]")
    tolerance_rad: float = Field(0.1, gt=0, description="orientation tolerance at the end [rad]")
    episode_length_s: float | None = Field(None, gt=0, description="default: the file's duration + 3 s (approach and settling)")
