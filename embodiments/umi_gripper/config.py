"""Options of the hand-held UMI gripper embodiment."""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict, Field


class UmiGripperOptions(BaseModel):
    """The gripper is a free body servoed to its target like a hand (a Cartesian impedance)."""

    model_config = ConfigDict(extra="forbid")
    position_stiffness: float = Field(3000.0, gt=0, description="N/m at the TCP")
    position_damping: float = Field(80.0, ge=0, description="N s/m")
    rotation_stiffness: float = Field(30.0, gt=0, description="N m/rad")
    rotation_damping: float = Field(1.0, ge=0, description="N m s/rad")
    max_force: float = Field(150.0, gt=0, description="N, the hand's strength")
    max_torque: float = Field(15.0, gt=0, description="N m")


class PoseServoOptions(BaseModel):
    """The hand-held gripper's controller: the target pose goes straight to the hand."""

    model_config = ConfigDict(extra="forbid")
    rate_hz: float = Field(50.0, gt=0, description="control rate [Hz]")
    lead_s: float = Field(0.0, ge=0, description="sample the trajectory this far ahead [s]")
