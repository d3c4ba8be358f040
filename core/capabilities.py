"""Typed embodiment capabilities: data that decides which checks and pairings apply."""

from __future__ import annotations

import enum


class Capability(str, enum.Enum):
    """What an embodiment can do. Tasks declare the ones they need."""

    FIXED_BASE = "fixed_base"  #: the base never moves (a table-mounted arm)
    MOBILE_BASE = "mobile_base"  #: the TCP can travel beyond one arm's reach (legs, hand-held)
    LEGGED = "legged"  #: the base is carried on legs that must keep balance
    GRIPPER = "gripper"  #: a parallel gripper with a width command [m]
    WRIST_CAMERA = "wrist_camera"  #: a camera rigidly attached to the TCP (UMI geometry)
    FLOATING = "floating"  #: the TCP is a free body (the hand-held UMI gripper)
