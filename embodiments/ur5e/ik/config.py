"""Options of the ``ik`` controller (damped least-squares differential IK)."""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict, Field


class IKOptions(BaseModel):
    """Rates, look-ahead and solver parameters. Lengths in m, angles in rad, times in s."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    rate_hz: float = Field(50.0, gt=0.0, le=1000.0, description="control rate [Hz]; 50 by default, 125 for a UR servo loop")
    lookahead_s: float | None = Field(
        None, ge=0.0, le=0.5,
        description="preview offset [s]: the target is sampled at now + lookahead to make up for the lag of a "
        "command held for one period; None: half the control period (add the actuator's motor delay if any)",
    )
    iterations: int = Field(4, ge=1, le=200, description="DLS iterations per control step (stops early on convergence)")
    position_tolerance: float = Field(1e-4, gt=0.0, description="stop iterating below this TCP position error [m]")
    rotation_tolerance: float = Field(1e-4, gt=0.0, description="stop iterating below this TCP rotation error [rad]")
    orientation_weight: float = Field(
        1.0, gt=0.0, description="length [m/rad] that one radian of orientation error counts as, against position"
    )
    damping: float = Field(1e-3, ge=0.0, description="base damping lambda [m] of the least-squares step")
    singular_damping: float = Field(0.05, ge=0.0, description="extra damping [m] reached at a singularity")
    singular_threshold: float = Field(
        0.04, gt=0.0, description="smallest singular value [m/rad] below which the extra damping fades in"
    )
    max_iteration_step: float = Field(0.3, gt=0.0, description="largest joint change in one iteration [rad]")
    limit_band: float = Field(0.2, gt=0.0, description="distance to a joint limit [rad] where its weight starts to drop")
    limit_min_weight: float = Field(
        1e-3, gt=0.0, le=1.0, description="weight of a joint that sits on the limit it is pushed towards"
    )
    velocity_scale: float = Field(
        1.0, gt=0.0, le=1.0, description="fraction of the model's joint velocity limits the targets may use"
    )
    max_tcp_error_m: float | None = Field(
        None, gt=0.0,
        description="largest distance [m] the TCP target may lie from the measured TCP; farther targets are "
        "pulled back towards it, so pressing on an obstacle pushes with at most the servo's force at this "
        "error; None: no limit",
    )
    max_tcp_error_rad: float = Field(
        0.35, gt=0.0,
        description="with max_tcp_error_m set: the largest angle [rad] between the TCP target and the measured TCP",
    )
    acceleration_limit: float | None = Field(
        None, gt=0.0,
        description="largest joint target acceleration [rad/s²], braking so it does not overshoot "
        "(embodiments.ur5e.ik.acceleration); None: only the velocity limits",
    )
