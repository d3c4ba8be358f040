"""``rl_wbc``: the learned whole-body controller of the Go2 + ARX5 (UMI on Legs), run with numpy.

Each :meth:`RlWbc.step` (50 Hz):

1. ``T_task_tcp = odometry.T_task_base @ state.T_base_tcp`` (odometry times kinematics), or, while
   ``odometry.valid`` is False, no pose at all: the targets block is then ``-1`` as in training;
2. the preview targets (``preview.T_task_tcp``, sampled by the runtime at ``now +
   preview_offsets``) go into :func:`~.observation.actor_observation` -- the same function the
   training environment uses -- with the joint state, gravity and angular velocity in the base
   frame and the previous action. A policy trained with ``target_frame = "body"`` (the paper's
   ablation) gets them carried along with the base since its first odometry pose after
   :meth:`RlWbc.reset` (:func:`~.observation.carried_with_base`, as in training);
3. the exported MLP (:mod:`.policy_file`) gives the action; the PD targets are
   ``q_default + 0.25 * action`` clipped to the joint limits (:mod:`.action`), with zero velocity
   and feed-forward targets. The embodiment's actuator applies them after its 20 ms motor delay.

Without a trajectory (``preview is None``) the controller holds: every target slot is the
current TCP estimate (a zero relative pose), the policy keeps balance, and the command is marked
``hold=True``. The gripper width is passed through from the first preview slot.

**Quirk** (facts section 5): the published hardware node multiplied the preview offsets by 0, so
every slot got the current target. We sample at the trained preview times by default (as in
training); ``zero_preview_offsets=True`` reproduces the hardware node.
"""

from __future__ import annotations

import numpy as np

from core.errors import CheckpointError, CompatibilityError
from core.interfaces.controller import Controller
from core.values import JointCommand, OdometryReading, PreviewTargets, RobotState
from embodiments.go2_arx5.embodiment import Go2Arx5
from embodiments.go2_arx5.rl_wbc.action import joint_targets
from embodiments.go2_arx5.rl_wbc.config import SHIPPED_POLICY, RlWbcOptions
from embodiments.go2_arx5.rl_wbc.observation import actor_observation, carried_with_base
from embodiments.go2_arx5.rl_wbc.policy_file import NumpyPolicy, load_policy


class RlWbc(Controller):
    """See the module docstring. ``factory(options, context)``; ``context.embodiment`` must be a
    :class:`~embodiments.go2_arx5.embodiment.Go2Arx5` (or pass ``embodiment=``)."""

    def __init__(
        self, options: RlWbcOptions | None = None, context: object | None = None, *, embodiment: Go2Arx5 | None = None
    ) -> None:
        self.options = o = options if options is not None else RlWbcOptions()
        embodiment = embodiment if embodiment is not None else getattr(context, "embodiment", None)
        if not isinstance(embodiment, Go2Arx5):
            raise CompatibilityError(
                f"rl_wbc controls the go2_arx5 embodiment only, got {type(embodiment).__name__}; "
                "use embodiment 'go2_arx5' or pick another controller"
            )
        self.embodiment = embodiment
        path = o.policy if o.policy is not None else SHIPPED_POLICY
        self.policy: NumpyPolicy = load_policy(path)
        spec = self.policy.spec
        o.observation.check_matches(spec.observation, str(path))
        if tuple(spec.joint_names) != tuple(embodiment.joint_names):
            raise CheckpointError(
                f"{path}: policy joints {spec.joint_names} differ from the embodiment's {embodiment.joint_names}"
            )
        self.q_default = embodiment.default_joint_positions()
        if not np.allclose(spec.default_joint_positions, self.q_default, atol=1e-9):
            raise CheckpointError(f"{path}: the policy's default pose differs from the embodiment's; retrain or re-export")
        self.layout = spec.observation
        self.rate_hz = spec.control_rate_hz
        times = np.asarray(self.layout.preview_times, float)
        self.preview_offsets = np.zeros_like(times) if o.zero_preview_offsets else times
        self.lower, self.upper = embodiment.joint_limits()
        self.last_action = np.zeros((1, embodiment.num_joints))
        self.last_observation = np.zeros((1, self.layout.size))  #: the last observation fed to the MLP
        self.T_task_base_start: np.ndarray | None = None

    def reset(self, state: RobotState) -> None:
        self.last_action[:] = 0.0
        self.T_task_base_start = None  # body-frame policies: the first odometry pose after reset

    def step(self, state: RobotState, odometry: OdometryReading, preview: PreviewTargets | None) -> JointCommand:
        k = self.layout.num_previews
        valid = bool(odometry.valid)
        T_task_tcp = odometry.T_task_base @ state.T_base_tcp if valid else np.eye(4)
        if preview is None:
            targets = np.broadcast_to(T_task_tcp, (k, 4, 4))
            width = float(state.gripper_width)
        else:
            if preview.T_task_tcp.shape != (k, 4, 4):
                raise CompatibilityError(
                    f"rl_wbc needs {k} preview targets, one per preview offset, got {preview.T_task_tcp.shape}; "
                    "sample the trajectory at controller.preview_offsets"
                )
            targets = preview.T_task_tcp
            width = float(preview.gripper_width[0])
            if self.policy.spec.target_frame == "body" and valid:
                if self.T_task_base_start is None:
                    self.T_task_base_start = odometry.T_task_base.copy()
                targets = carried_with_base(odometry.T_task_base[None], self.T_task_base_start[None], targets[None])[0]
        obs = actor_observation(
            self.layout, q=state.q[None], qd=state.qd[None], q_default=self.q_default,
            gravity_base=state.gravity_base[None], angvel_base=state.angvel_base[None], T_task_tcp=T_task_tcp[None],
            T_task_targets=targets[None], targets_valid=np.array([valid]), last_action=self.last_action,
            out=self.last_observation,
        )  # fmt: skip
        spec = self.policy.spec
        action = np.clip(self.policy(obs), -spec.action_clip, spec.action_clip)
        self.last_action[:] = action  # as in training: the clipped raw action
        position = joint_targets(action, self.q_default, self.lower, self.upper, spec.action_scale, spec.action_clip)[0]
        n = self.embodiment.num_joints
        return JointCommand(state.t, position, np.zeros(n), np.zeros(n), width, hold=preview is None)
