"""Options of the ``ur5e`` embodiment."""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict, Field


class UR5eOptions(BaseModel):
    """How the simulated UR5e is built and actuated."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    motor_delay_s: float = Field(
        0.0, ge=0.0, le=0.5,
        description="delay [s] between a joint command and its effect in the servo (0: none). The UMI-on-UR5e "
        "0.1 s policy-to-robot latency is a policy-level setting, not this",
    )
    gravity_compensation: bool = Field(
        True, description="cancel the weight of the links and the gripper through the actuators, as the UR controller does"
    )
    home: tuple[float, float, float, float, float, float] | None = Field(
        None, description="start configuration [rad] in joint order; None: the description's HOME_Q (TCP pointing down)"
    )
