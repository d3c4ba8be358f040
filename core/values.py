"""Typed, timestamped values that cross an interface.

Times are seconds on the run's clock (:mod:`core.clock`); poses are ``(4, 4)`` homogeneous
transforms named ``T_<to>_<from>`` (see :mod:`core.geometry`); lengths in metres, angles in
radians, joint quantities ordered as the embodiment's ``joint_names``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class OdometryReading:
    """Where the robot base is in the task frame, as a source last knew it.

    ``stamp`` is the time the pose was *measured* (not received); ``age = now - stamp`` at the
    time of the read. ``valid`` is False when the source has no pose yet or its tracker lost
    it; ``T_task_base`` is then the last known pose (identity if none) and must not be used.
    """

    stamp: float
    T_task_base: np.ndarray
    valid: bool
    age: float = 0.0
    reason: str = ""


@dataclass(frozen=True)
class RobotState:
    """Proprioception of an embodiment at time ``t``.

    ``q``/``qd``: joint positions [rad or m] / velocities, shape ``(n,)``; ``tau``: applied joint
    torques [N m], ``(n,)``; ``T_base_tcp``: TCP in the base frame from the robot's own
    kinematics; ``gripper_width`` [m]. Floating-base extras are in the base frame:
    ``gravity_base`` (unit vector, ``(3,)``), ``angvel_base`` [rad/s] ``(3,)``, ``linvel_base``
    [m/s] ``(3,)``, and ``base_height`` [m] above the floor (sim or estimator).
    """

    t: float
    q: np.ndarray
    qd: np.ndarray
    tau: np.ndarray
    T_base_tcp: np.ndarray
    gripper_width: float
    gravity_base: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, -1.0]))
    angvel_base: np.ndarray = field(default_factory=lambda: np.zeros(3))
    linvel_base: np.ndarray = field(default_factory=lambda: np.zeros(3))
    base_height: float = 0.0


@dataclass(frozen=True)
class JointCommand:
    """Targets for the embodiment's low-level loop at time ``t``.

    ``position``/``velocity``: targets ``(n,)``; ``torque``: feed-forward ``(n,)`` [N m];
    ``gripper_width`` [m]. The embodiment's actuator turns them into torques at the physics
    rate with its own gains, delay and clips.
    """

    t: float
    position: np.ndarray
    velocity: np.ndarray
    torque: np.ndarray
    gripper_width: float
    hold: bool = False  #: True when this is a safe-hold command, not a tracking one


@dataclass(frozen=True)
class PreviewTargets:
    """Target TCP poses sampled from the trajectory buffer for the controller.

    ``times``: absolute sample times ``(k,)`` = now + the controller's preview offsets;
    ``T_task_tcp``: ``(k, 4, 4)`` targets in the task frame; ``gripper_width``: ``(k,)`` [m].
    """

    now: float
    times: np.ndarray
    T_task_tcp: np.ndarray
    gripper_width: np.ndarray


@dataclass(frozen=True)
class CameraFrame:
    """One RGB image: ``rgb`` ``(H, W, 3)`` uint8, taken at ``stamp`` by camera ``name``."""

    stamp: float
    name: str
    rgb: np.ndarray


@dataclass(frozen=True)
class Observation:
    """What a trajectory policy sees at time ``t``.

    ``T_task_tcp``: the TCP in the task frame as the robot estimates it (odometry + kinematics);
    ``gripper_width`` [m]; ``images``: camera name -> frame (only those the policy asked for);
    ``privileged``: the task's ground-truth object state (scripted experts only), name ->
    array, in the task frame.
    """

    t: float
    T_task_tcp: np.ndarray
    gripper_width: float
    images: dict[str, CameraFrame] = field(default_factory=dict)
    privileged: dict[str, np.ndarray] = field(default_factory=dict)
