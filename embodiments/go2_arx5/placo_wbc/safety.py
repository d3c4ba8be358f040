"""Reasons to stop tracking and hold: the checks the whole-body controller runs every step.

Each check returns ``""`` when all is well, otherwise a short human-readable reason that the
controller records in ``last_hold_reason``. A fall latches until the next ``reset``; the
other holds end as soon as their cause is gone (a jumped target must come back within
``max_target_jump_m`` of the last target that was tracked).
"""

from __future__ import annotations

import math

import numpy as np

from core.values import OdometryReading, PreviewTargets, RobotState
from embodiments.go2_arx5.placo_wbc.config import PlacoWbcOptions


def check_state(state: RobotState) -> str:
    for name in ("q", "qd", "gravity_base"):
        if not np.isfinite(getattr(state, name)).all():
            return f"robot state {name} is not finite"
    if not math.isfinite(state.base_height):
        return "robot state base_height is not finite"
    if not np.any(state.gravity_base):
        return "robot state gravity_base is zero (no IMU reading); expected the gravity direction"
    return ""


def check_fallen(state: RobotState, options: PlacoWbcOptions, check_height: bool = True) -> str:
    if check_height and state.base_height < options.min_base_height_m:
        return f"fallen: base height {state.base_height:.3f} m < {options.min_base_height_m:.3f} m"
    gx, gy, gz = (float(v) for v in state.gravity_base)
    tilt = math.acos(min(max(-gz / math.sqrt(gx * gx + gy * gy + gz * gz), -1.0), 1.0))
    if tilt > options.max_base_tilt_rad:
        return f"fallen: base tilt {np.degrees(tilt):.1f} deg > {np.degrees(options.max_base_tilt_rad):.1f} deg"
    return ""


def check_odometry(odometry: OdometryReading) -> str:
    if not odometry.valid:
        return f"odometry invalid{': ' + odometry.reason if odometry.reason else ''}"
    if not np.isfinite(odometry.T_task_base).all():
        return "odometry pose is not finite"
    return ""


def check_preview(preview: PreviewTargets | None) -> str:
    if preview is None:
        return "no trajectory yet"
    if not (np.isfinite(preview.T_task_tcp).all() and np.isfinite(preview.gripper_width).all()):
        return "target is not finite (NaN or Inf)"
    return ""


def check_jump(p_task: np.ndarray, last_p_task: np.ndarray | None, options: PlacoWbcOptions) -> str:
    if last_p_task is None:
        return ""
    d = p_task - last_p_task
    jump = math.sqrt(d @ d)
    if jump > options.max_target_jump_m:
        return f"target jumped {jump:.3f} m > {options.max_target_jump_m:.3f} m"
    return ""
