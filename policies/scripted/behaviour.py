"""The base of the scripted behaviours: a phase machine that re-plans from each observation.

A behaviour keeps its current :class:`~policies.scripted.plan.Plan` and phase between calls.
Each call (:meth:`Behaviour.update`) it reads the privileged object state and the observed
TCP, decides whether the phase is over or has failed (the cup slipped, the kettlebell left the
push line ...), and returns the plan to emit from ``obs.t`` on. A new plan starts from the
*commanded* pose at ``obs.t`` (the old plan's), so successive predictions join without a jump;
when the TCP is far from its command (it was blocked) it starts from the observed TCP.
"""

from __future__ import annotations

from abc import ABC, abstractmethod

import numpy as np

from core import geometry as geo
from core.errors import ConfigError
from core.values import Observation
from policies.scripted.config import ScriptedOptions
from policies.scripted.plan import Plan

#: a new plan starts from the observed TCP when the command is farther than this [m]
#: (a behaviour may set its own :attr:`Behaviour.resync_distance_m`)
RESYNC_DISTANCE_M = 0.05


class Behaviour(ABC):
    """One task's scripted expert. Subclasses set the timing and implement :meth:`update`."""

    task: str
    rate_hz: float
    horizon_steps: int
    step_dt_s: float
    #: privileged keys the behaviour reads (the task's ``privileged_state``)
    required_keys: tuple[str, ...] = ()
    #: the command is dropped for the observed TCP when they are farther apart than this [m]
    resync_distance_m: float = RESYNC_DISTANCE_M

    def __init__(self, options: ScriptedOptions) -> None:
        self.options = options
        self.speed = options.max_speed_m_s
        self.turn_rate = options.max_angular_speed_rad_s
        self.plan: Plan | None = None
        self.phase = "start"
        #: usable wrist roll [rad] either side of neutral, None = unlimited (set by the policy)
        self.wrist_roll_limit: float | None = None
        #: (time, phase) each time the phase changed (tests and debugging read it)
        self.history: list[tuple[float, str]] = []

    def reset(self) -> None:
        self.plan = None
        self.phase = "start"
        self.history = []

    @abstractmethod
    def update(self, obs: Observation) -> Plan:
        """The plan to emit from ``obs.t`` on (see the module docstring)."""

    # --- helpers ------------------------------------------------------------------------

    def state(self, obs: Observation) -> dict[str, np.ndarray]:
        """The privileged state, checked for the keys this behaviour needs."""
        missing = [k for k in self.required_keys if k not in obs.privileged]
        if missing:
            raise ConfigError(
                f"scripted behaviour {self.task!r} needs privileged keys {missing} from task {self.task!r}, "
                f"got {sorted(obs.privileged)}; run it with the {self.task!r} task"
            )
        return obs.privileged

    def set_phase(self, t: float, phase: str) -> None:
        self.phase = phase
        self.history.append((t, phase))

    def commanded(self, obs: Observation) -> tuple[np.ndarray, float]:
        """The pose and width the current plan commands at ``obs.t`` (or the observed ones)."""
        if self.plan is None:
            return obs.T_task_tcp, obs.gripper_width
        T, w = self.plan.pose_at(obs.t)
        if np.linalg.norm(T[:3, 3] - obs.T_task_tcp[:3, 3]) > self.resync_distance_m:
            return obs.T_task_tcp, w
        return T, w

    def new_plan(self, obs: Observation) -> Plan:
        """An empty plan starting at ``obs.t`` from the commanded pose."""
        T, w = self.commanded(obs)
        return Plan(obs.t, T, w)

    def move(self, plan: Plan, T: np.ndarray, width: float | None = None, slow: float = 1.0, min_duration: float = 0.0) -> Plan:
        """``plan.move`` at the configured speeds divided by ``slow``."""
        return plan.move(T, speed=self.speed / slow, angular_speed=self.turn_rate / slow, width=width, min_duration=min_duration)


def tcp_in(obs: Observation, T_task_x: np.ndarray) -> np.ndarray:
    """``T_tcp_x``: a task-frame pose seen from the observed TCP."""
    return geo.relative_transform(obs.T_task_tcp, T_task_x)
