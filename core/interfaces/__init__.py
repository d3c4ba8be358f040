"""The five plugin interfaces. Each module holds one ABC and its documented invariants."""

from core.interfaces.controller import Controller
from core.interfaces.embodiment import Embodiment, SimActuator
from core.interfaces.odometry import OdometrySource
from core.interfaces.policy import ObservationSpec, TrajectoryPolicy
from core.interfaces.task import Task

__all__ = [
    "Controller",
    "Embodiment",
    "ObservationSpec",
    "OdometrySource",
    "SimActuator",
    "Task",
    "TrajectoryPolicy",
]
