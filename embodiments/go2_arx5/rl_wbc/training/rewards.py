"""Reward terms of the whole-body controller (facts section 5), batched over robots.

Each term is a function of a :class:`StepState` returning ``(N,)`` raw values; the total is::

    r = clip(sum_i w_i * term_i, 0, inf) * scale        (weights in RewardWeights, scale 0.02)

``pose`` is ``exp(-|dp|^2 / sigma_p) * exp(-angle / sigma_o)`` (the weight 4 makes it
``4 exp(...) exp(...)``), with the sigmas of the curriculum (:mod:`.curriculum`); the others are
penalties (negative weights). Choices where the facts give only a name, stated once here:

* ``collision``: number of bodies in ``RewardConfig.collision_bodies`` (calves, gripper) whose
  contact force exceeds ``collision_force_n``;
* ``joint_limit``: radians beyond the central ``soft_limit_ratio`` (90 %) of each joint range;
* ``foot_load_std``: standard deviation of the four foot contact forces divided by the robot's
  weight (dimensionless: 0 when even, about 0.14 with one foot in the air), so its weight -1 is
  comparable with the pose reward;
* ``feet_under_hips``: horizontal distance of each foot from its hip pitch axis (the thigh
  link origin, above the foot in the default stance), summed over the feet [m];
* ``arm_alignment``: ``joint1^2 + joint5^2`` [rad^2] ("joint1 and joint5 near 0");
* ``base_height``: ``(z_base - 0.35)^2`` [m^2]; ``base_tilt``: ``g_x^2 + g_y^2`` of gravity
  in the base frame.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from embodiments.go2_arx5.rl_wbc.training.config import RewardConfig, RewardWeights

GRAVITY = 9.81  # m/s^2


@dataclass
class StepState:
    """What the reward terms read after one policy step. Shapes ``(N, ...)``."""

    pos_err: np.ndarray  #: (N,) |p_tcp - p_target| [m]
    orn_err: np.ndarray  #: (N,) geodesic angle [rad]
    sigma_p: float  #: [m^2]
    sigma_o: float  #: [rad]
    action: np.ndarray  #: (N, 18)
    last_action: np.ndarray  #: (N, 18)
    qd: np.ndarray  #: (N, 18) [rad/s]
    last_qd: np.ndarray  #: (N, 18)
    dt: float  #: policy period [s]
    q: np.ndarray  #: (N, 18) [rad]
    soft_lower: np.ndarray  #: (18,)
    soft_upper: np.ndarray  #: (18,)
    tau_sq: np.ndarray  #: (N, 18) mean tau^2 over the period
    collisions: np.ndarray  #: (N,) number of penalised bodies in contact
    foot_forces: np.ndarray  #: (N, 4) [N]
    robot_weight: float  #: [N]
    feet_xy: np.ndarray  #: (N, 4, 2) world [m]
    hips_xy: np.ndarray  #: (N, 4, 2)
    arm_yaw_roll: np.ndarray  #: (N, 2) joint1, joint5 [rad]
    base_height: np.ndarray  #: (N,) [m]
    height_target: float
    gravity_base: np.ndarray  #: (N, 3)


def pose(s: StepState) -> np.ndarray:
    return np.exp(-(s.pos_err**2) / s.sigma_p) * np.exp(-s.orn_err / s.sigma_o)


def action_rate(s: StepState) -> np.ndarray:
    return np.sum((s.action - s.last_action) ** 2, axis=1)


def joint_acc(s: StepState) -> np.ndarray:
    return np.sum(((s.qd - s.last_qd) / s.dt) ** 2, axis=1)


def collision(s: StepState) -> np.ndarray:
    return s.collisions.astype(float)


def joint_limit(s: StepState) -> np.ndarray:
    below = np.clip(s.soft_lower - s.q, 0.0, None)
    above = np.clip(s.q - s.soft_upper, 0.0, None)
    return np.sum(below + above, axis=1)


def torque(s: StepState) -> np.ndarray:
    return np.sum(s.tau_sq, axis=1)


def foot_load_std(s: StepState) -> np.ndarray:
    return np.std(s.foot_forces / s.robot_weight, axis=1)


def feet_under_hips(s: StepState) -> np.ndarray:
    return np.sum(np.linalg.norm(s.feet_xy - s.hips_xy, axis=-1), axis=1)


def arm_alignment(s: StepState) -> np.ndarray:
    return np.sum(s.arm_yaw_roll**2, axis=1)


def base_height(s: StepState) -> np.ndarray:
    return (s.base_height - s.height_target) ** 2


def base_tilt(s: StepState) -> np.ndarray:
    return np.sum(s.gravity_base[:, :2] ** 2, axis=1)


#: term name (a field of RewardWeights) -> function
TERMS: dict[str, Callable[[StepState], np.ndarray]] = {
    "pose": pose, "action_rate": action_rate, "joint_acc": joint_acc, "collision": collision,
    "joint_limit": joint_limit, "torque": torque, "foot_load_std": foot_load_std,
    "feet_under_hips": feet_under_hips, "arm_alignment": arm_alignment, "base_height": base_height,
    "base_tilt": base_tilt,
}  # fmt: skip
assert set(TERMS) == set(RewardWeights.model_fields), "every weight needs a term and every term a weight"


def soft_limits(lower: np.ndarray, upper: np.ndarray, ratio: float) -> tuple[np.ndarray, np.ndarray]:
    """The central ``ratio`` of each joint range ``(lower, upper)``."""
    mid, half = (lower + upper) / 2.0, (upper - lower) / 2.0 * ratio
    return mid - half, mid + half


def total_reward(cfg: RewardConfig, s: StepState) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """``(reward (N,), {term: weighted, scaled contribution (N,)})`` (terms with weight 0 skipped)."""
    total = np.zeros(s.pos_err.shape[0])
    parts = {}
    for name, weight in cfg.weights.model_dump().items():
        if weight == 0.0:
            continue
        value = weight * TERMS[name](s)
        parts[name] = value * cfg.scale
        total += value
    if cfg.clip_at_zero:
        total = np.clip(total, 0.0, None)
    return total * cfg.scale, parts
