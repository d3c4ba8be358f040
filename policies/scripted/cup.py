"""Scripted expert for ``cup_rearrangement``: pick the cup, turn it, put it on the saucer.

Reads ``cup_pose``, ``saucer_pose``, ``cup_radius``, ``cup_height``, ``saucer_thickness``
(task frame, see :mod:`tasks.cup_rearrangement.task`). The TCP points down (UMI TCP z =
task -z) and the fingers close across the cup, perpendicular to the handle; of the two such
grasps it takes the one that keeps the wrist's yaw (grasp and final) nearest to the neutral
top-down pose, so the cup is turned by at most 180 deg, the way chosen; option ``cup_grasp =
"fixed_side"`` always takes the one with the handle on the same side of the hand (see
:func:`choose_grasp_yaw`).

Phases (each a :class:`~policies.scripted.plan.Plan`, checked against the observed state):

* ``pick``: open, rise to the approach height, above the cup, down, close, hold. Re-planned
  while the fingers are still open if the cup moved (> 1 cm / 5 deg). At its end the gripper
  width must match the cup's diameter, else ``pick`` again.
* ``lift``: up 7 cm, hold; then the cup's pose in the TCP frame is measured.
* ``carry``: to above the saucer while turning the handle to +y (about the task z axis),
  hover and shift by the cup's measured miss (closed loop, see :meth:`_correct_or_descend`),
  down until the cup is 3 mm above the saucer, settle, open, back up. With a limited wrist
  roll (:func:`plan_grasp`) a turn that does not fit is done in two: turn in place, put the
  cup down where it stood, ``pick`` again (not counted as an attempt). While the gripper is
  closed, a cup that moved in the hand by more than 1.5 cm aborts to ``pick``.
* ``check``: cup upright, centred and the handle left -> ``done`` (hold); else ``pick`` again
  (at most :data:`MAX_ATTEMPTS` picks).
"""

from __future__ import annotations

import numpy as np

from core import geometry as geo
from core.values import Observation
from policies.scripted.behaviour import Behaviour, tcp_in
from policies.scripted.plan import Plan
from policies.scripted.poses import tcp_down
from tasks.cup_rearrangement.scene import handle_error, handle_yaw

OPEN_M = 0.085
CLOSED_M = 0.0
GRASP_HEIGHT_M = 0.012  # fingertips above the cup's bottom
APPROACH_CLEARANCE_M = 0.07  # fingertips above the cup's top before descending
LIFT_M = 0.07
CARRY_CLEARANCE_M = 0.05  # cup bottom above the saucer's top while carrying
PLACE_GAP_M = 0.003  # cup bottom above the saucer's top when released
RETREAT_M = 0.08
CLOSE_S, GRIP_HOLD_S, SETTLE_S, OPEN_S = 0.5, 0.3, 0.3, 0.3
NEAR_OBJECT_SLOWDOWN = 1.6  # speeds are divided by this close to the objects
GRASP_WIDTH_TOLERANCE_M = 0.012
REPLAN_MOVE_M, REPLAN_TURN_RAD = 0.01, np.radians(5.0)
SLIP_M = 0.015
DONE_CENTRE_M, DONE_HANDLE_RAD, DONE_TILT_RAD = 0.015, np.radians(8.0), np.radians(6.0)
MAX_ATTEMPTS = 4
HOVER_S = 0.3  # hold over the place before measuring the cup's miss [s]
HOVER_TOLERANCE_M = 0.004  # the cup goes down once it is this close over its place
MAX_HOVER_CORRECTIONS = 3
#: a wrist with limited roll may close the fingers up to this far from perpendicular to the
#: handle [rad]: the pads (2.4 cm wide) then still touch the cup 55 deg or more from the handle
MAX_GRASP_SKEW_RAD = np.radians(35.0)
GRASP_SKEW_STEP_RAD = np.radians(5.0)


