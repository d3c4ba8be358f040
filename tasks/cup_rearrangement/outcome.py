"""How a cup episode ended, read from the objects' final state (an episode log's ``final_state``).

The task's success is all-or-nothing (:meth:`~tasks.cup_rearrangement.task.CupRearrangementTask.unmet_conditions`);
this module sorts the episodes that failed by what went wrong, checked in this order:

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
    if geo.tilt_angle(T_cup[:3, :3]) > np.radians(o.tilt_tolerance_deg):
        return "tipped"
    if np.linalg.norm(T_cup[:2, 3] - T_saucer[:2, 3]) > o.centre_tolerance_m:
        return "off centre"
    error = abs(handle_error_deg(T_cup))
    if error > 90.0:
        return "handle wrong way"
    if error > o.handle_tolerance_deg:
        return "handle off"
    return "not let go"
