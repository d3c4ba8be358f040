"""The ``Task`` interface: a scene, a task frame, a randomised start and a success predicate.

Invariants (checked by :mod:`core.testing.task`):

* ``build_scene()`` returns a fresh ``mujoco.MjSpec`` of the world (floor, furniture, objects)
  without any robot; every name in it starts with the task's ``name`` or is ``floor``.
* ``T_world_task`` ``(4, 4)`` fixes the task frame in the MuJoCo world; all targets, object
  states and odometry live in it.
* ``robot_placement(embodiment)`` gives ``T_task_base`` where that embodiment's base starts.
* ``reset(scene, rng)`` randomises the objects reproducibly from ``rng`` only.
* ``success(scene)`` is a pure function of the simulation state.
* ``required_capabilities`` are checked against the embodiment before anything runs.
* ``ready_tcp_pose()`` (optional) is where a hand-held gripper starts, ``T_task_tcp``: the first
  view a policy trained on such demonstrations expects (``[run] start_at_ready_pose``).
* ``set_object_pose(scene, name, T)`` (optional) puts the object whose pose
  ``privileged_state`` reports as ``name`` at ``T``: reading it back gives ``T``.
"""

from __future__ import annotations

from abc import ABC, abstractmethod

import mujoco
import numpy as np

from core.capabilities import Capability
from core.interfaces.embodiment import Embodiment


class Task(ABC):
    """A manipulation task in MuJoCo. See the module docstring."""

    name: str
    required_capabilities: frozenset[Capability] = frozenset()
    episode_length_s: float = 10.0
    T_world_task: np.ndarray = np.eye(4)

    @abstractmethod
    def build_scene(self) -> mujoco.MjSpec:
        """A fresh MjSpec of the world without the robot."""

    @abstractmethod
    def robot_placement(self, embodiment: Embodiment) -> np.ndarray:
        """Initial ``T_task_base`` of ``embodiment``'s base."""

    @abstractmethod
    def reset(self, model: mujoco.MjModel, data: mujoco.MjData, rng: np.random.Generator) -> None:
        """Randomise object poses (after the robot has been placed)."""

    @abstractmethod
    def success(self, model: mujoco.MjModel, data: mujoco.MjData) -> bool:
        """Whether the task is solved in the current state."""

    def unmet_conditions(self, model: mujoco.MjModel, data: mujoco.MjData) -> list[str]:
        """The success conditions that do not hold, in words (empty: solved). A task that does
        not break its success down keeps this default: one generic reason when not solved."""
        return [] if self.success(model, data) else ["task not solved"]

    def failure(self, model: mujoco.MjModel, data: mujoco.MjData) -> str:
        """A non-empty reason when the episode must end early (a fall, a forbidden contact)."""
        return ""

    def privileged_state(self, model: mujoco.MjModel, data: mujoco.MjData) -> dict[str, np.ndarray]:
        """Ground-truth object state in the task frame, for scripted experts; an episode's log
        also records it once at the end (the ``result`` event's ``final_state``)."""
        return {}

    def ready_tcp_pose(self) -> np.ndarray | None:
        """``(4, 4)`` TCP pose in the task frame episodes start from when the run config asks for
        it (:mod:`core.runtime.ready_pose`); None: the task has none."""
        return None

    def set_object_pose(self, model: mujoco.MjModel, data: mujoco.MjData, name: str, T_task_object: np.ndarray) -> None:
        """Teleport the object whose ``(4, 4)`` pose :meth:`privileged_state` reports as ``name`` to
        ``T_task_object`` (task frame), at rest, without a forward call. Used to stage scenes
        (``mobilize collect-views``); a task that cannot place its objects keeps this default."""
        raise NotImplementedError(f"task {self.name!r} cannot place its objects (it does not implement set_object_pose)")
