"""Options of the ``ball_toss`` task."""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict, Field


class BallTossOptions(BaseModel):
    """Grasp a tennis ball from a low stand and toss it into a bin 0.9 m away."""

    model_config = ConfigDict(extra="forbid")
    stand_height_m: float = Field(0.22, gt=0.05, le=1.0, description="floor to the stand's top, where the ball rests [m]")
    bin_distance_m: float = Field(0.9, gt=0.3, description="bin centre from the ball's nominal position, along task +x [m]")
    ball_jitter_m: float = Field(0.03, ge=0, le=0.1, description="ball start uniform within +- this in x and y [m]")
    success_radius_m: float = Field(
        0.4, gt=0, description="success: the ball ends within this horizontal distance of the bin centre [m]"
    )
    episode_length_s: float = Field(15.0, gt=0, description="episode length [s]")
