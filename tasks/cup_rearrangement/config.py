"""Options of the ``cup_rearrangement`` task."""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict, Field, model_validator


class CupRearrangementOptions(BaseModel):
    """An espresso cup and a saucer on a low table; put the cup on the saucer, handle to the left."""

    model_config = ConfigDict(extra="forbid")
    table_height_m: float = Field(
        0.22, gt=0.05, le=1.0,
        description="floor to table top [m]; low, so a quadruped's body clears it while its arm reaches over",
    )
    placement_radius_m: float = Field(
        0.2, gt=0, le=0.25, description="cup and saucer centres lie within this radius of the task origin [m]"
    )
    min_separation_m: float = Field(
        0.14, gt=0, description="smallest cup-saucer centre distance at reset [m] (fingers and handle clear the saucer)"
    )
    episode_length_s: float = Field(20.0, gt=0, description="episode length [s]")
    tilt_tolerance_deg: float = Field(10.0, gt=0, description="success: cup axis within this angle of vertical [deg]")
    centre_tolerance_m: float = Field(0.025, gt=0, description="success: horizontal cup-saucer centre distance [m]")
    handle_tolerance_deg: float = Field(15.0, gt=0, description="success: handle direction within this angle of task +y [deg]")
    rest_height_tolerance_m: float = Field(
        0.004, gt=0, description="success: cup bottom within this height of the saucer's top face [m]"
    )
    max_rest_speed_m_s: float = Field(0.05, gt=0, description="success: the cup moves slower than this [m/s]")
    decoys: int = Field(
        0, ge=0, le=12,
        description="drawn-only boxes redrawn at every reset past the table's near edge, where a robot's "
        "pedestal or body would stand (tasks.decoys; for demonstrations: 0 leaves the scene and its seeds as they are)",
    )

    @model_validator(mode="after")
    def _check_separation(self) -> CupRearrangementOptions:
        if self.min_separation_m > 1.5 * self.placement_radius_m:
            raise ValueError(
                f"min_separation_m {self.min_separation_m} m must be at most 1.5 x placement_radius_m "
                f"({1.5 * self.placement_radius_m:.3f} m), or cup and saucer rarely fit"
            )
        return self
