"""Options of the ``scripted`` expert policy."""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field

#: the tasks the scripted expert has a behaviour for
BehaviourName = Literal["cup_rearrangement", "kettlebell_push", "ball_toss"]


class ScriptedOptions(BaseModel):
    """A scripted expert that plans TCP trajectories from the task's privileged object state.

    Rate, horizon and waypoint spacing default to the behaviour's (paper timing, facts §2):
    cup 5 Hz x 16 waypoints 0.05 s apart, push 10 Hz x 32 x 0.05 s, toss 12 Hz x 64 x 0.02 s.
    """

    model_config = ConfigDict(extra="forbid")
    behaviour: BehaviourName | None = Field(
        None, description="which behaviour to run; default: the one named like the run's task"
    )
    rate_hz: float | None = Field(None, gt=0, le=100, description="prediction rate [Hz]; default: the behaviour's")
    horizon_steps: int | None = Field(None, ge=2, description="waypoints per prediction; default: the behaviour's")
    step_dt_s: float | None = Field(None, gt=0, le=0.5, description="waypoint spacing [s]; default: the behaviour's")
    max_speed_m_s: float = Field(0.25, gt=0, le=1.0, description="peak TCP speed of ordinary moves [m/s] (not the toss)")
    max_angular_speed_rad_s: float = Field(2.0, gt=0, le=6.0, description="peak TCP turn rate of ordinary moves [rad/s]")
    wrist_roll_limit_rad: float | None = Field(
        None, gt=0,
        description="largest wrist roll [rad] from the neutral yaw (pointing away from the base) the cup grasp may need; "
        "default: half the range of the embodiment's last joint less 0.15 rad, unlimited for a floating gripper or a "
        "wrist that turns a full circle",
    )
    cup_grasp: Literal["neutral_wrist", "fixed_side"] = Field(
        "neutral_wrist",
        description="which of the two grasps across the cup (perpendicular to the handle): 'neutral_wrist' the one "
        "keeping the wrist's yaw nearest neutral; 'fixed_side' always the one with the handle on the same side of the "
        "hand, so the TCP always ends at yaw +90 deg and the turn left is a function of the wrist's yaw alone",
    )
