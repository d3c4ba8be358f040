"""Options of the ``go2_arx5`` embodiment."""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict, Field


class Go2Arx5Options(BaseModel):
    """Simulation options of the Go2 + ARX5. ``None`` gains mean the published ones (facts)."""

    model_config = ConfigDict(extra="forbid")

    motor_delay_s: float = Field(
        0.02, ge=0.0, le=0.2, description="motor-execution latency [s]: a command takes effect this long after it is sent"
    )
    leg_kp: float | None = Field(None, gt=0.0, description="leg PD stiffness [N m/rad]; None: 40")
    leg_kd: float | None = Field(None, ge=0.0, description="leg PD damping [N m s/rad]; None: 1.0")
    arm_kp: tuple[float, float, float, float, float, float] | None = Field(
        None, description="arm PD stiffness joint1..6 [N m/rad]; None: (100, 100, 100, 20, 20, 5)"
    )
    arm_kd: tuple[float, float, float, float, float, float] | None = Field(
        None, description="arm PD damping joint1..6 [N m s/rad]; None: (3, 3, 3, 2, 1, 0.5). Wrist kd > 2 shakes the real arm"
    )
    joint_damping: float = Field(0.05, ge=0.0, description="passive damping of every joint [N m s/rad]")
    joint_armature: float = Field(0.01, ge=0.0, description="reflected rotor inertia of every joint [kg m^2]")