def choose_grasp_yaw(
    handle: float, target_handle: float = np.pi / 2, fixed_side: bool = False
) -> tuple[float, float]:
    """``(grasp yaw, turn)`` [rad]: the TCP yaw that closes the fingers across the cup and the
    signed turn about z that brings the handle to ``target_handle``.

    The fingers close along the TCP x axis, ``(sin yaw, -cos yaw)``; it is perpendicular to the
    handle for ``yaw = handle`` or ``handle - pi``. The one chosen keeps ``max(|grasp yaw|,
    |grasp yaw + turn|)`` smallest (the wrist stays near neutral). With ``fixed_side`` it is
    always ``yaw = handle``: the final yaw is then always ``target_handle``, whatever the
    handle's start, and the turn left is ``target_handle`` less the TCP's yaw. (A policy
    conditioned affinely on the wrist's yaw, as a diffusion U-Net's FiLM layers are, can read
    that; with both grasps the turn left flips with the side of the hand the handle is on.)
    """
    turn = geo.wrap_angle(target_handle - handle)
    options = [geo.wrap_angle(handle)] if fixed_side else [geo.wrap_angle(handle), geo.wrap_angle(handle - np.pi)]
    best = min(options, key=lambda y: (max(abs(y), abs(y + turn)), abs(y)))
    return best, turn


def plan_grasp(
    handle: float, az_cup: float, az_saucer: float, limit: float | None, target_handle: float = np.pi / 2,
    fixed_side: bool = False,
) -> tuple[float, float, bool]:
    """``(grasp yaw, turn, complete)`` [rad] for a wrist whose roll stays within ``limit`` of
    neutral; neutral is the yaw pointing from the robot's base towards the cup (``az_cup``) or
    the saucer (``az_saucer``). The wrist roll is taken as ``TCP yaw - azimuth``.

    Without a limit: :func:`choose_grasp_yaw`, complete. Otherwise the grasp yaw may be skewed
    by up to :data:`MAX_GRASP_SKEW_RAD` from perpendicular to the handle (the least skew that
    fits is taken) and the turn may go either way round; with ``fixed_side`` the handle stays
    on the same side of the hand (:func:`choose_grasp_yaw`), only skewed. When no grasp fits the whole turn,
    ``complete`` is False and ``turn`` is the largest part of it the wrist allows with the cup
    turned in place (then put down and grasped again).
    """
    if limit is None:
        yaw, turn = choose_grasp_yaw(handle, target_handle, fixed_side)
        return yaw, turn, True
    t0 = geo.wrap_angle(target_handle - handle)
    turns = (t0, t0 - 2.0 * np.pi * np.sign(t0)) if abs(t0) > 1e-9 else (t0,)
    daz = geo.wrap_angle(az_cup - az_saucer)
    n = int(round(MAX_GRASP_SKEW_RAD / GRASP_SKEW_STEP_RAD))
    skews = sorted((k * GRASP_SKEW_STEP_RAD for k in range(-n, n + 1)), key=abs)
    best, partial = None, None
    for skew in skews:
        for flip in (0.0,) if fixed_side else (0.0, np.pi):
            yaw = geo.wrap_angle(handle + skew + flip)
            w_grasp = geo.wrap_angle(yaw - az_cup)
            if abs(w_grasp) > limit:
                continue
            for turn in turns:
                w_final = w_grasp + turn + daz
                if abs(w_final) <= limit:
                    key = (abs(skew), max(abs(w_grasp), abs(w_final)))
                    if best is None or key < best[0]:
                        best = (key, yaw, turn)
            reach = np.sign(t0) * limit - w_grasp  # the turn in place (same azimuth) the wrist allows
            if np.sign(reach) == np.sign(t0) and (partial is None or abs(reach) > abs(partial[1])):
                partial = (yaw, float(reach))
    if best is not None:
        return best[1], best[2], True
    if partial is None:  # not even a grasp fits: the least bad perpendicular one
        yaw, turn = choose_grasp_yaw(handle, target_handle, fixed_side)
        return yaw, turn, True
    return partial[0], partial[1], False


