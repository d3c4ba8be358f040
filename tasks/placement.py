"""Where the manipulation tasks put an embodiment, chosen by its capabilities (never its name).

Three kinds of base, tried in this order:

* :attr:`Capability.FLOATING` (the hand-held gripper): the base *is* the TCP start pose;
* :attr:`Capability.FIXED_BASE` (a table-mounted arm): the base on a mount (table edge or
  pedestal) the task provides;
* anything else (legged or wheeled, :attr:`Capability.MOBILE_BASE`): standing on the floor at
  its ``nominal_base_height()``.

All poses are ``T_task_base`` ``(4, 4)`` in the task frame.
"""

from __future__ import annotations

import numpy as np

from core import geometry as geo
from core.capabilities import Capability
from core.interfaces.embodiment import Embodiment
from core.registry import BuildContext

#: TCP level and pointing along task +x (UMI TCP: z forward along the fingers, y down), fingers


def place_embodiment(
    embodiment: Embodiment,
    *,
    T_task_tcp_start: np.ndarray,
    T_task_fixed_mount: np.ndarray,
    floor_xy_yaw: tuple[float, float, float],
    floor_z_task: float,
) -> np.ndarray:
    """``T_task_base`` for ``embodiment`` (see the module docstring).

    ``floor_z_task`` [m] is the floor's height in the task frame (negative when the task frame
    sits on a table top); ``floor_xy_yaw`` = (x [m], y [m], yaw [rad]) of a standing robot.
    """
    if embodiment.has(Capability.FLOATING):
        return np.asarray(T_task_tcp_start, float).copy()
    if embodiment.has(Capability.FIXED_BASE):
        return np.asarray(T_task_fixed_mount, float).copy()
    x, y, yaw = floor_xy_yaw
    return geo.make_transform(geo.yaw_rotation(yaw), np.array([x, y, floor_z_task + embodiment.nominal_base_height()]))


def context_capabilities(context: BuildContext | None) -> frozenset[Capability]:
    """The capabilities of ``context.embodiment`` (empty without a context or embodiment)."""
    embodiment = None if context is None else context.embodiment
    return frozenset(embodiment.capabilities) if embodiment is not None else frozenset()
