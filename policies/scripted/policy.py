"""``scripted``: privileged-state experts, one behaviour per task, emitting task-frame TCP plans.

The behaviour is chosen by ``options.behaviour`` or else the run's task name
(``context.task_name``) through :data:`BEHAVIOURS`. Each call of :meth:`ScriptedPolicy.predict`
hands the observation to the behaviour's phase machine and returns ``horizon_steps``
waypoints ``step_dt_s`` apart from ``obs.t`` on (task frame, gripper widths in metres).
The behaviours speak only TCP poses (UMI TCP: z forward along the fingers), so they run on
any embodiment with a gripper.
"""

from __future__ import annotations

import numpy as np

from core.capabilities import Capability
from core.errors import ConfigError
from core.interfaces.policy import ObservationSpec, TrajectoryPolicy
from core.registry import BuildContext
from core.trajectory import Trajectory
from core.values import Observation
from policies.scripted.behaviour import Behaviour
from policies.scripted.config import ScriptedOptions
from policies.scripted.cup import CupBehaviour
from policies.scripted.push import PushBehaviour
from policies.scripted.toss import TossBehaviour

#: task name -> behaviour class
BEHAVIOURS: dict[str, type[Behaviour]] = {
    "cup_rearrangement": CupBehaviour,
    "kettlebell_push": PushBehaviour,
    "ball_toss": TossBehaviour,
}


#: the last joint's half range less this is the usable wrist roll [rad]
WRIST_ROLL_MARGIN_RAD = 0.15


def wrist_roll_limit(context: BuildContext | None) -> float | None:
    """Usable wrist roll [rad] either side of neutral: half the range of the embodiment's last
    joint (a 6-DoF arm's roll about the approach axis) less :data:`WRIST_ROLL_MARGIN_RAD`;
    None (unlimited) for a floating gripper, without an embodiment, or for a wrist turning a
    full circle (half range >= pi)."""
    embodiment = None if context is None else context.embodiment
    if embodiment is None or embodiment.has(Capability.FLOATING) or embodiment.num_joints == 0:
        return None
    lower, upper = embodiment.joint_limits()
    half = 0.5 * float(upper[-1] - lower[-1])
    return None if half >= np.pi else max(half - WRIST_ROLL_MARGIN_RAD, 0.1)


class ScriptedPolicy(TrajectoryPolicy):
    observation_spec = ObservationSpec(privileged=True)

    def __init__(self, options: ScriptedOptions | None = None, context: BuildContext | None = None) -> None:
        self.options = options or ScriptedOptions()
        name = self.options.behaviour or (context.task_name if context is not None else None)
        if name not in BEHAVIOURS:
            raise ConfigError(
                f"the scripted policy has no behaviour for task {name!r}; supported tasks: "
                f"{', '.join(sorted(BEHAVIOURS))} (set policy option 'behaviour' or run one of those tasks)"
            )
        self.behaviour = BEHAVIOURS[name](self.options)
        b = self.behaviour
        b.wrist_roll_limit = self.options.wrist_roll_limit_rad or wrist_roll_limit(context)
        self.rate_hz = self.options.rate_hz or b.rate_hz
        self.horizon_steps = self.options.horizon_steps or b.horizon_steps
        self.step_dt_s = self.options.step_dt_s or b.step_dt_s

    def reset(self, seed: int) -> None:
        self.behaviour.reset()

    def predict(self, obs: Observation) -> Trajectory:
        plan = self.behaviour.update(obs)
        return plan.trajectory(obs.t, self.horizon_steps, self.step_dt_s)
