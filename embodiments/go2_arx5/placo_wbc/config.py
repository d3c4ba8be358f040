"""Options of the ``placo_wbc`` whole-body controller (Go2 + ARX5)."""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field


class PlacoWbcOptions(BaseModel):
    """Weights are dimensionless task weights of the IK's least-squares cost (position tasks in
    m, orientation tasks in rad, joints in rad); distances in m, times in s, angles in rad."""

    model_config = ConfigDict(extra="forbid")

    rate_hz: float = Field(50.0, gt=0.0, description="control rate [Hz] (facts: 50 Hz)")
    motor_delay_s: float = Field(0.02, ge=0.0, description="motor latency to compensate [s]: the target is taken at now + this")
    tcp_position_weight: float = Field(1.0, gt=0.0, description="TCP position task weight")
    tcp_orientation_weight: float = Field(
        0.1, ge=0.0, description="TCP orientation task weight (low: in a fast swing the position goes first)"
    )
    base_position_weight: float = Field(0.1, ge=0.0, description="pull of the base towards its place over the feet")
    base_height_weight: float = Field(1.0, ge=0.0, description="pull of the base towards the standing height")
    base_orientation_weight: float = Field(0.05, ge=0.0, description="pull of the base towards level, feet-aligned yaw")
    leg_posture_weight: float = Field(1e-4, ge=0.0, description="pull of the leg joints towards the default pose")
    arm_posture_weight: float = Field(1e-5, ge=0.0, description="pull of the arm joints towards the default pose")
    regularization: float = Field(1e-4, gt=0.0, description="damping of the IK step (per rad or m of motion)")
    leg_regularization: float = Field(
        1e-3, gt=0.0, description="damping of leg joint steps: legs lean the body for reach, not for speed"
    )
    com_margin_m: float = Field(0.03, ge=0.0, description="CoM kept this far inside the support polygon [m]")
    com_centering_weight: float = Field(
        1.0, ge=0.0, description="pull of the CoM towards the support polygon's centroid (even foot loading)"
    )
    com_max_speed_m_s: float = Field(0.15, gt=0.0, description="fastest the CoM target moves [m/s]")
    com_dcm: bool = Field(
        True, description="constrain the divergent component of motion (CoM + CoM velocity / omega), not just the CoM"
    )
    imu_tilt: bool = Field(True, description="correct the leg odometry's base tilt with the IMU's gravity direction")
    imu_tilt_time_constant_s: float = Field(
        0.15, ge=0.0, description="the IMU corrects tilt differences faster than this [s] (0: the IMU's tilt as it is)"
    )
    self_collision: bool = Field(True, description="keep the gripper and wrist off the trunk and front legs (IK constraint)")
    self_collision_margin_m: float = Field(0.02, ge=0.0, description="closest the gripper and wrist may come to them [m]")
    self_collision_trigger_m: float = Field(
        0.06, gt=0.0, description="the self-collision constraint acts on pairs closer than this [m]"
    )
    tcp_max_speed_m_s: float = Field(1.0, gt=0.0, description="fastest the IK's TCP target may move [m/s]")
    tcp_max_angular_speed_rad_s: float = Field(4.0, gt=0.0, description="fastest the IK's TCP target may turn [rad/s]")
    velocity_limit_scale: float = Field(
        0.8, gt=0.0, le=1.0, description="share of the arm's hardware joint velocity limits the IK may use"
    )
    leg_velocity_limit_rad_s: float = Field(
        5.0, gt=0.0, description="leg joint speed the IK may use [rad/s] (hardware: 30 / 20; slower keeps feet planted)"
    )
    gravity_feedforward: bool = Field(True, description="send static contact-consistent gravity torques")
    velocity_feedforward: bool = Field(True, description="send the IK joint velocity as the PD velocity target")
    arm_integral_gain_1_s: float = Field(
        0.0,
        ge=0.0,
        description="integral action on the arm: each second the command moves by this share of the IK-minus-measured "
        "joint error (a steady load, such as a push, no longer bends the soft wrist) [1/s]; 0: off",
    )
    hand_force_feedforward: bool = Field(
        False, description="the legs' static torques also hold the force on the hand estimated from the arm's torques "
        "(a push's reaction; see hand_force.py)",
    )
    hand_force_time_constant_s: float = Field(0.2, ge=0.0, description="low-pass filter of the hand force estimate [s]")
    hand_force_max_n: float = Field(40.0, ge=0.0, description="largest hand force the legs' feed-forward holds [N]")
    arm_integral_limit_rad: float = Field(0.3, ge=0.0, description="largest integral offset per arm joint [rad]")
    max_target_jump_m: float = Field(0.5, gt=0.0, description="hold when a target moves more than this in one step [m]")
    min_base_height_m: float = Field(0.15, gt=0.0, description="fallen below this base height [m]")
    max_base_tilt_rad: float = Field(0.8, gt=0.0, description="fallen beyond this base tilt from vertical [rad]")
    ik_calf_min_rad: float = Field(-2.3, description="most folded knee the IK may command [rad] (hardware: -2.72)")
    stand_up_s: float = Field(1.5, gt=0.0, description="duration of the stand-up routine from a crouch [s]")
    stepping: bool = Field(False, description="step (with `gait`) when the target leaves the reach")
    gait: Literal["crawl", "trot"] = Field("crawl", description="crawl: one foot at a time, static; trot: diagonal pairs")
    step_trigger_m: float = Field(0.25, gt=0.0, description="start stepping when the base should move this far [m]")
    step_trigger_yaw_rad: float = Field(0.35, gt=0.0, description="or turn this much [rad]")
    walking_yaw_deadband_rad: float = Field(
        0.0, ge=0.0, description="while walking, the body turns to face the target beyond this bearing [rad]"
    )
    walking_heading_share: float = Field(
        0.0, ge=0.0, le=1.0, description="while walking, each goal yaw of the body turns this share of the way from "
        "the target's bearing to the way the TCP target faces (core.umi.tcp_heading; a push's line). The base goal is "
        "behind the target along that yaw, so a long walk ends facing the TCP's way, sooner with a larger share; "
        "0: the body faces the target",
    )
    max_step_m: float = Field(0.12, gt=0.0, description="longest foot displacement of one step [m]")
    max_step_yaw_rad: float = Field(0.2, gt=0.0, description="largest base turn per gait cycle [rad]")
    step_height_m: float = Field(0.06, gt=0.0, description="swing foot apex above the ground [m]")
    swing_s: float = Field(0.3, gt=0.0, description="duration of one foot swing [s]")
    shift_s: float = Field(0.35, gt=0.0, description="time to move the CoM over the three stance feet before a swing [s]")
    walking_tcp_weight_scale: float = Field(
        0.1, gt=0.0, le=1.0, description="crawl: TCP task weights are scaled by this while stepping"
    )
    reach_x_m: float = Field(0.45, description="TCP distance ahead of the base that stepping aims for [m]")
    trot_start_s: float = Field(0.3, ge=0.0, description="trot: all feet down while the CoM moves over the diagonals first [s]")
    trot_swing_s: float = Field(0.2, gt=0.0, description="trot: duration of one pair's swing [s]")
    trot_double_support_s: float = Field(0.05, ge=0.0, description="trot: all four feet down between swings [s]")
    trot_step_height_m: float = Field(0.05, gt=0.0, description="trot: swing foot apex above the ground [m]")
    trot_max_speed_m_s: float = Field(0.25, gt=0.0, description="trot: fastest body speed [m/s]")
    trot_max_yaw_rate_rad_s: float = Field(0.5, gt=0.0, description="trot: fastest body turn [rad/s]")
    trot_max_acceleration_m_s2: float = Field(0.5, gt=0.0, description="trot: body acceleration (and rad/s^2) [m/s^2]")
    trot_gain_1_s: float = Field(2.0, gt=0.0, description="trot: body velocity per metre (radian) of distance to its goal [1/s]")
    trot_trigger_m: float = Field(0.1, gt=0.0, description="trot: start when the body should move this far [m]")
    trot_stop_m: float = Field(0.03, gt=0.0, description="trot: stop once the body is this close to its goal [m]")
    trot_stop_yaw_rad: float = Field(0.1, gt=0.0, description="trot: and turned this close [rad]")
    trot_settle_m: float = Field(0.02, gt=0.0, description="trot: and every foot this close to its default place [m]")


#: the **balance options**: stronger pulls of the base towards its stance pose and of the CoM
#: towards its place over the feet (``--controller-options`` / ``[controller] options``). On
#: targets out of reach the defaults lean and crouch after them and tip the robot over; with
#: these the hand falls short instead. Measured (README, "Status"): the paper's random recipe
#: 94 % survival of 50 (defaults 0 %), its pushing recipe 100 % of 50 (defaults 0 %); on the
#: recorded sets the toss stays within 2 cm / 3 deg (1.48 cm, 1.06 deg) but the cup does not
#: (2.13 cm, 3.87 deg; defaults 1.24 cm, 2.38 deg), so they are not the defaults.
BALANCE_OPTIONS = {
    "base_position_weight": 1.0,
    "base_height_weight": 10.0,
    "base_orientation_weight": 0.5,
    "com_centering_weight": 10.0,
}