class CupBehaviour(Behaviour):
    task = "cup_rearrangement"
    rate_hz = 5.0
    horizon_steps = 16
    step_dt_s = 0.05
    required_keys = ("cup_pose", "saucer_pose", "cup_radius", "cup_height", "saucer_thickness")

    def reset(self) -> None:
        super().reset()
        self.attempts = 0
        self.cup_ref: np.ndarray | None = None  # cup pose the pick was planned for
        self.T_tcp_cup: np.ndarray | None = None  # cup in the hand, measured after the lift
        self.place_xy = np.zeros(2)  # where the cup's centre goes down [m, task frame]
        self.corrections = 0  # hover corrections of the current carry
        self.turn = 0.0  # planned turn of the cup [rad] (about the task z axis)
        self.complete = True  # False: the turn is partial, the cup is put down and grasped again

    def update(self, obs: Observation) -> Plan:
        s = self.state(obs)
        cup, saucer = s["cup_pose"], s["saucer_pose"]
        if self.phase == "start":
            return self._pick(obs, s)
        assert self.plan is not None
        t = obs.t
        if self.phase == "pick":
            if t < self.plan.marks["close"] and self._cup_moved(cup):
                return self._pick(obs, s, count=False)
            if t >= self.plan.end:
                width_ok = abs(obs.gripper_width - 2 * float(s["cup_radius"])) < GRASP_WIDTH_TOLERANCE_M
                return self._lift(obs) if width_ok else self._pick(obs, s)
        elif self.phase == "lift":
            if t >= self.plan.end:
                self.T_tcp_cup = tcp_in(obs, cup)
                if np.linalg.norm(self.T_tcp_cup[:3, 3]) > 0.1:  # the cup stayed behind
                    return self._pick(obs, s)
                return self._carry(obs, s)
        elif self.phase == "carry":
            holding = "open" not in self.plan.marks or t < self.plan.marks["open"]
            if "open" not in self.plan.marks and t >= self.plan.marks["hover"]:
                return self._correct_or_descend(obs, cup)
            if holding and np.linalg.norm(tcp_in(obs, cup)[:3, 3] - self.T_tcp_cup[:3, 3]) > SLIP_M:
                return self._pick(obs, s)
            if t >= self.plan.end:
                if not self.complete:  # turned as far as the wrist allows: grasp it again
                    return self._pick(obs, s, count=False)
                if self._placed(cup, saucer):
                    self.set_phase(t, "done")
                    self.plan = self.new_plan(obs).hold(1.0)
                elif self.attempts < MAX_ATTEMPTS:
                    return self._pick(obs, s)
                else:
                    self.set_phase(t, "gave_up")
                    self.plan = self.new_plan(obs).hold(1.0)
        elif self.phase in ("done", "gave_up"):
            self.plan = self.new_plan(obs).hold(1.0)
        return self.plan

    # --- phases -------------------------------------------------------------------------

    def _cup_moved(self, cup: np.ndarray) -> bool:
        ref = self.cup_ref
        return bool(
            np.linalg.norm(cup[:3, 3] - ref[:3, 3]) > REPLAN_MOVE_M
            or abs(geo.wrap_angle(handle_yaw(cup[:3, :3]) - handle_yaw(ref[:3, :3]))) > REPLAN_TURN_RAD
        )

    def _placed(self, cup: np.ndarray, saucer: np.ndarray) -> bool:
        tilt = np.arccos(np.clip(cup[2, 2], -1.0, 1.0))
        return bool(
            np.linalg.norm(cup[:2, 3] - saucer[:2, 3]) < DONE_CENTRE_M
            and abs(handle_error(cup[:3, :3])) < DONE_HANDLE_RAD
            and tilt < DONE_TILT_RAD
        )

    def _pick(self, obs: Observation, s: dict, count: bool = True) -> Plan:
        cup, height = s["cup_pose"], float(s["cup_height"])
        if count:
            self.attempts += 1
        self.set_phase(obs.t, "pick")
        self.cup_ref = cup.copy()
        yaw, self.turn, self.complete = plan_grasp(
            handle_yaw(cup[:3, :3]), self._azimuth(s, cup), self._azimuth(s, s["saucer_pose"]), self.wrist_roll_limit,
            fixed_side=self.options.cup_grasp == "fixed_side",
        )
        plan = self.new_plan(obs)
        T0 = plan.last.T
        if plan.last.width < OPEN_M - 0.005:  # let go of anything first, moving up a little
            plan.move_in(T0[:3, 3] + [0.0, 0.0, 0.03], OPEN_S + 0.1, width=OPEN_M)
        z_approach = cup[2, 3] + height + APPROACH_CLEARANCE_M
        if plan.last.T[2, 3] < z_approach - 0.005:
            self.move(plan, geo.make_transform(plan.last.T[:3, :3], [*plan.last.T[:2, 3], z_approach]), OPEN_M)
        centre = cup[:3, 3]
        self.move(plan, tcp_down(yaw, [centre[0], centre[1], z_approach]), OPEN_M)
        self.move(plan, tcp_down(yaw, [centre[0], centre[1], centre[2] + GRASP_HEIGHT_M]), OPEN_M, slow=NEAR_OBJECT_SLOWDOWN)
        plan.mark("close")
        plan.hold(CLOSE_S, CLOSED_M).hold(GRIP_HOLD_S)
        self.plan = plan
        return plan

    def _azimuth(self, s: dict, T_task_x: np.ndarray) -> float:
        """Yaw [rad] from the robot's base towards ``T_task_x`` (the wrist's neutral there); 0
        without a wrist limit."""
        if self.wrist_roll_limit is None:
            return 0.0
        d = T_task_x[:2, 3] - s["T_task_base"][:2, 3]
        return float(np.arctan2(d[1], d[0]))

    def _lift(self, obs: Observation) -> Plan:
        self.set_phase(obs.t, "lift")
        plan = self.new_plan(obs)
        T = plan.last.T.copy()
        T[2, 3] += LIFT_M
        self.move(plan, T, slow=NEAR_OBJECT_SLOWDOWN).hold(0.2)
        self.plan = plan
        return plan

    def _carry(self, obs: Observation, s: dict) -> Plan:
        """Turn the handle to +y about the cup's axis while carrying it over the saucer."""
        self.set_phase(obs.t, "carry")
        cup, saucer = s["cup_pose"], s["saucer_pose"]
        saucer_top = saucer[2, 3] + float(s["saucer_thickness"])
        # the planned turn, re-measured: the cup may have turned a little in the grasp
        turn = self.turn
        if self.complete:
            turn += geo.wrap_angle(np.pi / 2 - handle_yaw(cup[:3, :3]) - turn)
        else:  # turn in place and put it back down where it stood
            saucer_top = self.cup_ref[2, 3]
            saucer = geo.make_transform(np.eye(3), cup[:3, 3])
        plan = self.new_plan(obs)
        T0 = plan.last.T
        # where the TCP is relative to the cup's bottom centre, in the task frame, after the turn
        offset = geo.yaw_rotation(turn) @ (T0[:3, 3] - cup[:3, 3])
        above = np.array([saucer[0, 3], saucer[1, 3], saucer_top + CARRY_CLEARANCE_M]) + offset
        self.place_xy = saucer[:2, 3].copy()
        self.corrections = 0
        plan.turn_and_move(above, np.array([0.0, 0.0, turn]), speed=self.speed, angular_speed=self.turn_rate)
        plan.hold(HOVER_S).mark("hover")
        self.plan = plan
        return plan

    def _correct_or_descend(self, obs: Observation, cup: np.ndarray) -> Plan:
        """Hovering over the place: shift by the cup's measured miss (tracking error or a cup
        that sits off-centre in the hand), or, once it is within :data:`HOVER_TOLERANCE_M`, put
        it down, open and retreat."""
        miss = cup[:2, 3] - self.place_xy
        plan = self.new_plan(obs)
        T = plan.last.T
        if np.linalg.norm(miss) > HOVER_TOLERANCE_M and self.corrections < MAX_HOVER_CORRECTIONS:
            self.corrections += 1
            self.move(plan, geo.make_transform(T[:3, :3], T[:3, 3] - [*miss, 0.0]), slow=NEAR_OBJECT_SLOWDOWN)
            plan.hold(HOVER_S).mark("hover")
        else:
            place = T[:3, 3] - [0.0, 0.0, CARRY_CLEARANCE_M - PLACE_GAP_M]
            self.move(plan, geo.make_transform(T[:3, :3], place), slow=NEAR_OBJECT_SLOWDOWN)
            plan.hold(SETTLE_S).mark("open").hold(OPEN_S, OPEN_M).hold(0.2)
            self.move(plan, geo.make_transform(T[:3, :3], place + [0.0, 0.0, RETREAT_M]), slow=NEAR_OBJECT_SLOWDOWN)
        self.plan = plan
        return plan
