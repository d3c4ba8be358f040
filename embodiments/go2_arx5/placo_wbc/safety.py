"""Reasons to stop tracking and hold: the checks the whole-body controller runs every step.

Each check returns ``""`` when all is well, otherwise a short human-readable reason that the
controller records in ``last_hold_reason``. A fall latches until the next ``reset``; the
other holds end as soon as their cause is gone (a jumped target must come back within
``max_target_jump_m`` of the last target that was tracked).
"""

from __future__ import annotations

import numpy as np

from core.values import OdometryReading, PreviewTargets, RobotState
from embodiments.go2_arx5.placo_wbc.config import PlacoWbcOptions


def check_state(state: RobotState) -> str:
    for name in ("q", "qd", "gravity_base"):
        if not np.all(np.isfinite(getattr(state, name))):
            return f"robot state {name} is not finite"
    if not np.isfinite(state.base_height):
        return "robot state base_height is not finite"
    return ""


def check_fallen(state: RobotState, options: PlacoWbcOptions, check_height: bool = True) -> str:
    if check_height and state.base_height < options.min_base_height_m:
        return f"fallen: base height {state.base_height:.3f} m < {options.min_base_height_m:.3f} m"
    g = np.asarray(state.gravity_base, float)
    tilt = float(np.arccos(np.clip(-g[2] / np.linalg.norm(g), -1.0, 1.0)))
    if tilt > options.max_base_tilt_rad:
        return f"fallen: base tilt {np.degrees(tilt):.1f} deg > {np.degrees(options.max_base_tilt_rad):.1f} deg"
    return ""


def check_odometry(odometry: OdometryReading) -> str:
    if not odometry.valid:
        return f"odometry invalid{': ' + odometry.reason if odometry.reason else ''}"
    if not np.all(np.isfinite(odometry.T_task_base)):
        return "odometry pose is not finite"
    return ""


def check_preview(preview: PreviewTargets | None) -> str:
    if preview is None:
        return "no trajectory yet"
    if not (np.all(np.isfinite(preview.T_task_tcp)) and np.all(np.isfinite(preview.gripper_width))):
        return "target is not finite (NaN or Inf)"
    return ""


def check_jump(p_task: np.ndarray, last_p_task: np.ndarray | None, options: PlacoWbcOptions) -> str:
    if last_p_task is None:
        return ""
    jump = float(np.linalg.norm(p_task - last_p_task))
    if jump > options.max_target_jump_m:
        return f"target jumped {jump:.3f} m > {options.max_target_jump_m:.3f} m"
    return ""
