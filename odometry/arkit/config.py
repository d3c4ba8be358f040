"""Options of the ``arkit`` odometry source (iPhoneVIO app over Socket.IO)."""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator

from odometry._frames import check_rotation_rows

#: the paper's rear mount, phone facing back at 60 deg (facts §7): T_phone_base, base in phone
MOUNT_TRANSLATION_M = (0.036827, -0.08479177, 0.17114034)
MOUNT_ROTATION_ROWS = ((0.0, 1.0, 0.0), (0.5, 0.0, 0.866), (0.866, 0.0, -0.5))


class ArkitOptions(BaseModel):
    """Where to listen, how to map phone time, the phone mount and the task-frame anchor."""

    model_config = ConfigDict(extra="forbid")

    host: str = Field("0.0.0.0", description="Interface to listen on ('0.0.0.0' = all; '127.0.0.1' for tests).")
    port: int = Field(5555, ge=0, le=65535, description="TCP port of the Socket.IO server (0 = a free port).")
    latency_s: float = Field(
        0.140,
        ge=0.0,
        description="Capture-to-arrival delay [s] that an offset estimated from arrivals cannot see; "
        "subtracted from the mapped stamps so that `age` is the age of the measurement.",
    )
    clock_window: int = Field(15, ge=1, description="Clock offset = median of the last N (receive - phone time).")
    clock_jump_s: float = Field(
        0.5, gt=0.0, description="An offset sample this far [s] from the median is a clock jump and is dropped."
    )
    resync_after: int = Field(
        10, ge=1, description="After this many consecutive clock drops (jump / out of order), re-learn the clock."
    )
    timeout_s: float = Field(0.5, gt=0.0, description="No good packet for this long [s] -> reading invalid.")
    mount_translation_m: tuple[float, float, float] = Field(
        MOUNT_TRANSLATION_M, description="T_phone_base translation: the base origin in the phone frame [m]."
    )
    mount_rotation_rows: tuple[tuple[float, float, float], ...] = Field(
        MOUNT_ROTATION_ROWS,
        description="T_phone_base rotation as 3 rows (columns = base axes in the phone frame); "
        "re-orthonormalised, so 3-digit values are fine.",
    )
    anchor: Literal["first_pose", "fixed"] = Field(
        "first_pose",
        description="'first_pose': the first good pose after each reset reads as the reset pose's "
        "position and yaw (gravity kept); 'fixed': T_task_world from task_world_* below.",
    )
    task_world_translation_m: tuple[float, float, float] = Field(
        (0.0, 0.0, 0.0), description="'fixed' anchor: origin of the z-up ARKit world in the task frame [m]."
    )
    task_world_yaw_rad: float = Field(0.0, description="'fixed' anchor: yaw of the z-up ARKit world in the task frame.")
    log_interval_s: float = Field(1.0, gt=0.0, description="At most one warning per drop reason per interval [s].")
    max_http_buffer_bytes: int = Field(
        4096, ge=256, description="Socket.IO messages larger than this close the connection (a packet is ~100 B)."
    )

    @field_validator("mount_rotation_rows")
    @classmethod
    def _rotation(cls, rows: tuple[tuple[float, float, float], ...]) -> tuple[tuple[float, float, float], ...]:
        check_rotation_rows(rows)
        return rows
