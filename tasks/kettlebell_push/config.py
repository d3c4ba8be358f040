"""Options of the ``kettlebell_push`` task."""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator


class KettlebellPushOptions(BaseModel):
    """Push a kettlebell across the floor into a goal region 0.8-1.2 m away; it must stay upright."""

    model_config = ConfigDict(extra="forbid")
    weight_lb: Literal[10, 20] = Field(10, description="kettlebell weight: 10 lb (4.54 kg) or 20 lb (9.07 kg)")
    goal_distance_m: tuple[float, float] = Field(
        (0.8, 1.2), description="goal centre distance from the kettlebell, uniform in [min, max] [m]"
    )
    goal_bearing_deg: float = Field(15.0, ge=0, le=90, description="goal direction uniform within +- this of the task +x [deg]")
    start_jitter_m: float = Field(0.05, ge=0, description="kettlebell start uniform within +- this of the origin in x and y [m]")
    goal_radius_m: float = Field(
        0.15, gt=0, description="success: kettlebell centre within this horizontal distance of the goal centre [m]"
    )
    tilt_tolerance_deg: float = Field(15.0, gt=0, description="success: kettlebell axis within this angle of vertical [deg]")
    floor_friction: float = Field(0.5, gt=0, description="kettlebell-floor sliding friction coefficient")
    episode_length_s: float = Field(20.0, gt=0, description="episode length [s]")

    @model_validator(mode="after")
    def _check_range(self) -> KettlebellPushOptions:
        lo, hi = self.goal_distance_m
        if not 0.0 < lo <= hi:
            raise ValueError(f"goal_distance_m must be (min, max) with 0 < min <= max, got {self.goal_distance_m}")
        return self
