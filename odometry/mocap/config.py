"""Options of the ``mocap`` odometry source (OptiTrack Motive over NatNet 4.1)."""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator

from odometry._frames import check_rotation_rows


class MocapOptions(BaseModel):
    """Where Motive streams, which rigid body is the robot base, and the frames around it."""

    model_config = ConfigDict(extra="forbid")

    rigid_body: int | str = Field(1, description="The robot's rigid body: its streaming ID (int) or its name in Motive (str).")
    server_address: str = Field("127.0.0.1", description="IP address of the Motive computer.")
    local_address: str = Field(
        "0.0.0.0", description="This computer's address on the mocap network (multicast interface, unicast bind)."
    )
    multicast: bool = Field(True, description="Motive's transmission type: multicast (True) or unicast (False).")
    multicast_group: str = Field("239.255.42.99", description="Motive's multicast group.")
    command_port: int = Field(1510, ge=1, le=65535, description="Motive's command port (UDP).")
    data_port: int = Field(1511, ge=1, le=65535, description="Motive's data port (UDP, multicast).")
    up_axis: Literal["y", "z"] = Field(
        "y", description="Motive's streaming up axis (Motive's default is y); turned into a z-up world."
    )
    mount_translation_m: tuple[float, float, float] = Field(
        (0.0, 0.0, 0.0), description="T_body_base translation: the base origin in the rigid body frame [m]."
    )
    mount_rotation_rows: tuple[tuple[float, float, float], ...] | None = Field(
        None,
        description="T_body_base rotation as 3 rows; None = the rigid body was created with the robot "
        "upright facing the world's +x, so its axes are Motive's world axes (see README).",
    )
    anchor: Literal["fixed", "first_pose"] = Field(
        "fixed",
        description="'fixed': task frame = the z-up Motive world moved by task_world_*; 'first_pose': the "
        "first good pose after each reset reads as the reset pose (position and yaw).",
    )
    task_world_translation_m: tuple[float, float, float] = Field(
        (0.0, 0.0, 0.0), description="'fixed' anchor: origin of the z-up Motive world in the task frame [m]."
    )
    task_world_yaw_rad: float = Field(0.0, description="'fixed' anchor: yaw of the z-up Motive world in the task frame.")
    latency_s: float = Field(
        0.008, ge=0.0, description="Assumed capture-to-arrival latency [s] when a frame has no usable hi-res stamps."
    )
    network_latency_s: float = Field(
        0.0005, ge=0.0, description="Network delay [s] added to Motive's own reported latency (hi-res stamps)."
    )
    timeout_s: float = Field(0.1, gt=0.0, description="No tracked pose for this long [s] -> reading invalid.")
    request_interval_s: float = Field(
        1.0, gt=0.0, description="Resend connect / model-definition requests until answered, this often [s]."
    )
    keepalive_interval_s: float = Field(1.0, gt=0.0, description="Unicast keep-alive period [s].")
    resync_after: int = Field(10, ge=1, description="After this many consecutive out-of-order frames, accept the new numbering.")
    log_interval_s: float = Field(1.0, gt=0.0, description="At most one warning per drop reason per interval [s].")

    @field_validator("mount_rotation_rows")
    @classmethod
    def _rotation(cls, rows):
        if rows is not None:
            check_rotation_rows(rows)
        return rows
