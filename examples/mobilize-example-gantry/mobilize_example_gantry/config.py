"""Options of the example gantry (pydantic, unknown keys refused)."""

from pydantic import BaseModel, ConfigDict, Field


class GantryOptions(BaseModel):
    model_config = ConfigDict(extra="forbid")
    travel_m: float = Field(0.6, gt=0, description="half travel of each axis [m]")
    height_m: float = Field(0.7, gt=0, description="height of the gantry frame above the floor [m]")
    kp: float = Field(3000.0, gt=0, description="axis position gain [N/m]")


class GantryServoOptions(BaseModel):
    model_config = ConfigDict(extra="forbid")
    rate_hz: float = Field(50.0, gt=0, description="control rate [Hz]")
