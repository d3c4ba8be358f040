"""The ``Embodiment`` interface: a body that carries a TCP.

Invariants every embodiment keeps (checked by :mod:`core.testing.embodiment`):

* ``joint_names`` has ``n`` entries and fixes the order of every joint vector (``q``, ``qd``,
  targets, torques) that crosses an interface. For a floating gripper the "joints" are the
  TCP pose coordinates ``(x, y, z, qw, qx, qy, qz)`` in the base frame.
* ``build_spec()`` returns a *fresh* ``mujoco.MjSpec`` of the robot alone. Its root body is
  named ``base_body``; it carries the site ``tcp_site`` whose frame is the UMI TCP (x right,
  y down, z forward along the fingers) and, with :attr:`Capability.WRIST_CAMERA`, the camera
  ``wrist_camera``. MuJoCo cameras look along -z with +y up; the optical frame (z forward,
  y down) is that camera frame rotated by pi about x.
* ``T_tcp_camera`` is the transform from the wrist camera's optical frame to the TCP that the
  embodiment promises. UMI's invariant: it must equal the data collector's (facts: translation
  (0, 0.086, 0.21965) m from lens to TCP, no rotation, i.e. ``T_camera_tcp`` has that
  translation). The contract suite measures it in the compiled model.
* ``make_actuator(model, data)`` returns the low-level loop that turns a ``JointCommand`` into
  ``data.ctrl`` / torques at the physics rate (gains, motor delay and torque clips live there).
* The gripper width range is ``gripper_range`` [m].
* ``tcp_response()`` says how the TCP follows its targets when that is not stiffly (a hand-held
  gripper on an impedance: :class:`core.tcp_response.TcpResponse`), so that a run can make
  another body respond the same way (``[run] tcp_response_of``); ``None``: it tracks them
  stiffly.
"""

from __future__ import annotations

from abc import ABC, abstractmethod

import mujoco
import numpy as np

from core.capabilities import Capability
from core.tcp_response import TcpResponse
from core.values import JointCommand, RobotState


class SimActuator(ABC):
    """Low-level actuation of an embodiment in MuJoCo, called once per physics step."""

    @abstractmethod
    def reset(self, q: np.ndarray, gripper_width: float) -> None:
        """Set the hold targets to ``q`` ``(n,)`` and ``gripper_width`` [m]."""

    @abstractmethod
    def set_command(self, command: JointCommand) -> None:
        """Latch a new command (applied from the next physics step, after any motor delay)."""

    @abstractmethod
    def apply(self) -> None:
        """Write ``data.ctrl`` (and any applied forces) for the coming ``mj_step``."""

    @abstractmethod
    def read_state(self, t: float) -> RobotState:
        """Proprioception from the simulation at time ``t`` [s]."""

    @abstractmethod
    def set_joint_positions(self, q: np.ndarray, gripper_width: float) -> None:
        """Teleport the robot to ``q`` (episode reset only; zeroes velocities)."""


class Embodiment(ABC):
    """A robot (or the hand-held gripper) that tracks TCP targets. See the module docstring."""

    name: str
    capabilities: frozenset[Capability]
    joint_names: tuple[str, ...]
    base_body: str = "base"
    tcp_site: str = "tcp"
    wrist_camera: str = "wrist_camera"
    gripper_range: tuple[float, float] = (0.0, 0.085)
    #: fastest gripper width change the hardware allows [m/s] (ARX5: 0.1)
    gripper_max_speed: float = float("inf")
    default_controller: str
    #: Camera optical frame -> TCP (the embodiment's promise), ``(4, 4)``.
    T_camera_tcp: np.ndarray

    @property
    def num_joints(self) -> int:
        return len(self.joint_names)

    def has(self, capability: Capability) -> bool:
        return capability in self.capabilities

    @abstractmethod
    def build_spec(self) -> mujoco.MjSpec:
        """A fresh MjSpec of the robot alone (root body ``base_body``)."""

    @abstractmethod
    def default_joint_positions(self) -> np.ndarray:
        """The nominal configuration ``(n,)`` an episode starts from."""

    @abstractmethod
    def joint_limits(self) -> tuple[np.ndarray, np.ndarray]:
        """Lower and upper joint position limits ``(n,)`` each."""

    def joint_velocity_limits(self) -> np.ndarray:
        """Joint speed limits ``(n,)`` [rad/s or m/s] the safety layer enforces (default: none)."""
        return np.full(self.num_joints, np.inf)

    @abstractmethod
    def make_actuator(self, model: mujoco.MjModel, data: mujoco.MjData) -> SimActuator:
        """The low-level loop for a compiled scene that contains this robot."""

    def tcp_response(self) -> TcpResponse | None:
        """How the TCP follows its targets in free space, or ``None``: stiffly, as a position-
        controlled arm does (the default). See :mod:`core.tcp_response`."""
        return None

    def safety_overrides(self) -> dict[str, object]:
        """Safety-layer thresholds this embodiment needs (see :class:`core.runtime.safety.SafetyConfig`)."""
        return {}

    def fall_reason(self, T_world_base: np.ndarray) -> str:
        """Why the robot counts as fallen with its base at ``T_world_base`` ``(4, 4)`` (world, floor
        at z = 0), or ``""``. The episode ends there, as a failure. Default: never (a fixed or
        hand-held body does not fall); legged bodies override it."""
        return ""

    def nominal_base_height(self) -> float:
        """Height [m] of the base origin above the floor (or mount) when standing."""
        return 0.0
