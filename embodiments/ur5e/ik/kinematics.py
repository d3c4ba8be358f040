"""What the IK needs from an embodiment: a pinocchio model of a fixed-base arm and a TCP frame.

Any fixed-base arm can use the ``ik`` controller by subclassing :class:`KinematicArm` and
returning :class:`ArmKinematics` from :meth:`KinematicArm.arm_kinematics`. The model's root is
the embodiment's base frame (the MuJoCo ``base_body``); its joints are 1-DoF, in the
embodiment's ``joint_names`` order (``nq == nv == n``); its frame ``tcp_frame`` is the UMI TCP
(the MuJoCo ``tcp_site``). Position and velocity limits are read from the model
(``lowerPositionLimit``, ``upperPositionLimit``, ``velocityLimit``).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from core.errors import ConfigError


@dataclass(frozen=True)
class ArmKinematics:
    """A fixed-base arm's pinocchio model, its TCP frame and its joint order."""

    model: pin.Model
    tcp_frame: str
    joint_names: tuple[str, ...]

    def __post_init__(self) -> None:
        n = len(self.joint_names)
        if self.model.nq != n or self.model.nv != n:
            raise ConfigError(
                f"pinocchio model {self.model.name!r} has nq={self.model.nq}, nv={self.model.nv}; the IK needs "
                f"one 1-DoF joint per embodiment joint ({n}): build the model with revolute/prismatic joints only"
            )
        names = tuple(self.model.names[1:])
        if names != tuple(self.joint_names):
            raise ConfigError(
                f"pinocchio joint order {names} differs from the embodiment's joint_names {self.joint_names}; "
                "add the joints to the model in joint_names order"
            )
        if not self.model.existFrame(self.tcp_frame):
            frames = [f.name for f in self.model.frames]
            raise ConfigError(f"pinocchio model has no frame {self.tcp_frame!r}; its frames are {frames}")
        if not np.all(np.isfinite(self.model.velocityLimit)) or np.any(self.model.velocityLimit <= 0.0):
            raise ConfigError(f"velocity limits must be finite and positive, got {self.model.velocityLimit}")

    @property
    def q_lower(self) -> np.ndarray:
        """Lower joint position limits ``(n,)``."""
        return np.asarray(self.model.lowerPositionLimit, dtype=np.float64).copy()

    @property
    def q_upper(self) -> np.ndarray:
        """Upper joint position limits ``(n,)``."""
        return np.asarray(self.model.upperPositionLimit, dtype=np.float64).copy()

    @property
    def velocity_limit(self) -> np.ndarray:
        """Joint speed limits ``(n,)`` [rad/s or m/s]."""
        return np.asarray(self.model.velocityLimit, dtype=np.float64).copy()


class KinematicArm(ABC):
    """Mixin for embodiments the ``ik`` controller can drive."""

    @abstractmethod
    def arm_kinematics(self) -> ArmKinematics:
        """The arm's kinematic model (a fresh or shared, read-only pinocchio model)."""
