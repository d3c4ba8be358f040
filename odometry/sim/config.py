"""Options of the simulated odometry sources: ``sim`` (ground truth), ``sim_arkit``, ``sim_mocap``.

All times are on the run's (simulation) clock. The ``sim_arkit`` and ``sim_mocap`` defaults
are the project's models of those trackers: the latencies are the published numbers (ARKit
about 140 ms at 60 Hz, OptiTrack about 8 ms); the noise, drift, dropout and jump magnitudes are
our own order-of-magnitude estimates, to be overridden where a measurement says otherwise.
"""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator


class SimOdometryOptions(BaseModel):
    """A simulated tracker fed with ground truth. The defaults are perfect ground truth."""

    model_config = ConfigDict(extra="forbid")

    rate_hz: float | None = Field(
        None,
        gt=0.0,
        description="Measurement rate [Hz]; None = one sample per physics step (observe call). "
        "A rate above the physics rate gives one sample per physics step.",
    )
    latency_s: float = Field(0.0, ge=0.0, description="Delay from measurement to availability [s].")
    latency_jitter_s: float = Field(
        0.0, ge=0.0, description="Extra delay, uniform in [0, jitter] per sample [s]; delivery order is kept."
    )
    position_noise_m: float = Field(0.0, ge=0.0, description="White Gaussian position noise, std per axis [m].")
    rotation_noise_rad: float = Field(
        0.0, ge=0.0, description="White Gaussian rotation noise, std per axis of a rotation vector [rad]."
    )
    drift_position_m_per_sqrt_s: float = Field(
        0.0, ge=0.0, description="Random-walk intensity of the position drift, per axis [m/sqrt(s)]."
    )
    drift_yaw_rad_per_sqrt_s: float = Field(
        0.0, ge=0.0, description="Random-walk intensity of the yaw drift about the task z axis [rad/sqrt(s)]."
    )
    dropout_probability: float = Field(0.0, ge=0.0, le=1.0, description="Probability that a dropout starts at a given sample.")
    dropout_duration_s: tuple[float, float] = Field((0.1, 0.5), description="Dropout duration, uniform in [min, max] [s].")
    dropout_mode: Literal["stale", "invalid"] = Field(
        "stale",
        description="'stale': no samples arrive during a dropout (the age grows; as a phone whose "
        "stream stalls); 'invalid': samples keep arriving marked invalid (as a mocap rigid body "
        "whose tracking-valid bit is off).",
    )
    jump_rate_hz: float = Field(0.0, ge=0.0, description="Mean rate of pose jumps (relocalisation), a Poisson process [1/s].")
    jump_position_m: float = Field(0.0, ge=0.0, description="Std per axis of the position step of a jump [m].")
    jump_yaw_rad: float = Field(0.0, ge=0.0, description="Std of the yaw step of a jump [rad].")
    timeout_s: float | None = Field(
        None,
        gt=0.0,
        description="A reading older than this is reported invalid (reason 'timeout'); None = never.",
    )
    warm_start: bool = Field(
        True,
        description="At reset, a sample of the initial pose is available at once, stamped "
        "reset time - latency (as a tracker that ran while the robot stood still).",
    )

    @model_validator(mode="after")
    def _check_durations(self) -> SimOdometryOptions:
        lo, hi = self.dropout_duration_s
        if not (0.0 <= lo <= hi):
            raise ValueError(f"dropout_duration_s must be (min, max) with 0 <= min <= max, got {self.dropout_duration_s}")
        return self


class SimArkitOptions(SimOdometryOptions):
    """As with the iPhone (ARKit visual-inertial odometry) on the robot: 60 Hz, 140 ms late, drifts."""

    rate_hz: float | None = Field(60.0, gt=0.0, description="ARKit frame rate [Hz].")
    latency_s: float = Field(0.140, ge=0.0, description="Measured end-to-end ARKit latency [s].")
    latency_jitter_s: float = Field(0.010, ge=0.0, description="Network jitter, uniform [s].")
    position_noise_m: float = Field(0.002, ge=0.0, description="Position noise std per axis [m].")
    rotation_noise_rad: float = Field(0.004, ge=0.0, description="Rotation noise std per axis [rad].")
    drift_position_m_per_sqrt_s: float = Field(0.003, ge=0.0, description="Position random walk [m/sqrt(s)].")
    drift_yaw_rad_per_sqrt_s: float = Field(0.002, ge=0.0, description="Yaw random walk [rad/sqrt(s)].")
    dropout_probability: float = Field(0.0005, ge=0.0, le=1.0, description="Dropout start probability per sample.")
    dropout_duration_s: tuple[float, float] = Field((0.2, 1.0), description="Dropout duration range [s].")
    dropout_mode: Literal["stale", "invalid"] = Field("stale", description="The phone's stream stalls.")
    jump_rate_hz: float = Field(0.01, ge=0.0, description="Relocalisation events [1/s].")
    jump_position_m: float = Field(0.02, ge=0.0, description="Position step of a relocalisation [m].")
    jump_yaw_rad: float = Field(0.01, ge=0.0, description="Yaw step of a relocalisation [rad].")
    timeout_s: float | None = Field(0.5, gt=0.0, description="Readings older than this are invalid [s].")


class SimMocapOptions(SimOdometryOptions):
    """As with an OptiTrack motion-capture system: 120 Hz, 8 ms late, sub-millimetre, no drift."""

    rate_hz: float | None = Field(120.0, gt=0.0, description="Motive frame rate [Hz] (120-240 typical).")
    latency_s: float = Field(0.008, ge=0.0, description="Measured OptiTrack latency [s].")
    latency_jitter_s: float = Field(0.001, ge=0.0, description="Network jitter, uniform [s].")
    position_noise_m: float = Field(0.0003, ge=0.0, description="Position noise std per axis [m].")
    rotation_noise_rad: float = Field(0.002, ge=0.0, description="Rotation noise std per axis [rad].")
    dropout_probability: float = Field(0.0005, ge=0.0, le=1.0, description="Occlusion start probability per sample.")
    dropout_duration_s: tuple[float, float] = Field((0.02, 0.2), description="Occlusion duration range [s].")
    dropout_mode: Literal["stale", "invalid"] = Field("invalid", description="The tracking-valid bit goes off.")
    timeout_s: float | None = Field(0.1, gt=0.0, description="Readings older than this are invalid [s].")
