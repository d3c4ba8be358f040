"""``placo_wbc``: model-based whole-body control of the Go2 + ARX5 at 50 Hz (no training).

Each :meth:`PlacoWbc.step`:

1. checks the robot state (finite, not fallen: base height and tilt limits);
2. estimates the base pose in the IK world ``W`` by leg odometry, its tilt corrected by the IMU
   (:class:`~.estimator.LegOdometry`), and places the task frame there with the odometry
   reading of the same instant (``T_W_task = T_W_base(stamp) @ inv(T_task_base)``);
3. takes the preview target nearest to ``now + motor_delay_s`` (the command it sends acts
   only after the motor delay), checks it (finite, no jump over ``max_target_jump_m``) and
   maps it into ``W``;
4. with ``stepping``, lets the gait (``gait``: :class:`~.gait.CrawlGait` or
   :class:`~.trot.TrotGait`) move the feet when the target leaves the comfortable reach,
   moves the IK's TCP reference towards the target at bounded speed (:mod:`~.reference`) and
   solves one step of the whole-body IK (:class:`~.ik.WholeBodyIK`):
   feet hard, TCP soft, CoM inside the support polygon, base and posture regularised, joint
   position and velocity limits. Leaning and tilting the body to extend the reach come out of
   that QP;
5. returns the IK joint angles as PD position targets, the IK joint velocity as velocity
   targets and static contact-consistent gravity torques (:mod:`embodiments.go2_arx5.statics`)
   as feed-forward, all in the controller joint order.

Holds (``JointCommand.hold=True``, reason in :attr:`PlacoWbc.last_hold_reason`): no
trajectory yet, odometry invalid, target not finite, target jump, IK infeasible: the robot
keeps standing with the TCP frozen where it is (the gait finishes its step). Non-finite state:
the last command is repeated. Fallen: a damped hold at the measured angles with no
feed-forward, latched until :meth:`reset`.

Stand-up: when :meth:`reset` finds the base lower than 80 % of the nominal height, the
joints are first interpolated to the default pose over ``stand_up_s``.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from core import geometry as geo
from core import umi
from core.errors import CompatibilityError, SafetyError
from core.interfaces.controller import Controller
from core.values import JointCommand, OdometryReading, PreviewTargets, RobotState
from embodiments.go2_arx5 import pinocchio_model as pm
from embodiments.go2_arx5 import statics
from embodiments.go2_arx5.embodiment import Go2Arx5
from embodiments.go2_arx5.placo_wbc import safety
from embodiments.go2_arx5.placo_wbc.config import PlacoWbcOptions
from embodiments.go2_arx5.placo_wbc.estimator import LegOdometry, level_rotation, task_in_world
from embodiments.go2_arx5.placo_wbc.gait import CrawlGait, planar_frame
from embodiments.go2_arx5.placo_wbc.hand_force import HandForceEstimator
from embodiments.go2_arx5.placo_wbc.ik import WholeBodyIK
from embodiments.go2_arx5.placo_wbc.reference import rate_limited
from embodiments.go2_arx5.placo_wbc.trot import TrotGait
from embodiments.go2_arx5.stance import foot_positions_in_base

STAND_UP_HEIGHT_RATIO = 0.8  # below this share of the nominal base height, reset stands up first
FLOOR_SNAP_M = 0.03  # feet this close to the floor at reset are anchored on it [m]


class PlacoWbc(Controller):
    """See the module docstring. ``factory(options, context)``; ``context.embodiment`` must be a
    :class:`~embodiments.go2_arx5.embodiment.Go2Arx5` (or pass ``embodiment=``)."""

    def __init__(
        self, options: PlacoWbcOptions | None = None, context: object | None = None, *, embodiment: Go2Arx5 | None = None
    ) -> None:
        self.options = o = options if options is not None else PlacoWbcOptions()
        embodiment = embodiment if embodiment is not None else getattr(context, "embodiment", None)
        if not isinstance(embodiment, Go2Arx5):
            raise CompatibilityError(
                f"placo_wbc controls the go2_arx5 embodiment only, got {type(embodiment).__name__}; "
                "use embodiment 'go2_arx5' or pick another controller"
            )
        self.embodiment = embodiment
        self.rate_hz = o.rate_hz
        self.dt = 1.0 / o.rate_hz
        self.preview_offsets = np.array([0.0, o.motor_delay_s])
        self.lower, self.upper = embodiment.joint_limits()
        self.q_default = embodiment.default_joint_positions()
        self.ik = WholeBodyIK(embodiment, o)
        self.model = embodiment.pinocchio_model()
        self.data = self.model.createData()
        self.foot_ids = [self.model.getFrameId(f) for f in embodiment.foot_frames]
        self.leg_joints = slice(0, embodiment.arm_joints.start)  #: the legs in the controller order
        self.hand_force = HandForceEstimator(self.model, "tcp", embodiment.arm_joints, o.hand_force_time_constant_s,
                                             o.hand_force_max_n)  # fmt: skip
        self.leg_odometry = LegOdometry(self.model, embodiment.foot_frames, o.imu_tilt_time_constant_s)
        T_floor_base = embodiment.standing_base_transform()
        feet_floor = geo.transform_points(T_floor_base, foot_positions_in_base(self.model, self.q_default))
        com_floor = pin.centerOfMass(self.model, self.data, pm.configuration(T_floor_base, self.q_default))
        gait = TrotGait if o.gait == "trot" else CrawlGait
        self.gait = gait(o, T_floor_base, feet_floor, com_floor)
        self.nominal_height = float(T_floor_base[2, 3])
        #: where the base goal puts the target: ``reach_x_m`` ahead of the default base, feet frame
        self._reach_in_feet_frame = self.gait.T_feet_base[:2, 3] + np.array([o.reach_x_m, 0.0])
        self.last_hold_reason = ""  #: why the last command was a hold ("" while tracking)
        self._last: JointCommand | None = None
        self._reset_episode()

    # --- episode ------------------------------------------------------------------------

    def _reset_episode(self) -> None:
        self._fallen = ""
        self._T_W_base_measured: np.ndarray | None = None
        self._stand_up: tuple[float, np.ndarray] | None = None
        self._last_target_p: np.ndarray | None = None
        self._held_T_W_tcp: np.ndarray | None = None
        self._gripper = 0.0
        self._arm_integral = np.zeros(len(self.embodiment.joint_names[self.embodiment.arm_joints]))
        self.leg_odometry.reset()
        self.hand_force.reset()
        self.last_hold_reason = ""

    def reset(self, state: RobotState) -> None:
        self._reset_episode()
        self._gripper = float(state.gripper_width)
        self._init_ik(state)
        if state.base_height < STAND_UP_HEIGHT_RATIO * self.nominal_height:
            self._stand_up = (state.t, np.asarray(state.q, float).copy())
        n = self.embodiment.num_joints
        self._last = JointCommand(state.t, np.clip(state.q, self.lower, self.upper), np.zeros(n), np.zeros(n),
                                  self._gripper)  # fmt: skip

    def _init_ik(self, state: RobotState) -> None:
        """IK world ``W``: floor at z = 0, the base above the origin, yaw 0, IMU roll/pitch."""
        T_W_base = geo.make_transform(level_rotation(state.gravity_base), np.array([0.0, 0.0, state.base_height]))
        self.ik.set_configuration(pm.configuration(T_W_base, np.clip(state.q, self.lower, self.upper)))
        anchors = np.array([self.ik.frame(f)[:3, 3] for f in self.embodiment.foot_frames])
        near_floor = np.abs(anchors[:, 2] - self.embodiment.foot_radius) < FLOOR_SNAP_M
        anchors[near_floor, 2] = self.embodiment.foot_radius  # flat floor at z = 0 in W
        self.gait.reset(anchors)
        self.ik.set_feet(anchors)
        self._com_reference = self.ik.com_world()[:2]
        self.ik.set_support(anchors[:, :2], self._com_reference)
        self._held_T_W_tcp = self.ik.frame("tcp")
        self._T_W_reference = self.ik.frame("tcp")

    # --- step ---------------------------------------------------------------------------

    def step(self, state: RobotState, odometry: OdometryReading, preview: PreviewTargets | None) -> JointCommand:
        o = self.options
        reason = safety.check_state(state)
        if reason:
            return self._repeat_last(state.t, reason)
        if not self._fallen:
            self._fallen = safety.check_fallen(state, o, check_height=self._stand_up is None)
        if self._fallen:
            return self._damped_hold(state, self._fallen)
        if self._stand_up is not None:
            return self._stand_up_step(state)
        self._T_W_base_measured = self.leg_odometry.update(state.t, state.q, self.gait.anchors, self.gait.stance,
                                                           state.gravity_base if o.imu_tilt else None)  # fmt: skip

        reason = safety.check_odometry(odometry) or safety.check_preview(preview)
        T_W_target = None
        if not reason:
            k = int(np.argmin(np.abs(preview.times - (preview.now + o.motor_delay_s))))
            T_task_target = preview.T_task_tcp[k]
            T_W_task = task_in_world(self.leg_odometry.at(odometry.stamp), odometry.T_task_base)
            last = self._last_target_p
            if last is None:  # first target: compare with where the TCP is
                last = geo.relative_transform(T_W_task, self.ik.frame("tcp"))[:3, 3]
            reason = safety.check_jump(T_task_target[:3, 3], last, o)
            if not reason:
                self._last_target_p = T_task_target[:3, 3].copy()
                self._gripper = float(preview.gripper_width[k])
                T_W_target = T_W_task @ T_task_target
        if T_W_target is None:  # hold: stand still with the TCP frozen where it is
            if self._held_T_W_tcp is None:
                self._held_T_W_tcp = self.ik.frame("tcp")
            T_W_target = self._held_T_W_tcp
        else:
            self._held_T_W_tcp = None
        return self._track(state, T_W_target, goal_from_target=not reason, reason=reason)

    def _track(self, state: RobotState, T_W_target: np.ndarray, goal_from_target: bool, reason: str) -> JointCommand:
        t = state.t
        goal = self._base_goal(T_W_target) if goal_from_target and self.options.stepping else None
        feet_measured = None
        if self._T_W_base_measured is not None and self.gait.uses_measured_feet:
            feet_measured = geo.transform_points(self._T_W_base_measured, self.leg_odometry.feet_base)
        feet_targets, polygon, com_target = self.gait.update(self.dt, goal, self.ik.com_world()[:2], feet_measured)
        self.ik.set_feet(feet_targets)
        d = com_target - self._com_reference
        n = float(np.sqrt(d @ d))
        step = (self.options.com_max_speed_m_s + self.gait.speed) * self.dt  # a trotting body carries its CoM
        self._com_reference = com_target if n <= step else self._com_reference + d * (step / n)
        self.ik.set_support(polygon, self._com_reference)
        self.ik.set_tcp_weight_scale(self.gait.tcp_weight_scale)
        self.ik.set_base_reference(self.gait.base_reference())
        o = self.options
        self._T_W_reference = rate_limited(
            self._T_W_reference, T_W_target, o.tcp_max_speed_m_s * self.dt, o.tcp_max_angular_speed_rad_s * self.dt
        )
        self.ik.set_tcp_target(self._T_W_reference)
        q_prev = self.ik.q
        try:
            q = self.ik.solve()
        except SafetyError as exc:
            self.ik.set_configuration(q_prev)
            self._held_T_W_tcp = self.ik.frame("tcp")
            return self._repeat_last(t, str(exc))
        return self._command(t, q, q_prev, hold=bool(reason), reason=reason, measured=state)

    def _base_goal(self, T_W_target: np.ndarray) -> tuple[float, float, float]:
        """Feet-frame pose (x, y, yaw) in ``W`` that puts the target at the comfortable reach,
        turned to face it: standing, only beyond ``step_trigger_yaw_rad`` of bearing; walking
        (and the target more than half the reach away), beyond ``walking_yaw_deadband_rad``,
        and turned ``walking_heading_share`` of the way on to where the target TCP faces (the
        base goal then lies behind the target along that turn, so a long walk comes to face it).
        (A push leads the hand along its line: facing the hand alone, the body stood 25-30 deg
        off that line, the push's sideways part twisted it, and the hand slid off the bell.)"""
        o = self.options
        c, yaw = self.gait.frame()
        T_feet = planar_frame(c, yaw)
        p = geo.transform_points(geo.invert_transform(T_feet), T_W_target[:3, 3])
        reach = self._reach_in_feet_frame
        d = p[:2] - self.gait.T_feet_base[:2, 3]  # from the base to the target, feet frame
        bearing = float(np.arctan2(d[1], d[0]))
        # standing, the body turns only for a large bearing; walking, it keeps facing a target that is
        # not right over it (else a yaw the feet slip into under a hand load is never turned back)
        walking = self.gait.walking and float(np.hypot(d[0], d[1])) > 0.5 * o.reach_x_m
        turn = bearing
        if walking and o.walking_heading_share > 0.0:
            heading = geo.wrap_angle(umi.tcp_heading(T_W_target[:3, :3]) - yaw)
            turn += o.walking_heading_share * geo.wrap_angle(heading - bearing)
        deadband = o.walking_yaw_deadband_rad if walking else o.step_trigger_yaw_rad
        goal_yaw = yaw + turn if abs(turn) > deadband else yaw
        goal_xy = T_W_target[:2, 3] - geo.yaw_rotation(goal_yaw)[:2, :2] @ reach
        return float(goal_xy[0]), float(goal_xy[1]), float(goal_yaw)

    # --- commands -----------------------------------------------------------------------

    def _command(
        self, t: float, q: np.ndarray, q_prev: np.ndarray, hold: bool, reason: str, measured: RobotState
    ) -> JointCommand:
        o = self.options
        n = self.embodiment.num_joints
        joints = np.clip(q[pm.NQ_BASE :], self.lower, self.upper)
        if o.arm_integral_gain_1_s > 0.0:
            joints = self._with_arm_integral(joints, measured.q, frozen=hold)
        velocity = (q[pm.NQ_BASE :] - q_prev[pm.NQ_BASE :]) / self.dt if o.velocity_feedforward else np.zeros(n)
        torque = np.zeros(n)
        if o.gravity_feedforward:
            ids = [f for f, on in zip(self.foot_ids, self.gait.stance) if on]
            # only the legs hold the hand's load: the arm's torques are what it is read from
            torque = statics.standing_torques(self.model, self.data, q, ids, self._hand_load(q, measured),
                                              self.leg_joints)[0]  # fmt: skip
        self.last_hold_reason = reason if hold else ""
        lo, hi = self.embodiment.gripper_range
        self._last = JointCommand(t, joints, velocity, torque, min(max(self._gripper, lo), hi), hold=hold)
        return self._last

    def _hand_load(self, q: np.ndarray, measured: RobotState) -> tuple[int, np.ndarray] | None:
        """``(tcp frame id, F)`` for the legs' static torques (``hand_force_feedforward``), or None."""
        if not self.options.hand_force_feedforward:
            return None
        arm = self.embodiment.arm_joints
        q_measured = q.copy()
        q_measured[pm.NQ_BASE :] = measured.q
        force = self.hand_force.update(q_measured, measured.tau[arm], self.dt)
        return self.hand_force.tcp_id, force

    def _with_arm_integral(self, joints: np.ndarray, q_measured: np.ndarray, frozen: bool) -> np.ndarray:
        """``joints`` ``(n,)`` [rad] with the arm's integral offset added: the offset grows by
        ``arm_integral_gain_1_s * dt`` times the IK-minus-measured arm error each step (not
        while ``frozen``), clipped to ``arm_integral_limit_rad``; the result stays in the joint limits."""
        o = self.options
        arm = self.embodiment.arm_joints
        if not frozen:
            error = joints[arm] - q_measured[arm]
            self._arm_integral = np.clip(self._arm_integral + o.arm_integral_gain_1_s * self.dt * error,
                                         -o.arm_integral_limit_rad, o.arm_integral_limit_rad)  # fmt: skip
        out = joints.copy()
        out[arm] = np.clip(joints[arm] + self._arm_integral, self.lower[arm], self.upper[arm])
        return out

    def _repeat_last(self, t: float, reason: str) -> JointCommand:
        self.last_hold_reason = reason
        last = self._last
        self._last = JointCommand(t, last.position, np.zeros_like(last.velocity), last.torque, last.gripper_width, True)
        return self._last

    def _damped_hold(self, state: RobotState, reason: str) -> JointCommand:
        self.last_hold_reason = reason
        n = self.embodiment.num_joints
        q = np.clip(state.q, self.lower, self.upper)
        self._last = JointCommand(state.t, q, np.zeros(n), np.zeros(n), self._last.gripper_width, hold=True)
        return self._last

    def _stand_up_step(self, state: RobotState) -> JointCommand:
        t0, q0 = self._stand_up
        s = min((state.t - t0) / self.options.stand_up_s, 1.0)
        if s >= 1.0 and state.base_height >= STAND_UP_HEIGHT_RATIO * self.nominal_height:
            self._stand_up = None
            self._init_ik(state)
        w = 3.0 * s * s - 2.0 * s**3
        n = self.embodiment.num_joints
        q = np.clip(q0 + w * (self.q_default - q0), self.lower, self.upper)
        self.last_hold_reason = ""
        self._last = JointCommand(state.t, q, np.zeros(n), np.zeros(n), self._gripper)
        return self._last
