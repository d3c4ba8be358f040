"""How a cup episode ended, read from the objects' final state (an episode log's ``final_state``).

The task's success is all-or-nothing (:meth:`~tasks.cup_rearrangement.task.CupRearrangementTask.unmet_conditions`);
this module holds its pose conditions (``is_upright``, ``is_centred``, ``is_handle_left``, which
the task checks too) and sorts the episodes that failed by what went wrong, in this order:

* ``tipped``: the cup's axis beyond ``tilt_tolerance_deg`` of vertical (on its side, or
  tilted in the hand);
* ``off centre``: upright, its centre beyond ``centre_tolerance_m`` of the saucer's;
* ``handle wrong way``: upright and centred, the handle more than 90 deg from the task's +y
  (turned the other way round: the grasp's side of the hand read wrong);
* ``handle off``: upright and centred, the handle beyond ``handle_tolerance_deg`` but within
  90 deg (turned the right way, not far enough or too far);
* ``not let go``: upright, centred, handle left, but not resting on the saucer (still held,
  above it, or moving).

All poses are ``(4, 4)`` in the task frame (:mod:`tasks.cup_rearrangement.scene`).
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from core import geometry as geo
from tasks.cup_rearrangement.config import CupRearrangementOptions
from tasks.cup_rearrangement.scene import handle_error

#: the failure kinds, in the order they are checked
FAILURE_KINDS = ("tipped", "off centre", "handle wrong way", "handle off", "not let go")


def handle_error_deg(T_task_cup: np.ndarray) -> float:
    """Signed angle [deg] from the task's +y to the handle's direction, in [-180, 180)."""
    return float(np.degrees(handle_error(np.asarray(T_task_cup)[:3, :3])))


def is_upright(T_task_cup: np.ndarray, o: CupRearrangementOptions) -> bool:
    """The cup's axis within ``tilt_tolerance_deg`` of vertical (a success condition)."""
    return geo.tilt_angle(T_task_cup[:3, :3]) <= np.radians(o.tilt_tolerance_deg)


def is_centred(T_task_cup: np.ndarray, T_task_saucer: np.ndarray, o: CupRearrangementOptions) -> bool:
    """Cup and saucer centres within ``centre_tolerance_m`` horizontally (a success condition)."""
    return np.linalg.norm(T_task_cup[:2, 3] - T_task_saucer[:2, 3]) <= o.centre_tolerance_m


def is_handle_left(T_task_cup: np.ndarray, o: CupRearrangementOptions) -> bool:
    """The handle within ``handle_tolerance_deg`` of the task's +y (a success condition)."""
    return abs(handle_error(T_task_cup[:3, :3])) <= np.radians(o.handle_tolerance_deg)


def failure_kind(final_state: Mapping[str, np.ndarray], options: CupRearrangementOptions | None = None) -> str:
    """The first of :data:`FAILURE_KINDS` the final state shows; ``final_state`` needs
    ``cup_pose`` and ``saucer_pose``. Only meaningful for an episode that failed: a state
    that meets the pose conditions reads ``not let go``."""
    o = options or CupRearrangementOptions()
    try:
        T_cup = np.asarray(final_state["cup_pose"], dtype=float)
        T_saucer = np.asarray(final_state["saucer_pose"], dtype=float)
    except KeyError as missing:
        raise ValueError(
            f"a cup episode's final state needs 'cup_pose' and 'saucer_pose'; it has {sorted(final_state)} "
            f"(missing {missing})"
        ) from None
    if T_cup.shape != (4, 4) or T_saucer.shape != (4, 4):
        raise ValueError(f"cup_pose and saucer_pose must be (4, 4) transforms, got {T_cup.shape} and {T_saucer.shape}")
    if not is_upright(T_cup, o):
        return "tipped"
    if not is_centred(T_cup, T_saucer, o):
        return "off centre"
    if not is_handle_left(T_cup, o):
        return "handle wrong way" if abs(handle_error_deg(T_cup)) > 90.0 else "handle off"
    return "not let go"
